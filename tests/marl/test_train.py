"""marl.train: learning, exact resume (also after SIGKILL), divergence, sharing and opponents, outputs."""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from marl.checkpoint import load_checkpoint, read_meta
from marl.config import TrainConfig, train_config_from_dict
from marl.errors import CheckpointError, ConfigError, MarlError
from marl.learners import registry
from marl.learners.tabular import TabularQLearning
from marl.train import Trainer, resume, train

from kill_support import kill_at_first_checkpoint


@pytest.fixture
def register_tabular():
    """``register_tabular(name, learner class, config class)``: a test learner in the registry for one test."""
    names: list[str] = []

    def register(name: str, learner_class: type, config_class: type) -> None:
        registry.register_learner(name, learner_class, config_class, tabular=True)
        names.append(name)

    yield register
    for name in names:
        registry.unregister_learner(name)


torch.set_num_threads(1)


def cliff(**train_keys: Any) -> TrainConfig:
    """Tabular Q-learning on CliffWalking: 4 copies, alpha 0.5, undiscounted."""
    data = {
        "game": "gym/CliffWalking-v1",
        "learner": "tabular_q",
        "learner_config": {"alpha": 0.5, "gamma": 1.0},
        "num_envs": 4,
        "num_env_steps": 4000,
        "eval_every": 0,
        "eval_episodes": 1,
        "checkpoint_every": 2000,
        "log_every": 500,
        **train_keys,
    }
    return train_config_from_dict({"train": data})


def q_table(directory: Path, agent: str = "agent_0") -> tuple[np.ndarray, np.ndarray]:
    tensors, _ = load_checkpoint(directory / "checkpoint.pt")
    state = tensors["learners"]["independent"]["learners"][agent]
    return state["states"], state["q"]


def rows(directory: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (directory / "metrics.jsonl").read_text(encoding="utf-8").splitlines()]


