"""A training run killed mid-episode and resumed ends bit for bit as the uninterrupted run, for every preset family.

Each case shrinks a preset of ``configs/train`` to a few hundred steps, runs it uninterrupted,
then runs it again, "kills" it (an exception out of ``run`` at an evaluation after the first
checkpoint, so rows past the checkpoint were written and must be cut) and resumes it from the
directory. The final checkpoints' learner and collector states and the metrics rows (minus
wall-time fields) must be identical. One case sends a real SIGKILL to a ``marl train`` process.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import yaml

from marl.checkpoint import load_checkpoint, read_meta, save_checkpoint
from marl.config import train_config_from_dict
from marl.train import Trainer, train

from kill_support import kill_at_first_checkpoint

REPO = Path(__file__).resolve().parents[2]
PRESETS = REPO / "configs" / "train"

torch.set_num_threads(1)


class Killed(Exception):
    """Raised from ``on_eval`` to stop a run the way a kill would: no final row, no final checkpoint."""


def preset(name: str, **keys: Any) -> dict[str, Any]:
    """The ``train`` table of ``configs/train/<name>.yaml`` with `keys` replaced (``*_config`` tables merged)."""
    data = yaml.safe_load((PRESETS / f"{name}.yaml").read_text(encoding="utf-8"))["train"]
    for key, value in keys.items():
        data[key] = {**data.get(key, {}), **value} if key.endswith("_config") else value
    data.pop("out", None)
    return data


def rows(directory: Path) -> list[dict[str, Any]]:
    timed = ("wall_time", "charts/env_steps_per_second")
    lines = (directory / "metrics.jsonl").read_text(encoding="utf-8").splitlines()
    return [{k: v for k, v in json.loads(line).items() if k not in timed} for line in lines]


# pyspiel's TabularBestResponseMDP (games.extensive.exploitability) sums in an order that is not fixed:
# the same table can give NashConv values one unit in the last place apart (seen: 2 values in 20 calls
# on Kuhn poker). Training state is compared bit for bit; these two evaluation numbers to 1e-12.
_EVALUATOR_KEYS = ("eval/nash_conv", "eval/exploitability")


def assert_same_rows(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert list(x) == list(y)
        for key in x:
            if key in _EVALUATOR_KEYS:
                assert math.isclose(x[key], y[key], rel_tol=1e-12, abs_tol=1e-15), key
            else:
                assert x[key] == y[key] or (x[key] != x[key] and y[key] != y[key]), key


def assert_same_tree(a: Any, b: Any, where: str = "") -> None:
    assert type(a) is type(b), where
    if isinstance(a, dict):
        assert list(a) == list(b), where
        for key in a:
            assert_same_tree(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_tree(x, y, f"{where}[{i}]")
    elif isinstance(a, torch.Tensor):
        assert a.dtype == b.dtype and torch.equal(a, b), where
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), where
    elif isinstance(a, float) and np.isnan(a):
        assert np.isnan(b), where
    else:
        assert a == b, where


def final_state(directory: Path) -> tuple[Any, Any]:
    tensors, _ = load_checkpoint(directory / "checkpoint.pt")
    return tensors["learners"], tensors["collector"]


def interrupted(data: dict[str, Any], directory: Path, kill_after: int) -> int:
    """Run `data` until its first evaluation after env step `kill_after`, then drop it; the checkpoint's step."""
    def stop(step: int, _: dict[str, float]) -> None:
        if step > kill_after:
            raise Killed(step)

    trainer = Trainer.create(train_config_from_dict({"train": data}), directory)
    with pytest.raises(Killed):
        trainer.run(progress=False, on_eval=stop)
    del trainer
    assert not (directory / "summary.json").exists()
    return int(read_meta(directory / "checkpoint.pt")["env_steps"])


def in_flight(collector: Any) -> int:
    """How many env copies of a saved collector were mid-episode."""
    return 0 if collector is None else sum(not copy["needs_reset"] for copy in collector["copies"])


