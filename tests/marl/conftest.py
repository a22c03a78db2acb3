"""Fixtures shared by the tests of marl's learners and trainers."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
import pytest

from marl.core import Transitions


def make_batch(obs, actions, rewards, next_obs, terminated=None, truncated=None, env=None, episode=None, mask=None) -> Transitions:
    """Transitions from lists: observations as float32 rows `[B, ·]`, flags default to False, optional env/episode ids and masks."""
    n = len(rewards)
    info = {}
    if env is not None:
        info["env_index"] = np.asarray(env, dtype=np.int64)
    if episode is not None:
        info["episode_id"] = np.asarray(episode, dtype=np.int64)
    return Transitions(
        obs=np.asarray(obs, dtype=np.float32).reshape(n, -1),
        actions=np.asarray(actions),
        rewards=np.asarray(rewards, dtype=np.float32),
        next_obs=np.asarray(next_obs, dtype=np.float32).reshape(n, -1),
        terminated=np.zeros(n, bool) if terminated is None else np.asarray(terminated, bool),
        truncated=np.zeros(n, bool) if truncated is None else np.asarray(truncated, bool),
        legal_mask=None if mask is None else np.asarray(mask, dtype=np.int8),
        next_legal_mask=None if mask is None else np.asarray(mask, dtype=np.int8),
        info=info,
    )


@pytest.fixture
def batch() -> Callable[..., Transitions]:
    """`make_batch`: a small batch of transitions written out by hand."""
    return make_batch


@pytest.fixture
def train_joint() -> Callable[..., Any]:
    """``train_joint(tmp_path, trainer, game, trainer_config, steps, seed=0, name="run", eval_episodes=0)``: a finished Trainer.

    Runs `marl.train.Trainer` for `steps` env steps on 4 copies with a joint trainer, without
    periodic evaluation or checkpoints (``eval_episodes`` > 0: one final evaluation).
    """
    from marl.config import train_config_from_dict
    from marl.train import Trainer

    def run(tmp_path, trainer: str, game: str, trainer_config: dict, steps: int, seed: int = 0, name: str = "run",
            eval_episodes: int = 0) -> Trainer:
        config = train_config_from_dict({"train": {
            "game": game, "trainer": trainer, "trainer_config": trainer_config, "num_envs": 4, "num_env_steps": steps,
            "seed": seed, "eval_every": 0, "eval_episodes": eval_episodes, "checkpoint_every": 0, "log_every": steps,
        }})
        runner = Trainer.create(config, tmp_path / name)
        runner.run(progress=False)
        return runner

    return run


@pytest.fixture
def check_joint_resume() -> Callable[..., None]:
    """``check_joint_resume(original, restored, params, steps)``: after `restored` loads `original`'s state, both take the same next update.

    The batch is `steps` collector steps on 4 copies (collector seed 3) with `original`'s exploring
    policies; `params(trainer)` lists the tensors that must then be equal.
    """
    import torch

    from marl.collector import VectorCollector

    def check(original, restored, params: Callable[[Any], list], steps: int) -> None:
        restored.load_state_dict(original.state_dict())
        batch = VectorCollector(original.game.make_env, 4, 3).collect(original.policies(explore=True), steps)
        for trainer in (original, restored):
            trainer.observe(batch)
            assert trainer.update()
        assert all(torch.equal(x, y) for x, y in zip(params(original), params(restored)))

    return check
