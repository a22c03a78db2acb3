"""bsuite's Deep Sea (Osband et al. 2019, the ``bsuite`` package) as a one-agent PettingZoo ParallelEnv.

Deep Sea is an N×N grid: the agent starts at the top-left cell and falls one row per step, moving
one column left or right; the episode ends after N steps (termination, never truncation). Moving
right costs 0.01/N, and moving right from the bottom-right cell pays +1, so the optimal return
is 0.99 and the only rewarding trajectory is the one that moves right N times in a row. Which of
the actions 0 and 1 means "right" is drawn per cell, once, from ``mapping_seed`` — the mapping is
part of the task, fixed for the env's life (bsuite's sweep uses ``mapping_seed=42``), so a policy
cannot learn "always press 1". Dithering exploration (ε-greedy) reaches the treasure with
probability 2^-N per episode: deep exploration (A13.234–A13.240) is what the task measures.

The one agent is ``"agent_0"``, as for the gymnasium tasks (`games.gym_env`). Observation:
bsuite's own, a float32 N×N one-hot grid of the agent's cell (all zeros after the last step), in
``Box(0, 1, (N, N), float32)``; actions ``Discrete(2)``. Seeding: ``reset(seed=s)`` rebuilds the
bsuite environment with ``seed=s`` (the generator of the stochastic variant's transitions and
reward noise; the deterministic default draws nothing); ``reset()`` starts the next episode with
the generator as it is. The action mapping never depends on the reset seed.

Options (the keyword arguments of `DeepSeaParallelEnv`): ``size`` N, ``deterministic`` (False:
bsuite's "windy" variant, right fails with probability 1/N and the end cells add N(0, 1) reward
noise), ``mapping_seed``. bsuite is imported only when an environment is built.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv

from games.errors import GameError, GameOptionError

__all__ = ["AGENT", "DEFAULT_MAPPING_SEED", "DeepSeaParallelEnv", "make_deep_sea"]

AGENT = "agent_0"
DEFAULT_MAPPING_SEED = 42  # bsuite's deep_sea sweep (bsuite.experiments.deep_sea.sweep.SETTINGS)


def make_deep_sea(options: dict[str, Any]) -> "DeepSeaParallelEnv":
    """The Deep Sea env for the registry's resolved `options` (``size``, ``deterministic``, ``mapping_seed``)."""
    return DeepSeaParallelEnv(**options)


def _positive_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise GameOptionError(f"deep_sea option {name} must be an int >= {minimum}, got {value!r}")
    return int(value)


class DeepSeaParallelEnv(ParallelEnv):
    """bsuite's ``DeepSea(size, deterministic, seed, mapping_seed)`` as a ParallelEnv with the agent ``agent_0``."""

    metadata = {"name": "bsuite_deep_sea", "is_parallelizable": True, "render_modes": ["ansi"]}

    def __init__(self, size: int = 10, deterministic: bool = True, mapping_seed: int = DEFAULT_MAPPING_SEED,
                 render_mode: str | None = None) -> None:
        """An N×N Deep Sea (N = `size` ≥ 2) whose action mapping is drawn from `mapping_seed`."""
        self.size = _positive_int("size", size, 2)
        if not isinstance(deterministic, bool):
            raise GameOptionError(f"deep_sea option deterministic must be a bool, got {deterministic!r}")
        self.deterministic = deterministic
        self.mapping_seed = _positive_int("mapping_seed", mapping_seed, 0)
        if render_mode not in (None, "ansi"):
            raise GameOptionError(f"deep_sea renders only as 'ansi', not {render_mode!r}")
        self.render_mode = render_mode
        self.possible_agents = [AGENT]
        self.agents: list[str] = []
        self.observation_spaces = {AGENT: spaces.Box(0.0, 1.0, shape=(self.size, self.size), dtype=np.float32)}
        self.action_spaces = {AGENT: spaces.Discrete(2)}
        self.env = self._build(None)
        self._observation = np.zeros((self.size, self.size), dtype=np.float32)

    def _build(self, seed: int | None) -> Any:
        try:
            from bsuite.environments.deep_sea import DeepSea
        except ImportError:
            raise GameError("bsuite/deep_sea needs bsuite, an optional extra: pip install 'marl[bsuite]'") from None

        return DeepSea(size=self.size, deterministic=self.deterministic, seed=seed, mapping_seed=self.mapping_seed)

    @property
    def action_mapping(self) -> np.ndarray:
        """`[N, N]` int: the action that moves right in each cell (bsuite's ``_action_mapping``, fixed by mapping_seed)."""
        return np.asarray(self.env._action_mapping, dtype=np.int64).copy()

    def observation_space(self, agent: str) -> Any:
        """``Box(0, 1, (N, N), float32)`` (the same object every call)."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> Any:
        """``Discrete(2)`` (the same object every call)."""
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start an episode at the top-left cell; a `seed` rebuilds bsuite's env with it (module docstring)."""
        if seed is not None:
            self.env = self._build(int(seed))
        timestep = self.env.reset()
        self._observation = np.asarray(timestep.observation, dtype=np.float32)
        self.agents = [AGENT]
        return {AGENT: self._observation.copy()}, {AGENT: {}}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Apply agent_0's action (0 or 1); the episode terminates after N steps."""
        if not self.agents:
            raise GameError("the episode is over; call reset() before step()")
        if AGENT not in actions:
            raise GameError(f"missing action for {AGENT}")
        action = int(np.asarray(actions[AGENT]).reshape(()))
        if action not in (0, 1):
            raise GameError(f"deep_sea actions are 0 and 1, got {actions[AGENT]!r}")
        timestep = self.env.step(action)
        self._observation = np.asarray(timestep.observation, dtype=np.float32)
        terminated = bool(timestep.last())
        info: dict[str, Any] = {}
        if terminated:
            self.agents = []
            info = {"total_bad_episodes": int(self.env.bsuite_info()["total_bad_episodes"])}
        return (
            {AGENT: self._observation.copy()},
            {AGENT: float(timestep.reward)},
            {AGENT: terminated},
            {AGENT: False},
            {AGENT: info},
        )

    def render(self) -> str | None:
        """The grid as text (``A`` marks the agent), when made with ``render_mode="ansi"``."""
        if self.render_mode != "ansi":
            return None
        rows = ["".join("A" if cell else "." for cell in row) for row in self._observation]
        return "\n".join(rows)

    def state(self) -> np.ndarray:
        """The full state: the one-hot grid of the agent's cell (the observation; one agent sees everything)."""
        return self._observation.copy()

    def close(self) -> None:
        """Nothing to release."""
