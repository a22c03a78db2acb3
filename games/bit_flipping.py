"""Goal tasks with sparse rewards, as one-agent ParallelEnvs: HER's bit flipping, and a point reaching a goal.

`BitFlippingEnv` is the bit-flipping task of hindsight experience replay (Andrychowicz et al.
2017, section 3.1); `PointReachEnv` (end of the file) is its continuous-action counterpart.

The state is n bits and the goal another n bits, both drawn uniformly at each reset (drawn again
until they differ, so that no episode is over before it starts). Action i flips bit i. Every
step pays −1 unless the state equals the goal after it, which pays 0 and terminates the episode;
after n steps without success the episode is truncated (a time limit: the task goes on). The
reward is sparse in the paper's sense: a policy that has never reached a goal sees −1 everywhere,
and with n = 40 uniform exploration almost never does.

Observation of ``agent_0``: float32 ``[state bits (n), goal bits (n)]``: the achieved goal is the
first n entries and the desired goal the last n (the layout `marl.learners.her` is configured
with). Seeding: ``reset(seed=s)`` re-creates the env's generator from s.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from games.errors import GameOptionError, PolicyError

AGENT = "agent_0"
MAX_BITS = 1024  # a bound that catches typos such as n=40000


def _check_n(n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= int(n) <= MAX_BITS:
        raise GameOptionError(f"bit flipping option 'n' must be an int in [1, {MAX_BITS}], got {n!r}")
    return int(n)


class BitFlippingEnv(ParallelEnv):
    """n bits to flip into a goal pattern (module docstring)."""

    metadata = {"name": "bit_flipping_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, n: int = 10) -> None:
        self.n = _check_n(n)
        self.possible_agents = [AGENT]
        self.agents: list[str] = []
        self._observation_space = spaces.Box(0.0, 1.0, (2 * self.n,), np.float32)
        self._action_space = spaces.Discrete(self.n)
        self._rng = np.random.default_rng()
        self._state = np.zeros(self.n, dtype=np.int8)
        self._goal = np.zeros(self.n, dtype=np.int8)
        self._steps = 0

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Discrete:
        return self._action_space

    def _observe(self) -> dict[str, np.ndarray]:
        return {AGENT: np.concatenate([self._state, self._goal]).astype(np.float32)}

    def reset(self, seed: int | None = None, options: dict | None = None):
        """A fresh state and goal (different from each other), drawn from the env's generator."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._state = self._rng.integers(0, 2, self.n).astype(np.int8)
        self._goal = self._state.copy()
        while np.array_equal(self._goal, self._state):
            self._goal = self._rng.integers(0, 2, self.n).astype(np.int8)
        self._steps = 0
        self.agents = [AGENT]
        return self._observe(), {AGENT: {}}

    def step(self, actions: dict[str, Any]):
        """Flip the chosen bit; 0 and the end on reaching the goal, −1 otherwise; truncated after n steps."""
        if not self.agents:
            raise PolicyError("bit flipping: step() after the episode ended; call reset()")
        action = actions[AGENT]
        if isinstance(action, np.ndarray) and action.size == 1:
            action = action.reshape(()).item()
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)) or not 0 <= int(action) < self.n:
            raise PolicyError(f"bit flipping actions are ints in [0, {self.n}), got {action!r}")
        self._state[int(action)] ^= 1
        self._steps += 1
        success = bool(np.array_equal(self._state, self._goal))
        truncated = not success and self._steps >= self.n
        observations = self._observe()
        if success or truncated:
            self.agents = []
        return (observations, {AGENT: 0.0 if success else -1.0}, {AGENT: success}, {AGENT: truncated},
                {AGENT: {"is_success": success}})

    def close(self) -> None:
        """Nothing to release."""


class PointReachEnv(ParallelEnv):
    """A point in the square [−1, 1]² steered to a goal: HER's sparse reward with continuous actions.

    Position and goal are drawn uniformly at each reset (the goal again while it is already
    reached). The action, in [−1, 1]², moves the point by ``speed`` times itself (clipped to the
    square). A step that ends within ``tolerance`` of the goal in every coordinate pays 0 and
    terminates the episode; every other step pays −1; after ``max_steps`` the episode is truncated.
    Observation of ``agent_0``: float32 ``[position (2), goal (2)]``, the achieved goal first, as
    `BitFlippingEnv`'s.
    """

    metadata = {"name": "point_reach_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, max_steps: int = 50, tolerance: float = 0.05, speed: float = 0.1) -> None:
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or not 1 <= max_steps <= 10**6:
            raise GameOptionError(f"point reach option 'max_steps' must be an int in [1, 1000000], got {max_steps!r}")
        for name, value in (("tolerance", tolerance), ("speed", speed)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < float(value) <= 2:
                raise GameOptionError(f"point reach option {name!r} must be a number in (0, 2], got {value!r}")
        self.max_steps, self.tolerance, self.speed = int(max_steps), float(tolerance), float(speed)
        self.possible_agents = [AGENT]
        self.agents: list[str] = []
        self._observation_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self._action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._rng = np.random.default_rng()
        self._position = np.zeros(2)
        self._goal = np.zeros(2)
        self._steps = 0

    def observation_space(self, agent: str) -> spaces.Box:
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Box:
        return self._action_space

    def _observe(self) -> dict[str, np.ndarray]:
        return {AGENT: np.concatenate([self._position, self._goal]).astype(np.float32)}

    def _reached(self) -> bool:
        return bool(np.all(np.abs(self._position - self._goal) <= self.tolerance))

    def reset(self, seed: int | None = None, options: dict | None = None):
        """A fresh position and goal, not yet within reach of each other."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._position = self._rng.uniform(-1.0, 1.0, 2)
        self._goal = self._position.copy()
        while self._reached():
            self._goal = self._rng.uniform(-1.0, 1.0, 2)
        self._steps = 0
        self.agents = [AGENT]
        return self._observe(), {AGENT: {}}

    def step(self, actions: dict[str, Any]):
        """Move; 0 and the end within reach of the goal, −1 otherwise; truncated after ``max_steps``."""
        if not self.agents:
            raise PolicyError("point reach: step() after the episode ended; call reset()")
        action = np.asarray(actions[AGENT], dtype=np.float64).reshape(-1)
        if action.shape != (2,) or not np.all(np.isfinite(action)):
            raise PolicyError(f"point reach actions are 2 finite numbers, got {actions[AGENT]!r}")
        self._position = np.clip(self._position + self.speed * np.clip(action, -1.0, 1.0), -1.0, 1.0)
        self._steps += 1
        success = self._reached()
        truncated = not success and self._steps >= self.max_steps
        if success or truncated:
            self.agents = []
        return (self._observe(), {AGENT: 0.0 if success else -1.0}, {AGENT: success}, {AGENT: truncated},
                {AGENT: {"is_success": success}})

    def close(self) -> None:
        """Nothing to release."""
