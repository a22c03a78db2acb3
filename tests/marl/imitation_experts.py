"""Scripted experts and their demonstrations, shared by the imitation tests (no training needed)."""

from __future__ import annotations

import numpy as np

from marl.imitation.demonstrations import Demonstrations, record_demonstrations

CARTPOLE = "gym/CartPole-v1"


class CartPoleExpert:
    """A linear controller that keeps CartPole up for all 500 steps on the seeds the tests use."""

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """Push right when the pole leans or swings right."""
        obs = np.asarray(obs, dtype=np.float64)
        return (3.0 * obs[:, 2] + obs[:, 3] + 0.1 * obs[:, 1] > 0).astype(np.int64)


def cartpole_demonstrations(episodes: int, seed: int = 0) -> Demonstrations:
    """`episodes` episodes of `CartPoleExpert`."""
    return record_demonstrations(CARTPOLE, None, {"agent_0": CartPoleExpert()}, episodes=episodes, seed=seed,
                                 source="CartPoleExpert")
