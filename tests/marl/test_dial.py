"""DIAL / RIAL (A13.264): the DRU, gradients through messages, exact resume, the PettingZoo policy, errors, a short learning run."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import games
from games.switch_riddle import horizon
from marl.checkpoint import load_checkpoint, save_checkpoint
from marl.schema import from_dict
from marl.core import GameHandle, SelfCollecting
from marl.ctde import dial as dial_module
from marl.ctde.dial import DIAL, DIALConfig, RIAL, RIALConfig, dru
from marl.errors import CheckpointError, ConfigError

torch.set_num_threads(1)


def handle(n: int = 3, game_id: str = "switch_riddle") -> GameHandle:
    env = games.make("switch_riddle", n=n)
    agents = tuple(env.possible_agents)
    return GameHandle(game_id, {"n": n}, lambda: games.make("switch_riddle", n=n), agents,
                      {a: env.observation_space(a) for a in agents}, {a: env.action_space(a) for a in agents}, "cooperative")


def test_the_dru_is_noisy_and_soft_in_training_and_a_hard_threshold_at_test() -> None:
    message = torch.tensor([-3.0, -0.1, 0.0, 0.1, 3.0] * 2000, requires_grad=True)
    hard = dru(message, 2.0, train=False)
    assert hard.tolist()[:5] == [0.0, 0.0, 0.0, 1.0, 1.0]
    soft = dru(message, 2.0, train=True, generator=torch.Generator().manual_seed(0))
    assert ((soft > 0) & (soft < 1)).all()
    by_value = soft.detach().view(-1, 5)
    # sigmoid(m + N(0, 4)): the mean is increasing in m, 1/2 at m = 0, symmetric, and the noise is real.
    means = by_value.mean(dim=0)
    assert abs(float(means[2]) - 0.5) < 0.02 and float(means[0]) < 0.2 and float(means[4]) > 0.8
    assert abs(float(means[0] + means[4]) - 1.0) < 0.03
    assert float(by_value[:, 2].std()) > 0.25  # sigma = 2 spreads m = 0 over most of (0, 1)
    soft.sum().backward()
    assert message.grad is not None and (message.grad > 0).all()
    # sigma = 0 is the plain sigmoid.
    assert torch.allclose(dru(message.detach(), 0.0, train=True), torch.sigmoid(message.detach()))


def _receiver_gradient(trainer: DIAL) -> float:
    """|d(receiver's summed Q-values)/d(sender's weights)| with prisoner 0 in the room on day 0 and prisoner 1 on day 1."""
    batch = 16
    visits = np.tile([0, 1, 2, 2, 2, 2], (batch, 1))
    env = dial_module.BatchedSwitchRiddle(3, batch, np.random.default_rng(0))
    record = trainer._play(env, trainer.nets, train=True, visits=visits)
    trainer.nets.zero_grad(set_to_none=True)
    # Prisoner 1's outputs from day 1 on: they depend on prisoner 0's network only through the message.
    receiver = sum(record["q"][day][:, 1, :2].sum() for day in range(1, len(record["q"])))
    receiver.backward()
    return sum(float(p.grad.abs().sum()) for p in trainer.nets[0].parameters() if p.grad is not None)


def test_the_receivers_loss_reaches_the_senders_weights_through_the_message(monkeypatch: pytest.MonkeyPatch) -> None:
    config = DIALConfig(parameter_sharing=False, epsilon=0.0)
    assert _receiver_gradient(DIAL(config, handle(), 0)) > 1e-4
    # RIAL sends a bit: nothing crosses agents.
    assert _receiver_gradient(RIAL(RIALConfig(parameter_sharing=False, epsilon=0.0), handle(), 0)) == 0.0
    # And the check can fail: a DRU whose message is detached gives the sender no gradient.
    original = dial_module.dru
    monkeypatch.setattr(dial_module, "dru", lambda m, s, train, g=None: original(m, s, train, g).detach())
    assert _receiver_gradient(DIAL(config, handle(), 0)) == 0.0


def _weights(trainer: DIAL) -> list[torch.Tensor]:
    return [p.detach().clone() for p in list(trainer.nets.parameters()) + list(trainer.targets.parameters())]


@pytest.mark.parametrize("trainer_class, config_class, sharing", [(DIAL, DIALConfig, True), (RIAL, RIALConfig, False)])
def test_resume_from_a_checkpoint_continues_exactly(tmp_path, trainer_class, config_class, sharing) -> None:
    config = config_class(target_update_interval=2, hidden_size=32, parameter_sharing=sharing)
    straight = trainer_class(config, handle(), 5)
    assert isinstance(straight, SelfCollecting)
    for _ in range(3):
        straight.train_step(10**6)
    save_checkpoint(tmp_path / "c.pt", {"learners": straight.state_dict()}, {})
    later = [straight.train_step(10**6) for _ in range(3)]
    resumed = trainer_class(config, handle(), 99)
    resumed.load_state_dict(load_checkpoint(tmp_path / "c.pt")[0]["learners"])
    again = [resumed.train_step(10**6) for _ in range(3)]
    assert [s.metrics for s in later] == [s.metrics for s in again]
    assert [s.returns for s in later] == [s.returns for s in again]
    for a, b in zip(_weights(straight), _weights(resumed)):
        assert torch.equal(a, b)
    with pytest.raises(CheckpointError, match="hidden_size"):
        trainer_class(config_class(hidden_size=16), handle(), 0).load_state_dict(straight.state_dict())


def test_a_training_step_counts_batch_times_horizon_env_steps_and_shrinks_only_at_the_end() -> None:
    trainer = DIAL(DIALConfig(hidden_size=16), handle(4), 0)
    step = trainer.train_step(10**6)
    assert step.env_steps == 32 * horizon(4) and len(step.lengths) == 32
    assert set(step.returns) == set(trainer.trained_agents) and len(step.returns["prisoner_0"]) == 32
    assert step.metrics["shared/charts/days_played"] == sum(step.lengths)
    assert {"shared/losses/td", "shared/charts/epsilon"} <= set(step.metrics)
    assert trainer.train_step(25).env_steps == 20  # two episodes of 10 days fit in 25
    assert trainer.train_step(3).env_steps == 10  # at least one episode


def test_the_pettingzoo_policies_play_as_the_batched_evaluation() -> None:
    """The learned agents in the PettingZoo env, switch bit as the channel, earn what `evaluate` computes."""
    trainer = DIAL(DIALConfig(hidden_size=32), handle(), 2)
    for _ in range(120):
        trainer.train_step(10**6)
    visits = np.random.default_rng(7).integers(0, 3, size=(60, 6))
    batched = trainer._greedy_returns(visits)
    policies = trainer.policies(explore=False)
    env = games.make("switch_riddle", n=3)
    rng = np.random.default_rng(0)
    returns = []
    for schedule in visits:
        obs, _ = env.reset(options={"visits": schedule.tolist()})
        total = 0.0
        while env.agents:
            actions = {a: int(policies[a].act(obs[a][None], rng=rng)[0]) for a in env.agents}
            obs, rewards, _, _, _ = env.step(actions)
            total += rewards["prisoner_0"]
        returns.append(total)
    assert returns == batched.tolist()
    assert len(set(returns)) > 1  # not a trivial policy that never tells
    text = trainer.describe_protocol()
    assert "day 1, switch off, first visit" in text and "tells" in text


def test_bad_config_and_wrong_game_are_config_errors() -> None:
    with pytest.raises(ConfigError, match=r"train\.trainer_config\.sigma: expected a value >= 0"):
        from_dict(DIALConfig, {"sigma": -1.0}, "train.trainer_config")
    with pytest.raises(ConfigError, match=r"dial\.epsilon: expected a value <= 1"):
        DIALConfig(epsilon=2.0)
    with pytest.raises(ConfigError, match=r"rial\.batch_size: expected a value >= 1"):
        RIALConfig(batch_size=0)
    with pytest.raises(ConfigError, match=r"dial\.parameter_sharing: expected bool"):
        DIALConfig(parameter_sharing=1)
    with pytest.raises(ConfigError, match="switch riddle only"):
        DIAL(DIALConfig(), handle(game_id="matrix/prisoners_dilemma"), 0)


def test_dial_beats_the_best_no_communication_policy_early() -> None:
    """n = 3: within 500 training steps the exact test-time value exceeds the no-communication optimum (0.711)."""
    trainer = DIAL(DIALConfig(), handle(), 0)
    for _ in range(500):
        trainer.train_step(10**6)
    result = trainer.evaluate(100, 0)
    assert result["eval/exact_normalized_return"] > 0.711
    assert result["eval/normalized_return"] == pytest.approx(result["eval/mean_return"] / 0.7407, rel=1e-3)
