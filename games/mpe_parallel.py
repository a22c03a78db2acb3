"""`MPEParallelEnv`: mpe2's raw scenarios served through the parallel API without PettingZoo's wrappers.

Kept out of `games.mpe` because listing the registry must not import PettingZoo.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.spaces import Discrete
from pettingzoo import ParallelEnv


class MPEParallelEnv(ParallelEnv):
    """The parallel API over mpe2's raw (AEC) scenario, stepped without PettingZoo's wrappers.

    mpe2's own ``parallel_env`` is ``aec_to_parallel(OrderEnforcingWrapper(AssertOutOfBounds(raw)))``:
    every parallel step goes through the AEC-to-parallel loop (``last()``, reward accumulation,
    dictionary copies) and two wrappers whose ``__getattr__`` chains are hit hundreds of thousands
    of times per training run. Profiling IPPO on simple_spread put a third of the env's time there.
    This class drives the same raw env through its public AEC interface (``step`` once per agent in
    turn order, then ``observe``/``rewards``/``terminations``/``truncations``), so trajectories are
    identical to mpe2's ``parallel_env`` with the same seed (tested), including the checks the
    wrappers made: a discrete action outside the space raises, a continuous one is clipped.
    """

    def __init__(self, raw: Any) -> None:
        self._raw = raw
        self.metadata = raw.metadata
        self.render_mode = raw.render_mode
        self.possible_agents = list(raw.possible_agents)
        self.agents: list[str] = []
        self._discrete = {a: int(raw.action_space(a).n) for a in self.possible_agents
                          if isinstance(raw.action_space(a), Discrete)}

    @property
    def unwrapped(self) -> Any:
        """The raw mpe2 scenario env."""
        return self._raw

    @property
    def num_agents(self) -> int:
        """Agents still in the episode."""
        return len(self.agents)

    @property
    def max_num_agents(self) -> int:
        """Agents the scenario has."""
        return len(self.possible_agents)

    def observation_space(self, agent: str) -> Any:
        """mpe2's observation space of `agent`."""
        return self._raw.observation_space(agent)

    def action_space(self, agent: str) -> Any:
        """mpe2's action space of `agent`."""
        return self._raw.action_space(agent)

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start an episode -> (observations, infos)."""
        raw = self._raw
        raw.reset(seed=seed, options=options)
        self.agents = raw.agents[:]
        observations = {a: raw.observe(a) for a in self.agents}
        return observations, dict(**raw.infos)

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Every live agent acts once -> (obs, rewards, terminations, truncations, infos)."""
        raw = self._raw
        if not self.agents:
            return {}, {}, {}, {}, {}
        for agent in raw.agents:
            raw.step(self._checked(agent, actions[agent]))
        observations = {a: raw.observe(a) for a in raw.agents}
        rewards = {a: raw.rewards[a] for a in raw.agents}
        terminations = dict(**raw.terminations)
        truncations = dict(**raw.truncations)
        infos = dict(**raw.infos)
        # The AEC env removes finished agents one dead step at a time (as aec_to_parallel does).
        while raw.agents and (raw.terminations[raw.agent_selection] or raw.truncations[raw.agent_selection]):
            raw.step(None)
        self.agents = raw.agents
        return observations, rewards, terminations, truncations, infos

    def _checked(self, agent: str, action: Any) -> Any:
        n = self._discrete.get(agent)
        if n is not None:
            if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)) or not 0 <= action < n:
                if not self._raw.action_space(agent).contains(action):
                    raise ValueError(f"action {action!r} of {agent} is not in its action space Discrete({n})")
            return action
        space = self._raw.action_space(agent)
        action = np.asarray(action)
        if action.shape != space.shape:
            raise ValueError(f"action of {agent} should have shape {space.shape}, has shape {action.shape}")
        # mpe2's ClipOutOfBoundsWrapper clips an out-of-bounds continuous action to the box.
        return np.clip(action, space.low, space.high).astype(space.dtype, copy=False)

    def state(self) -> Any:
        """mpe2's global state."""
        return self._raw.state()

    def render(self) -> Any:
        """mpe2's rendering."""
        return self._raw.render()

    def close(self) -> None:
        """Close the raw env."""
        self._raw.close()

    def __str__(self) -> str:
        return str(self._raw)