# name, preset keys, the checkpoint interval; evaluations every `eval_every` steps stop the first run.
CASES = {
    "tabular_q_cliffwalking": preset("tabular_q_cliffwalking", num_env_steps=1200, learner_config={"epsilon": 0.5}),
    "sarsa_cliffwalking": preset("sarsa_cliffwalking", num_env_steps=1200, learner_config={"epsilon": 0.5}),
    "expected_sarsa_cliffwalking": preset("expected_sarsa_cliffwalking", num_env_steps=1200,
                                           learner_config={"epsilon": 0.5}),
    "iql_biased_rps": preset("iql_biased_rps", num_env_steps=1200, num_envs=3),
    "ppo_connect_four": preset("ppo_connect_four", num_env_steps=1200, num_envs=4, learner_config={
        "rollout_steps": 96, "minibatch_size": 32, "num_epochs": 2, "hidden_sizes": [16]}),
    "ppo_cartpole": preset("ppo_cartpole", num_env_steps=1200, learner_config={
        "rollout_steps": 96, "minibatch_size": 32, "num_epochs": 2, "lr_anneal_steps": 2000, "hidden_sizes": [16]}),
    "recurrent_ppo_masked_cartpole": preset("recurrent_ppo_masked_cartpole", num_env_steps=1200, num_envs=4,
                                            learner_config={"rollout_steps": 96, "minibatch_size": 4, "num_epochs": 2,
                                                            "sequence_length": 8, "lr_anneal_steps": 2000,
                                                            "hidden_sizes": [16], "recurrent_size": 8}),
    "recurrent_ppo_switch3": preset("recurrent_ppo_switch3", num_env_steps=600, num_envs=4, learner_config={
        "rollout_steps": 96, "minibatch_size": 8, "num_epochs": 2, "hidden_sizes": [16], "recurrent_size": 8}),
    "ippo_simple_spread": preset("ippo_simple_spread", num_env_steps=300, num_envs=2, learner_config={
        "rollout_steps": 90, "minibatch_size": 30, "num_epochs": 2, "lr_anneal_steps": 2000, "hidden_sizes": [16]}),
    "coma_simple_spread": preset("coma_simple_spread", num_env_steps=300, num_envs=2, trainer_config={
        "rollout_steps": 40, "minibatch_size": 30, "hidden_sizes": [16], "critic_hidden_sizes": [16]}),
    "iac_simple_spread": preset("iac_simple_spread", num_env_steps=300, num_envs=2, trainer_config={
        "rollout_steps": 40, "minibatch_size": 30, "hidden_sizes": [16], "critic_hidden_sizes": [16]}),
    "nfsp_kuhn": preset("nfsp_kuhn", num_env_steps=1200, num_envs=4, learner_config={
        "hidden_sizes": [16], "average_hidden_sizes": [16], "buffer_size": 500, "reservoir_size": 300,
        "anticipatory": 0.5, "batch_size": 16, "average_batch_size": 16, "learning_starts": 100,
        "average_learning_starts": 100, "train_frequency": 8, "average_train_frequency": 8,
        "target_update_interval": 10}),
}
SCHEDULE = {"eval_episodes": 1, "log_every": 100}


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_run_killed_mid_episode_resumes_bit_for_bit(name: str, tmp_path: Path) -> None:
    steps = CASES[name]["num_env_steps"]
    # Checkpoints at a third of the run, evaluations (where the first run is stopped) every 0.4 of it.
    data = {**CASES[name], **SCHEDULE, "checkpoint_every": steps // 3 + 7, "eval_every": steps * 2 // 5}
    train(train_config_from_dict({"train": data}), tmp_path / "whole", progress=False)

    checkpoint_step = interrupted(data, tmp_path / "killed", kill_after=steps // 3 + 7)
    assert steps // 3 + 7 <= checkpoint_step < 2 * (steps // 3 + 7)
    assert in_flight(final_state(tmp_path / "killed")[1]) > 0  # the checkpoint fell inside episodes
    # The killed session wrote rows past its checkpoint: the resume must cut them, not repeat them.
    assert rows(tmp_path / "killed")[-1]["env_steps"] > checkpoint_step
    summary = Trainer.resume_from(tmp_path / "killed").run(progress=False)
    assert summary["env_steps"] == steps

    assert_same_rows(rows(tmp_path / "killed"), rows(tmp_path / "whole"))
    for a, b in zip(final_state(tmp_path / "whole"), final_state(tmp_path / "killed")):
        assert_same_tree(a, b)


SELF_COLLECTING = {
    "dial_switch3": preset("dial_switch3", num_env_steps=6 * 4 * 12, log_every=24, trainer_config={
        "hidden_size": 8, "num_layers": 1, "batch_size": 4, "target_update_interval": 3}),
    "rial_switch3": preset("rial_switch3", num_env_steps=6 * 4 * 12, log_every=24, trainer_config={
        "hidden_size": 8, "num_layers": 1, "batch_size": 4, "target_update_interval": 3}),
    "alphazero_tic_tac_toe": preset("alphazero_tic_tac_toe", num_env_steps=160, log_every=20, trainer_config={
        "hidden_sizes": [8], "num_simulations": 4, "games_per_step": 2, "batch_size": 8, "min_buffer": 8,
        "train_steps": 2, "eval_simulations": 4, "buffer_size": 200}),
}


@pytest.mark.parametrize("name", sorted(SELF_COLLECTING))
def test_trainers_that_play_their_own_episodes_resume_bit_for_bit(name: str, tmp_path: Path) -> None:
    # DIAL, RIAL and AlphaZero play whole episodes in each train_step: their checkpoints fall between episodes.
    steps = SELF_COLLECTING[name]["num_env_steps"]
    data = {**SELF_COLLECTING[name], "eval_episodes": 2, "checkpoint_every": steps // 3, "eval_every": steps // 2}
    train(train_config_from_dict({"train": data}), tmp_path / "whole", progress=False)
    interrupted(data, tmp_path / "killed", kill_after=steps // 3)
    Trainer.resume_from(tmp_path / "killed").run(progress=False)
    assert rows(tmp_path / "killed") == rows(tmp_path / "whole")
    for a, b in zip(final_state(tmp_path / "whole"), final_state(tmp_path / "killed")):
        assert_same_tree(a, b)


def test_checkpoints_no_longer_change_the_run(tmp_path: Path) -> None:
    # Episodes run through checkpoints: a run checkpointed often learns exactly what one never checkpointed does.
    data = {**CASES["ppo_connect_four"], **SCHEDULE, "eval_every": 0}
    train(train_config_from_dict({"train": {**data, "checkpoint_every": 0}}), tmp_path / "once", progress=False)
    train(train_config_from_dict({"train": {**data, "checkpoint_every": 101}}), tmp_path / "often", progress=False)
    assert rows(tmp_path / "often") == rows(tmp_path / "once")
    assert_same_tree(final_state(tmp_path / "often")[0], final_state(tmp_path / "once")[0])


def test_an_episode_that_does_not_replay_is_restarted_with_one_warning(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    # An env that is not deterministic given its seed and actions, simulated by a checkpoint whose logged
    # env calls were altered: the resume says so in one line, starts new episodes, and the run then differs.
    data = {**CASES["tabular_q_cliffwalking"], **SCHEDULE, "checkpoint_every": 407, "eval_every": 480}
    train(train_config_from_dict({"train": data}), tmp_path / "whole", progress=False)
    checkpoint_step = interrupted(data, tmp_path / "killed", kill_after=407)
    path = tmp_path / "killed" / "checkpoint.pt"
    tensors, meta = load_checkpoint(path)
    copy = next(c for c in tensors["collector"]["copies"] if not c["needs_reset"] and c["log"])
    # From the start cell, moving right (1) is a step into the cliff (-100); every other move costs -1.
    copy["log"][0] = {agent: 0 if action == 1 else 1 for agent, action in copy["log"][0].items()}
    save_checkpoint(path, tensors, meta)

    capsys.readouterr()
    Trainer.resume_from(tmp_path / "killed").run(progress=False)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        "warning: resuming gym/CliffWalking-v1 restarts the episodes that were in flight (env copy ")
    whole, resumed = rows(tmp_path / "whole"), rows(tmp_path / "killed")
    before = [row for row in whole if row["env_steps"] <= checkpoint_step]
    assert resumed[: len(before)] == before  # identical up to the checkpoint
    assert resumed[len(before):] != whole[len(before):]  # then the restarted episodes show
    learned = final_state(tmp_path / "whole")[0]["independent"]["learners"]["agent_0"]["q"]
    assert not np.array_equal(final_state(tmp_path / "killed")[0]["independent"]["learners"]["agent_0"]["q"], learned)


def test_a_sigkilled_ppo_run_resumes_bit_for_bit(tmp_path: Path) -> None:
    data = {**CASES["ppo_connect_four"], **SCHEDULE, "num_env_steps": 3000, "checkpoint_every": 257, "eval_every": 0}
    config = tmp_path / "run.yaml"
    config.write_text(yaml.safe_dump({"train": data}), encoding="utf-8")
    run_dir = tmp_path / "killed"
    checkpoint = run_dir / "checkpoint.pt"
    kill_at_first_checkpoint(tmp_path, ["train", str(config), "--out", str(run_dir)], checkpoint)
    assert 257 <= read_meta(checkpoint)["env_steps"] < 3000 and not (run_dir / "summary.json").exists()
    assert in_flight(final_state(run_dir)[1]) > 0

    Trainer.resume_from(run_dir).run(progress=False)
    train(train_config_from_dict({"train": data}), tmp_path / "whole", progress=False)
    assert rows(run_dir) == rows(tmp_path / "whole")
    for a, b in zip(final_state(tmp_path / "whole"), final_state(run_dir)):
        assert_same_tree(a, b)