def timeless(entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without the entries that measure time."""
    return [{k: v for k, v in row.items() if k not in ("wall_time", "charts/env_steps_per_second")} for row in entries]


# --- learning -----------------------------------------------------------------------------------


def test_tabular_q_learns_the_optimal_cliff_path(tmp_path: Path) -> None:
    summary = train(cliff(eval_every=2000), tmp_path / "run", progress=False)
    assert summary["status"] == "finished" and summary["env_steps"] == 4000
    # The optimal path runs along the cliff edge: 13 moves, -1 each.
    assert summary["eval"]["eval/agent_0/mean_return"] == -13.0
    assert summary["eval"]["eval/mean_length"] == 13.0
    assert summary["checkpoint_env_steps"] == 4000
    files = {p.name for p in (tmp_path / "run").iterdir()}
    assert {"config.yaml", "metrics.jsonl", "checkpoint.pt", "summary.json"} <= files
    assert not [name for name in files if name.endswith(".tmp")]
    assert json.loads((tmp_path / "run" / "summary.json").read_text()) == json.loads(json.dumps(summary))

    entries = rows(tmp_path / "run")
    assert [r["env_steps"] for r in entries] == [500 * k for k in range(1, 9)]
    for row in entries:
        assert set(row) >= {"env_steps", "wall_time", "losses/agent_0/td_error", "charts/agent_0/epsilon"}
        assert all(k in ("env_steps", "wall_time") or k.split("/")[0] in ("losses", "charts", "eval") for k in row)
    assert "eval/agent_0/mean_return" in entries[3] and "eval/agent_0/mean_return" in entries[7]
    assert entries[-1]["charts/agent_0/episode_return"] > -100  # training episodes stopped falling off the cliff


# --- resume ------------------------------------------------------------------------------------------


def test_resume_continues_exactly_as_the_uninterrupted_run(tmp_path: Path) -> None:
    train(cliff(eval_every=1000), tmp_path / "whole", progress=False)
    first = train(cliff(eval_every=1000, num_env_steps=2000), tmp_path / "halves", progress=False)
    assert first["env_steps"] == 2000 and read_meta(tmp_path / "halves" / "checkpoint.pt")["env_steps"] == 2000
    second = resume(tmp_path / "halves", ["num_env_steps=4000"], progress=False)
    assert second["env_steps"] == 4000

    states_a, q_a = q_table(tmp_path / "whole")
    states_b, q_b = q_table(tmp_path / "halves")
    np.testing.assert_array_equal(states_a, states_b)
    np.testing.assert_array_equal(q_a, q_b)
    assert timeless(rows(tmp_path / "whole")) == timeless(rows(tmp_path / "halves"))
    assert second["eval"] == json.loads((tmp_path / "whole" / "summary.json").read_text())["eval"]


def test_resume_refuses_to_change_what_the_checkpoint_fixes(tmp_path: Path) -> None:
    train(cliff(num_env_steps=1000), tmp_path / "run", progress=False)
    with pytest.raises(ConfigError, match=r"^train.learner_config.alpha: cannot change when resuming"):
        Trainer.resume_from(tmp_path / "run", ["learner_config.alpha=0.1"])
    with pytest.raises(ConfigError, match=r"not a training run directory"):
        Trainer.resume_from(tmp_path / "nothing")
    # A finished run resumed without more steps just reports again.
    assert resume(tmp_path / "run", progress=False)["env_steps"] == 1000
    # A new run refuses a directory that holds one.
    with pytest.raises(ConfigError, match=r"already holds a training run; continue it with `marl train --resume"):
        Trainer.create(cliff(), tmp_path / "run")


def test_resume_before_the_first_checkpoint_starts_over_and_a_corrupt_checkpoint_is_refused(tmp_path: Path) -> None:
    reference = train(cliff(num_env_steps=1000, checkpoint_every=0), tmp_path / "reference", progress=False)
    trainer = Trainer.create(cliff(num_env_steps=1000, checkpoint_every=0), tmp_path / "early")
    (tmp_path / "early" / "metrics.jsonl").write_text('{"env_steps": 500, "wall_ti', encoding="utf-8")  # killed mid-row
    del trainer
    summary = resume(tmp_path / "early", progress=False)
    assert summary["env_steps"] == 1000 and summary["eval"] == reference["eval"]
    assert timeless(rows(tmp_path / "early")) == timeless(rows(tmp_path / "reference"))

    path = tmp_path / "early" / "checkpoint.pt"
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(CheckpointError, match=r"truncated"):
        Trainer.resume_from(tmp_path / "early")


def test_a_run_killed_with_sigkill_resumes_from_its_last_checkpoint(tmp_path: Path) -> None:
    config = tmp_path / "cliff.yaml"
    config.write_text(
        "train:\n  game: gym/CliffWalking-v1\n  learner: tabular_q\n  learner_config: {alpha: 0.5, gamma: 1.0}\n"
        "  num_envs: 4\n  num_env_steps: 12000\n  eval_every: 0\n  eval_episodes: 1\n  checkpoint_every: 1000\n"
        "  log_every: 500\n",
        encoding="utf-8",
    )
    run_dir = tmp_path / "killed"
    checkpoint = run_dir / "checkpoint.pt"
    kill_at_first_checkpoint(tmp_path, ["train", str(config), "--out", str(run_dir)], checkpoint)
    killed_at = read_meta(checkpoint)["env_steps"]
    assert 1000 <= killed_at < 12000
    assert not (run_dir / "summary.json").exists()

    summary = resume(run_dir, progress=False)
    assert summary["status"] == "finished" and summary["env_steps"] == 12000
    # Identical to a run that was never interrupted.
    reference = tmp_path / "reference"
    train(train_config_from_dict({"train": {**_yaml(config)}}), reference, progress=False)
    for a, b in zip(q_table(run_dir), q_table(reference)):
        np.testing.assert_array_equal(a, b)
    assert timeless(rows(run_dir)) == timeless(rows(reference))


def _yaml(path: Path) -> dict[str, Any]:
    import yaml

    return yaml.safe_load(path.read_text(encoding="utf-8"))["train"]


# --- divergence ------------------------------------------------------------------------------------


class NaNAfter(TabularQLearning):
    """Tabular Q-learning whose table and loss turn NaN once it has made `limit` TD updates (test only)."""

    algorithm = "q_learning"
    limit = 2400

    def update(self) -> dict[str, float]:
        metrics = super().update()
        if self.num_updates > self.limit:
            self._q[:] = np.nan
            metrics["losses/td_error"] = float("nan")
        return metrics


def test_a_nan_loss_stops_the_run_and_keeps_the_last_good_checkpoint(tmp_path: Path, register_tabular) -> None:
    from marl.learners.tabular import TabularConfig

    register_tabular("nan_q", NaNAfter, TabularConfig)
    config = cliff(learner="nan_q", checkpoint_every=1000, num_env_steps=4000)
    with pytest.raises(MarlError) as caught:
        train(config, tmp_path / "run", progress=False)
    message = str(caught.value)
    assert message.startswith("training diverged at env step 2404: losses/agent_0/td_error is nan")
    assert f"the last good checkpoint {tmp_path / 'run' / 'checkpoint.pt'} (env step 2000) is kept" in message
    assert read_meta(tmp_path / "run" / "checkpoint.pt")["env_steps"] == 2000
    _, q = q_table(tmp_path / "run")
    assert np.isfinite(q).all() and q.size
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "diverged" and summary["checkpoint_env_steps"] == 2000
    assert all(row["env_steps"] <= 2000 or math.isfinite(row.get("losses/agent_0/td_error", 0.0)) for row in rows(tmp_path / "run"))


# --- sharing, opponents, evaluation ------------------------------------------------------------------


def test_parameter_sharing_with_one_agent_on_its_own_learner(tmp_path: Path) -> None:
    config = train_config_from_dict({"train": {
        "game": "mpe/simple_spread?N=3", "learner": "tabular_q", "parameter_sharing": True,
        "agents": {"agent_2": {"learner": "sarsa"}}, "num_envs": 2, "num_env_steps": 100,
        "eval_every": 0, "eval_episodes": 2, "checkpoint_every": 0, "log_every": 50,
    }})
    trainer = Trainer.create(config, tmp_path / "run")
    assert trainer.learners.shared_agents == ["agent_0", "agent_1"] and trainer.learners.independent_agents == ["agent_2"]
    assert trainer.learner_names == {"shared": "tabular_q", "agent_2": "sarsa"}
    summary = trainer.run(progress=False)
    assert summary["env_steps"] == 100 and summary["eval_opponent"] == "learned"
    assert {"eval/agent_0/mean_return", "eval/agent_1/mean_return", "eval/agent_2/mean_return"} <= set(summary["eval"])
    tensors, _ = load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    assert tensors["learners"]["shared"]["group"] == ["agent_0", "agent_1"]
    shared_q = tensors["learners"]["shared"]["learner"]["q"]
    assert shared_q.shape[1] == 5 and len(shared_q) > 0
    assert any(key.startswith("losses/shared/") for row in rows(tmp_path / "run") for key in row)

    mixed = train_config_from_dict({"train": {"game": "matrix/rps", "learner": "tabular_q", "parameter_sharing": True,
                                              "agents": {"nobody": {}}}})
    with pytest.raises(ConfigError, match=r"^train.agents.nobody: unknown agent 'nobody' \(the game's agents: player_0, player_1\)"):
        Trainer(mixed, tmp_path / "x")
    everyone = train_config_from_dict({"train": {"game": "matrix/rps", "learner": "tabular_q",
                                                 "opponents": {"player_0": "uniform", "player_1": "uniform"}}})
    with pytest.raises(ConfigError, match=r"^train.opponents: every agent is a fixed opponent"):
        Trainer(everyone, tmp_path / "y")


def test_a_learner_against_a_fixed_opponent_and_win_rates_in_zero_sum_games(tmp_path: Path) -> None:
    # Prisoner's dilemma against a uniform-random opponent: defecting (action 1) is dominant.
    config = train_config_from_dict({"train": {
        "game": "matrix/prisoners_dilemma", "learner": "tabular_q", "learner_config": {"alpha": 0.1, "gamma": 0.0},
        "opponents": {"player_1": "uniform"}, "num_envs": 4, "num_env_steps": 2000, "eval_every": 0,
        "eval_episodes": 4, "checkpoint_every": 0,
    }})
    trainer = Trainer.create(config, tmp_path / "pd")
    summary = trainer.run(progress=False)
    assert summary["learners"] == {"player_0": "tabular_q"} and summary["eval_opponent"] == "learned"
    greedy = trainer.learners.policies(explore=False)["player_0"]
    assert greedy.action_probabilities(np.zeros((1, 4), dtype=np.float32))[0].tolist() == [0.0, 1.0]
    assert "eval/player_0/win_rate" not in summary["eval"]  # general-sum: no win rate
    _, q = q_table(tmp_path / "pd", "player_0")
    assert q.shape[1] == 2

    # Zero-sum biased rock-paper-scissors, both agents trained: each is evaluated against uniform
    # play, where its greedy action scores 25/3, 20/3 or -15 on average (uniform mixing scores 0).
    brps = train_config_from_dict({"train": {
        "game": "matrix/biased_rps", "learner": "tabular_q", "num_env_steps": 50, "eval_episodes": 600,
        "eval_every": 0, "checkpoint_every": 0, "num_envs": 8,
    }})
    trainer = Trainer.create(brps, tmp_path / "brps")
    result = trainer.run(progress=False)
    assert result["eval_opponent"] == "uniform"
    value_vs_uniform = np.array([25.0, 20.0, -45.0]) / 3  # rock, paper, scissors; same for both seats
    payoff_std = np.array([[0, -25, 50], [25, 0, -5], [-50, 5, 0]], dtype=float).std(axis=1)
    first_obs, _ = trainer.make_env().reset(seed=0)
    for agent, policy in trainer.learners.policies(explore=False).items():
        greedy = int(np.argmax(policy.action_probabilities(first_obs[agent][None])[0]))
        tolerance = 4 * payoff_std[greedy] / np.sqrt(600) + 1e-9
        assert result["eval"][f"eval/{agent}/mean_return"] == pytest.approx(value_vs_uniform[greedy], abs=tolerance)


def test_scalars_go_to_tensorboard_when_it_imports(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import types

    written: list[tuple[str, float, int]] = []
    opened: list[tuple[str, Any]] = []

    class SummaryWriter:
        def __init__(self, log_dir: str, purge_step: Any = None) -> None:
            opened.append((log_dir, purge_step))

        def add_scalar(self, key: str, value: float, step: int) -> None:
            written.append((key, value, step))

        def close(self) -> None:
            pass

    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", types.SimpleNamespace(SummaryWriter=SummaryWriter))
    train(cliff(num_env_steps=1000, eval_every=500), tmp_path / "run", progress=False)
    resume(tmp_path / "run", ["num_env_steps=1500"], progress=False)
    assert opened == [(str(tmp_path / "run" / "tensorboard"), None), (str(tmp_path / "run" / "tensorboard"), 1000)]
    keys = {key for key, _, _ in written}
    assert {"losses/agent_0/td_error", "charts/agent_0/epsilon", "eval/agent_0/mean_return"} <= keys
    assert "env_steps" not in keys and "wall_time" not in keys
    assert sorted({step for _, _, step in written}) == [500, 1000, 1500]


class Recording(TabularQLearning):
    """Tabular Q-learning that records the (env copy, episode id) of every transition it observes (test only)."""

    seen: list[tuple[int, int]] = []

    def observe(self, transitions: Any) -> None:
        super().observe(transitions)
        Recording.seen.extend(zip(transitions.info["env_index"].tolist(), transitions.info["episode_id"].tolist()))


def test_episodes_run_through_checkpoints(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, register_tabular) -> None:
    from collections import Counter

    from marl.learners.tabular import TabularConfig

    register_tabular("recording", Recording, TabularConfig)
    monkeypatch.setattr(Recording, "seen", [])
    # Random walks on CliffWalking last far longer than the 50 lockstep steps between two checkpoints.
    train(cliff(learner="recording", num_envs=2, num_env_steps=600, checkpoint_every=100, learner_config={"epsilon": 1.0}),
          tmp_path / "run", progress=False)
    for env in (0, 1):
        ids = [episode for k, episode in Recording.seen if k == env]
        assert ids == sorted(ids)
        assert {episode >> 32 for episode in ids} == {0}  # one collector for the whole run
        assert max(Counter(ids).values()) > 50  # an episode went on through a checkpoint


def test_a_checkpoint_from_elsewhere_is_refused(tmp_path: Path) -> None:
    from marl.checkpoint import save_checkpoint

    save_checkpoint(tmp_path / "run" / "checkpoint.pt", {"learner": {}}, {"env_steps": 5})
    with pytest.raises(CheckpointError, match=r"not a checkpoint of `marl train`"):
        Trainer.resume_from(tmp_path / "run")


# --- the loop's helpers ------------------------------------------------------------------------------


def test_a_game_handle_merges_the_id_options_and_builds_fresh_picklable_copies() -> None:
    import pickle

    from games.errors import GameError
    from marl.envs import game_handle

    handle = game_handle("matrix/biased_rps?rounds=3", {"rounds": 5})
    assert handle.game_id == "matrix/biased_rps" and handle.game_options == {"rounds": 5}
    assert handle.agents == ("player_0", "player_1") and handle.kind == "zero-sum"
    assert handle.action_spaces["player_0"].n == 3
    first, second = handle.make_env(), pickle.loads(pickle.dumps(handle.make_env))()
    assert first is not second and list(second.possible_agents) == list(handle.agents)
    first.reset(seed=0)
    rounds = 0
    while first.agents:
        first.step({a: 0 for a in first.agents})
        rounds += 1
    assert rounds == 5  # the options of `options` win over the id's query
    with pytest.raises(GameError, match="unknown game"):
        game_handle("matrix/no_such_game")


def test_the_metrics_window_restored_from_a_checkpoint_gives_the_same_row() -> None:
    from types import SimpleNamespace

    from marl.metrics import MetricsWindow, learner_key

    window = MetricsWindow()
    window.add_metrics({"losses/a/td": 1.0, "charts/a/eps": 0.5})
    window.add_metrics({"losses/a/td": 3.0})
    window.add_episodes(SimpleNamespace(returns={"a": [1.0, 3.0], "b": [9.0]}, lengths=[4, 6]), ["a"])
    window.steps = 10
    restored = MetricsWindow.from_state(window.state())
    row = window.flush(window.started + 2.0)
    assert restored.flush(restored.started + 2.0) == row
    assert row == {"charts/a/eps": 0.5, "losses/a/td": 2.0, "charts/episodes": 2.0, "charts/episode_length": 5.0,
                   "charts/a/episode_return": 2.0, "charts/env_steps_per_second": 5.0}
    assert not window.has_data()
    assert learner_key("agent_0/losses/td_error") == "losses/agent_0/td_error"
    assert learner_key("shared/charts/epsilon") == "charts/shared/epsilon"
    assert learner_key("joint/iteration") == "charts/joint/iteration"


def test_collect_and_update_offsets_the_episode_ids_of_later_segments() -> None:
    from marl.collector import VectorCollector
    from marl.independent import IndependentLearners
    from marl.learners.tabular import TabularConfig
    from marl.train import collect_and_update

    class Seen(TabularQLearning):
        def __init__(self) -> None:
            super().__init__(TabularConfig(num_actions=3))
            self.ids: list[int] = []

        def observe(self, transitions: Any) -> None:
            super().observe(transitions)
            self.ids.extend(transitions.info["episode_id"].tolist())

    import games

    for segment in (0, 3):
        learner = Seen()
        collector = VectorCollector(lambda: games.make("matrix/rps", rounds=2), 2, seed=1)
        done, update = collect_and_update(collector, IndependentLearners({"player_0": learner, "player_1": Seen()}), 4, segment)
        collector.close()
        assert done == 8 and isinstance(update, dict)
        assert learner.ids and min(learner.ids) >> 32 == segment and max(learner.ids) - (segment << 32) < 8
