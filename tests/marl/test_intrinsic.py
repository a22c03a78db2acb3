"""marl.exploration.intrinsic: count and SimHash bonuses by hand, RND novelty, ICM's inverse model, resume, configs."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium import spaces

import games
from marl.checkpoint import load_checkpoint, save_checkpoint
from marl.collector import VectorCollector
from marl.config import train_config_from_dict
from marl.core import Learner, Transitions
from marl.errors import CheckpointError, ConfigError
from marl.exploration.intrinsic import BonusBatch, ICMBonus, ICMConfig, IntrinsicConfig, IntrinsicLearner
from marl.learners import registry
from marl.learners.registry import build_learner, learner_config
from marl.play import UniformRandomPolicy
from learner_loop import drive, drive_in_lockstep

torch.set_num_threads(1)


# --- a learner that only records what it is handed -------------------------------------------------


@dataclass
class RecorderConfig:
    """No options."""


class Recorder:
    """Keeps every batch it observes; acts uniformly at random; learns nothing."""

    def __init__(self, config: RecorderConfig, observation_space, action_space, seed: int) -> None:
        self.action_space = action_space
        self.batches: list[Transitions] = []

    def policy(self, explore: bool = True):
        return UniformRandomPolicy(self.action_space)

    def observe(self, transitions: Transitions) -> None:
        self.batches.append(transitions)

    def update(self) -> dict[str, float]:
        return {}

    def state_dict(self) -> dict:
        return {"batches": len(self.batches)}

    def load_state_dict(self, state: dict) -> None:
        pass


@pytest.fixture
def recorder():
    registry.register_learner("recorder", Recorder, RecorderConfig)
    yield "recorder"
    registry.unregister_learner("recorder")


def wrap(inner: str, kind: str, obs_space, action_space, seed: int = 0, **keys) -> IntrinsicLearner:
    learner = build_learner("intrinsic", {"inner": inner, "kind": kind, **keys}, obs_space, action_space, seed)
    assert isinstance(learner, IntrinsicLearner) and isinstance(learner, Learner)
    return learner


def one_hot(states, n: int) -> np.ndarray:
    return np.eye(n, dtype=np.float32)[np.asarray(states)]


# --- counts ---------------------------------------------------------------------------------------


def test_count_bonus_is_beta_over_root_n_of_the_next_state_counted_batch_first(recorder, batch) -> None:
    box = spaces.Box(-10.0, 10.0, shape=(2,), dtype=np.float32)
    learner = wrap(recorder, "count", box, spaces.Discrete(2), coef=0.5)
    a, b = [1.0, 2.0], [3.0, -1.0]
    learner.observe(batch([a, a, b], [0, 1, 0], [1.0, 0.0, 0.0], [a, b, a]))
    # N(a) = 2, N(b) = 1 once the whole batch is counted.
    np.testing.assert_allclose(learner.inner.batches[0].rewards, [1 + 0.5 / np.sqrt(2), 0.5, 0.5 / np.sqrt(2)], rtol=1e-6)
    learner.observe(batch([b], [1], [-2.0], [a]))
    np.testing.assert_allclose(learner.inner.batches[1].rewards, [-2.0 + 0.5 / np.sqrt(3)], rtol=1e-6)
    assert learner.inner.batches[1].rewards.dtype == np.float32
    # Everything but the reward passes through untouched.
    np.testing.assert_array_equal(learner.inner.batches[1].next_obs, [a])
    metrics = learner.update()  # the recorder learns nothing, but the wrapper reports what it mixed in
    assert metrics == {}

    # Discrete observations are counted by their one-hot code: state 2 seen three times.
    tabular = wrap(recorder, "count", spaces.Discrete(3), spaces.Discrete(2), coef=1.0)
    tabular.observe(Transitions(obs=np.array([0, 1, 2]), actions=np.array([0, 0, 1]), rewards=np.zeros(3),
                                next_obs=np.array([2, 2, 0]), terminated=np.zeros(3, bool), truncated=np.zeros(3, bool)))
    tabular.observe(Transitions(obs=np.array([0]), actions=np.array([0]), rewards=np.zeros(1), next_obs=np.array([2]),
                                terminated=np.zeros(1, bool), truncated=np.zeros(1, bool)))
    np.testing.assert_allclose(tabular.inner.batches[0].rewards, [1 / np.sqrt(2), 1 / np.sqrt(2), 1.0])
    np.testing.assert_allclose(tabular.inner.batches[1].rewards, [1 / np.sqrt(3)])


def test_simhash_counts_codes_of_sign_a_g_and_draws_a_from_the_seed(recorder, batch) -> None:
    box = spaces.Box(-10.0, 10.0, shape=(2,), dtype=np.float32)
    learner = wrap(recorder, "simhash", box, spaces.Discrete(2), coef=1.0, simhash={"bits": 3})
    assert learner.bonus.projection.shape == (3, 2)
    learner.bonus.projection = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    # A·s: (1,-1) -> (1, -1, 0) -> bits 100; (2,-3) -> (2, -3, -1) -> 100; (-1,2) -> (-1, 2, 1) -> 011.
    learner.observe(batch([[0, 0]] * 3, [0, 0, 0], [0.0, 0.0, 0.0], [[1, -1], [2, -3], [-1, 2]]))
    np.testing.assert_allclose(learner.inner.batches[0].rewards, [1 / np.sqrt(2), 1 / np.sqrt(2), 1.0], rtol=1e-6)
    # (5, -0.5) -> (5, -0.5, 4.5) -> 101, a new code; (0.5, -4) -> 100, its third visit.
    learner.observe(batch([[0, 0]] * 2, [0, 0], [0.0, 0.0], [[5, -0.5], [0.5, -4]]))
    np.testing.assert_allclose(learner.inner.batches[1].rewards, [1.0, 1 / np.sqrt(3)], rtol=1e-6)
    assert len(learner.bonus.counts) == 3

    # A is a fixed standard normal matrix drawn from the seed: the same seed gives the same A.
    wide = spaces.Box(-1.0, 1.0, shape=(16,), dtype=np.float32)
    first = wrap(recorder, "simhash", wide, spaces.Discrete(2), seed=3, simhash={"bits": 256}).bonus.projection
    again = wrap(recorder, "simhash", wide, spaces.Discrete(2), seed=3, simhash={"bits": 256}).bonus.projection
    other = wrap(recorder, "simhash", wide, spaces.Discrete(2), seed=4, simhash={"bits": 256}).bonus.projection
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    assert abs(first.mean()) < 0.05 and abs(first.std() - 1.0) < 0.05


# --- RND ------------------------------------------------------------------------------------------


def test_rnd_error_falls_on_visited_states_and_stays_high_on_unvisited_ones(recorder) -> None:
    n = 16
    space = spaces.Box(0.0, 1.0, shape=(n,), dtype=np.float32)
    learner = wrap(recorder, "rnd", space, spaces.Discrete(2), seed=0, coef=1.0,
                   rnd={"train_rows": 32, "epochs": 4, "minibatch_size": 16, "learning_rate": 3e-3})
    rng = np.random.default_rng(0)
    visited, unvisited = np.arange(8), np.arange(8, n)

    def observe_visited() -> None:
        states = rng.choice(visited, size=32)
        learner.observe(Transitions(obs=one_hot(states, n), actions=np.zeros(32, np.int64), rewards=np.zeros(32),
                                    next_obs=one_hot(states, n), terminated=np.zeros(32, bool), truncated=np.zeros(32, bool)))

    observe_visited()  # the observation statistics now describe the visited states
    errors = learner.bonus.prediction_errors
    before_visited, before_unvisited = errors(one_hot(visited, n)), errors(one_hot(unvisited, n))
    losses = []
    for _ in range(60):
        observe_visited()
        losses.append(learner.update()["losses/rnd"])
    after_visited, after_unvisited = errors(one_hot(visited, n)), errors(one_hot(unvisited, n))
    assert losses[-1] < 0.05 * losses[0]
    assert after_visited.max() < 0.05 * before_visited.mean()
    # Novel states keep a good part of their error, orders of magnitude above every visited one.
    assert after_unvisited.mean() > 0.25 * before_unvisited.mean()
    assert after_unvisited.min() > 1000 * after_visited.max()
    # The mixed reward handed on is β r_int with r_int normalised by the intrinsic return's std.
    rewards = learner.inner.batches[-1].rewards
    assert np.all(rewards > 0) and learner.bonus.return_moments.count > 60 * 32


# --- ICM ------------------------------------------------------------------------------------------


def grid_transitions(rng: np.random.Generator, size: int, count: int) -> BonusBatch:
    """Random moves (0 up, 1 down, 2 left, 3 right; walls hold) on a deterministic size×size grid, one-hot cells."""
    cells = rng.integers(0, size * size, count)
    actions = rng.integers(0, 4, count)
    row, col = cells // size, cells % size
    row2 = np.clip(row + np.select([actions == 0, actions == 1], [-1, 1], 0), 0, size - 1)
    col2 = np.clip(col + np.select([actions == 2, actions == 3], [-1, 1], 0), 0, size - 1)
    n = size * size
    return BonusBatch(one_hot(cells, n), actions.astype(np.int64), one_hot(row2 * size + col2, n), np.zeros(count, np.int64))


def test_icm_inverse_model_predicts_actions_above_chance_on_a_deterministic_grid() -> None:
    rng = np.random.default_rng(0)
    config = ICMConfig(hidden_sizes=(64,), feature_dim=16, epochs=1, minibatch_size=64, learning_rate=3e-3)
    icm = ICMBonus(25, 4, config, torch.Generator().manual_seed(0))
    train, test = grid_transitions(rng, 5, 2000), grid_transitions(rng, 5, 1000)
    before_accuracy = icm.inverse_accuracy(test)
    for _ in range(15):
        metrics = icm.train(train, rng)
    # Chance is 1/4; a move into a wall (1 in 5 here) cannot be told from the other wall moves.
    assert before_accuracy < 0.45
    assert icm.inverse_accuracy(test) > 0.75
    assert metrics["charts/icm_inverse_accuracy"] > 0.75 and metrics["losses/icm_inverse"] < 0.7
    # The forward model learns the dynamics in φ's space: with the action taken it predicts φ(s')
    # far better than with another action (so curiosity is low on familiar transitions).
    wrong = BonusBatch(test.obs, (test.actions + 1) % 4, test.next_obs, test.streams)
    assert icm.rewards(test)[0].mean() < 0.3 * icm.rewards(wrong)[0].mean()


def test_icm_reward_is_half_the_squared_feature_error_times_coef(recorder) -> None:
    learner = wrap(recorder, "icm", spaces.Box(0.0, 1.0, shape=(25,), dtype=np.float32), spaces.Discrete(4), coef=2.0)
    data = grid_transitions(np.random.default_rng(1), 5, 8)
    with torch.no_grad():
        icm = learner.bonus
        phi_next = icm.encoder(torch.as_tensor(data.next_obs))
        predicted = icm.forward_model(torch.cat([icm.encoder(torch.as_tensor(data.obs)),
                                                 torch.nn.functional.one_hot(torch.as_tensor(data.actions), 4).float()], 1))
        expected = 2.0 * 0.5 * ((predicted - phi_next) ** 2).sum(1).numpy()
    learner.observe(Transitions(obs=data.obs, actions=data.actions, rewards=np.zeros(8, np.float32), next_obs=data.next_obs,
                                terminated=np.zeros(8, bool), truncated=np.zeros(8, bool)))
    np.testing.assert_allclose(learner.inner.batches[0].rewards, expected, rtol=1e-5)
    with pytest.raises(ConfigError, match="Discrete"):
        wrap(recorder, "icm", spaces.Box(0.0, 1.0, shape=(3,)), spaces.Box(-1.0, 1.0, shape=(1,)))


# --- a wrapped DQN resumes exactly -----------------------------------------------------------------


DQN_SMALL = {"hidden_sizes": [32], "learning_starts": 20, "batch_size": 16, "train_frequency": 1,
             "target_update_interval": 20, "epsilon_decay_steps": 100, "buffer_size": 1000}
MODEL_SMALL = {"train_rows": 16, "epochs": 2, "minibatch_size": 8, "hidden_sizes": [16]}


@pytest.mark.parametrize("kind, section", [("count", {}), ("simhash", {"simhash": {"bits": 8}}),
                                           ("rnd", {"rnd": MODEL_SMALL}), ("icm", {"icm": MODEL_SMALL})])
def test_a_wrapped_dqn_saves_and_restores_exactly(kind: str, section: dict, tmp_path: Path) -> None:
    env = games.make("gym/CartPole-v1")
    obs_space, action_space = env.observation_space("agent_0"), env.action_space("agent_0")
    keys = {"inner": "dqn", "kind": kind, "coef": 0.3, "inner_config": DQN_SMALL, **section}
    original = build_learner("intrinsic", keys, obs_space, action_space, seed=1)
    collector = VectorCollector(lambda: games.make("gym/CartPole-v1"), 2, seed=0)
    logs = drive(original, collector, 40)
    assert any("losses/td" in log for log in logs)
    assert "charts/intrinsic_reward" in logs[-1] and "charts/extrinsic_reward" in logs[-1]
    if kind in ("rnd", "icm"):
        assert any(f"losses/{kind}" in log for log in logs)
    save_checkpoint(tmp_path / "wrapped.ckpt", {"learner": original.state_dict()})
    # Another seed: the RND target, the hash projection and every generator must come from the state.
    restored = build_learner("intrinsic", keys, obs_space, action_space, seed=7)
    restored.load_state_dict(load_checkpoint(tmp_path / "wrapped.ckpt")[0]["learner"])
    drive_in_lockstep(original, restored, collector, 30)
    # The same bonuses went into both replays.
    stored = np.arange(len(original.inner.buffer))
    np.testing.assert_array_equal(original.inner.buffer.get(stored).rewards, restored.inner.buffer.get(stored).rewards)
    assert original.inner.buffer.get(stored).rewards.max() > 1.0  # CartPole pays 1; the bonus is on top

    other = build_learner("intrinsic", {"inner": "dqn", "kind": "simhash" if kind == "count" else "count",
                                        "inner_config": DQN_SMALL}, obs_space, action_space, 0)
    with pytest.raises(CheckpointError, match="kind"):
        other.load_state_dict(original.state_dict())


def test_wrapped_ppo_and_tabular_learners_learn_through_the_wrapper(tmp_path: Path) -> None:
    env = games.make("gym/CartPole-v1")
    ppo = build_learner("intrinsic", {"inner": "ppo", "kind": "rnd", "inner_config": {"rollout_steps": 32, "minibatch_size": 16,
                                                                                        "num_epochs": 1},
                                      "rnd": MODEL_SMALL}, env.observation_space("agent_0"), env.action_space("agent_0"), 0)
    logs = drive(ppo, VectorCollector(lambda: games.make("gym/CartPole-v1"), 2, seed=0), 32)
    assert any("losses/policy" in log and "losses/rnd" in log for log in logs)
    cliff = games.make("gym/CliffWalking-v1")
    tabular = build_learner("intrinsic", {"inner": "tabular_q", "kind": "count", "inner_config": {"alpha": 0.5}},
                            cliff.observation_space("agent_0"), cliff.action_space("agent_0"), 0)
    drive(tabular, VectorCollector(lambda: games.make("gym/CliffWalking-v1"), 1, seed=0), 50)
    assert tabular.bonus.counts and len(tabular.bonus.counts) <= 48


def test_a_training_run_with_a_wrapped_learner_resumes_exactly(tmp_path: Path) -> None:
    import json

    from marl.train import resume, train

    def config(steps: int):
        return train_config_from_dict({"train": {
            "game": "gym/CartPole-v1", "learner": "intrinsic", "num_envs": 2, "num_env_steps": steps, "eval_every": 100,
            "eval_episodes": 1, "checkpoint_every": 100, "log_every": 100,
            "learner_config": {"inner": "dqn", "kind": "rnd", "coef": 0.5, "rnd": MODEL_SMALL,
                               "inner_config": {**DQN_SMALL, "learning_starts": 50}}}})

    def rows(directory: Path) -> list[dict]:
        lines = (directory / "metrics.jsonl").read_text(encoding="utf-8").splitlines()
        return [{k: v for k, v in json.loads(line).items() if k not in ("wall_time", "charts/env_steps_per_second")}
                for line in lines]

    train(config(300), tmp_path / "whole", progress=False)
    train(config(200), tmp_path / "halves", progress=False)
    resume(tmp_path / "halves", ["num_env_steps=300"], progress=False)
    whole = rows(tmp_path / "whole")
    assert whole == rows(tmp_path / "halves")
    assert "losses/agent_0/rnd" in whole[-1] and "charts/agent_0/extrinsic_reward" in whole[-1]


def test_every_agent_of_a_multi_agent_run_gets_its_own_wrapper(tmp_path: Path) -> None:
    from marl.train import Trainer

    config = train_config_from_dict({"train": {
        "game": "matrix/rps", "learner": "intrinsic", "num_env_steps": 200, "eval_every": 0, "eval_episodes": 0,
        "checkpoint_every": 0, "log_every": 100,
        "learner_config": {"inner": "dqn", "kind": "count", "inner_config": DQN_SMALL}}})
    trainer = Trainer(config, tmp_path / "run")
    learners = trainer.learners.independent.learners
    assert len(learners) == 2 and all(isinstance(learner, IntrinsicLearner) for learner in learners.values())
    first, second = learners.values()
    assert first.bonus is not second.bonus and first.inner is not second.inner


# --- configuration --------------------------------------------------------------------------------


@pytest.mark.parametrize("overrides, path", [
    ({"coef": -1.0}, "coef"),
    ({"coef": "big"}, "coef"),
    ({"kind": "novelty"}, "kind"),
    ({"bogus": 1}, "bogus"),
    ({"inner": "dqnn"}, "inner"),
    ({"inner_config": {"gamma": 2.0}}, r"inner_config\.gamma"),
    ({"rnd": {"learning_rate": 0.0}}, r"rnd\.learning_rate"),
    ({"rnd": {"obs_clip": -5.0}}, r"rnd\.obs_clip"),
    ({"rnd": {"intrinsic_gamma": 1.5}}, r"rnd\.intrinsic_gamma"),
    ({"kind": "icm", "icm": {"forward_weight": 2.0}}, r"icm\.forward_weight"),
    ({"kind": "simhash", "simhash": {"bits": 0}}, r"simhash\.bits"),
    ({"icm": {"feature_dim": 8}}, "icm"),  # a section of another kind
])
def test_bad_config_values_raise_config_error_naming_the_key(overrides: dict, path: str) -> None:
    keys = {"inner": "dqn", "kind": "rnd", **overrides}
    with pytest.raises(ConfigError, match=rf"^train\.learner_config\.{path}: "):
        learner_config("intrinsic", keys, "train")
    with pytest.raises(ConfigError, match=rf"^train\.agents\.agent_0\.learner_config\.{path}: "):
        train_config_from_dict({"train": {"game": "gym/CartPole-v1", "learner": "ppo",
                                          "agents": {"agent_0": {"learner": "intrinsic", "learner_config": keys}}}})


def test_missing_keys_and_configs_built_in_python_are_checked_too() -> None:
    with pytest.raises(ConfigError, match=r"^train\.learner_config\.inner: missing required key"):
        learner_config("intrinsic", {"kind": "rnd"}, "train")
    with pytest.raises(ConfigError, match=r"^train\.learner_config\.kind: missing required key"):
        learner_config("intrinsic", {"inner": "dqn"}, "train")
    with pytest.raises(ConfigError, match=r"^intrinsic\.coef: "):
        IntrinsicConfig(inner="dqn", kind="rnd", coef=-1.0)
    with pytest.raises(ConfigError, match=r"^intrinsic\.inner_config\.num_actions: set from the game"):
        IntrinsicConfig(inner="tabular_q", kind="count", inner_config={"num_actions": 4})
    config = learner_config("intrinsic", {"inner": "dqn", "kind": "icm", "icm": {"feature_dim": 8}}, "train")
    assert isinstance(config, IntrinsicConfig) and config.icm.feature_dim == 8 and config.model() is config.icm
