"""A batched switch riddle: B episodes of `games.switch_riddle` stepped at once in numpy (for DIAL, A13.264).

DIAL trains on batches of 32 parallel episodes whose messages are real-valued tensors routed by
the trainer; stepping 32 PettingZoo envs agent-dict by agent-dict costs more than the network
itself, and no vectorised-env library knows the riddle, so this re-implements its dynamics
(the module docstring of `games.switch_riddle` is the specification) on arrays:

- ``reset(visits=None)`` draws every episode's schedule i.i.d. uniform on {0, .., n-1}
  (``rng.integers(0, n, size=(B, T))``) or takes a fixed ``[B, T]`` schedule; switch off.
- ``step(tell, message)`` takes, per episode, the action of *today's visitor* only
  (the others' actions have no effect in the riddle): ``tell = 1`` ends the episode with +1 if
  every prisoner is among the visitors of days 0..t, else -1; otherwise the switch becomes
  ``message`` and the deadline (day T-1) ends it with reward 0.
- Episodes that are over stay over: their lanes report reward 0, ``alive = False``, and their
  actions are ignored, so every lane can be stepped for all T days (which is what DIAL does).

`tests/marl/test_switch_batch.py` drives this and the PettingZoo env with the same schedules and
actions and compares observations, rewards and terminations exactly, and compares the laws of
(length, return) under a random policy with seeded schedules.
"""

from __future__ import annotations

import numpy as np

from games.switch_riddle import horizon
from marl.errors import MarlError

__all__ = ["BatchedSwitchRiddle"]


class BatchedSwitchRiddle:
    """``batch_size`` independent n-prisoner switch riddles in lockstep (numpy arrays, one row per episode)."""

    def __init__(self, n: int, batch_size: int, rng: np.random.Generator) -> None:
        """`batch_size` riddles of `n` prisoners whose schedules `reset` draws from `rng`."""
        self.n = int(n)
        self.horizon = horizon(self.n)
        self.batch_size = int(batch_size)
        self.rng = rng
        self.schedule = np.zeros((self.batch_size, self.horizon), dtype=np.int64)
        self.day = 0
        self.bit = np.zeros(self.batch_size, dtype=np.int64)
        self.visited = np.zeros((self.batch_size, self.n), dtype=bool)
        self.alive = np.zeros(self.batch_size, dtype=bool)
        self.length = np.zeros(self.batch_size, dtype=np.int64)
        self.episode_return = np.zeros(self.batch_size, dtype=np.float64)

    def reset(self, visits: np.ndarray | None = None) -> np.ndarray:
        """Start B episodes (schedules drawn, or the given ``[B, T]`` ones); returns the observations ``[B, n, 3]``."""
        if visits is None:
            self.schedule = self.rng.integers(0, self.n, size=(self.batch_size, self.horizon))
        else:
            schedule = np.asarray(visits)
            if schedule.shape != (self.batch_size, self.horizon) or schedule.min() < 0 or schedule.max() >= self.n:
                raise MarlError(f"batched switch riddle: visits must be [{self.batch_size}, {self.horizon}] indices in [0, {self.n - 1}]")
            self.schedule = schedule.astype(np.int64)
        self.day = 0
        self.bit = np.zeros(self.batch_size, dtype=np.int64)
        self.visited = np.zeros((self.batch_size, self.n), dtype=bool)
        self.visited[np.arange(self.batch_size), self.schedule[:, 0]] = True
        self.alive = np.ones(self.batch_size, dtype=bool)
        self.length = np.zeros(self.batch_size, dtype=np.int64)
        self.episode_return = np.zeros(self.batch_size, dtype=np.float64)
        return self.observations()

    def visitor(self) -> np.ndarray:
        """Today's visitor of every episode, ``[B]`` (meaningful only where ``alive``)."""
        return self.schedule[:, min(self.day, self.horizon - 1)]

    def in_room(self) -> np.ndarray:
        """``[B, n]`` float32: 1 for today's visitor of a live episode."""
        room = np.zeros((self.batch_size, self.n), dtype=np.float32)
        rows = np.flatnonzero(self.alive)
        room[rows, self.visitor()[rows]] = 1.0
        return room

    def observations(self) -> np.ndarray:
        """``[B, n, 3]``: ``[in_room, bit, day / T]`` per prisoner, as the PettingZoo env's (0 for lanes already over)."""
        obs = np.zeros((self.batch_size, self.n, 3), dtype=np.float32)
        room = self.in_room()
        obs[:, :, 0] = room
        obs[:, :, 1] = room * self.bit[:, None]
        obs[:, :, 2] = np.where(self.alive[:, None], np.float32(self.day / self.horizon), 0.0)
        return obs

    def step(self, tell: np.ndarray, message: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply each visitor's ``(tell, message)`` ``[B]``: ``(observations, rewards, terminated)``; dead lanes get 0 / False."""
        if self.day >= self.horizon or not self.alive.any():
            raise MarlError("batched switch riddle: step() after every episode ended; call reset()")
        tell = np.asarray(tell, dtype=np.int64).reshape(self.batch_size)
        message = np.asarray(message, dtype=np.int64).reshape(self.batch_size)
        alive = self.alive
        telling = alive & (tell == 1)
        reward = np.where(telling, np.where(self.visited.all(axis=1), 1.0, -1.0), 0.0)
        quiet = alive & ~telling
        self.bit = np.where(quiet, message, self.bit)
        terminated = telling | (quiet & (self.day == self.horizon - 1))
        self.length += alive
        self.episode_return += reward
        self.alive = alive & ~terminated
        self.day += 1
        if self.day < self.horizon:
            rows = np.flatnonzero(self.alive)
            self.visited[rows, self.schedule[rows, self.day]] = True
        obs = self.observations()
        # The observation that comes with an episode's end is [0, 0, (t + 1) / T] for everyone.
        obs[terminated, :, 2] = np.float32(self.day / self.horizon)
        return obs, reward, terminated
