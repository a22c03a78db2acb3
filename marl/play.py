"""Playing whole episodes of any registered game (AEC or parallel) with fixed policies."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from marl.core import AgentID, Policy, UniformRandomPolicy


@dataclass
class EpisodeStats:
    """Per-agent returns and lengths of a batch of episodes."""

    returns: dict[AgentID, list[float]]
    lengths: list[int]

    def summary(self) -> dict[str, Any]:
        """Means and standard errors, JSON-ready."""
        out: dict[str, Any] = {"episodes": len(self.lengths), "mean_return": {}, "stderr_return": {}}
        for agent, values in self.returns.items():
            array = np.asarray(values, dtype=np.float64)
            out["mean_return"][agent] = float(array.mean()) if len(array) else float("nan")
            out["stderr_return"][agent] = float(array.std(ddof=1) / np.sqrt(len(array))) if len(array) > 1 else 0.0
        out["mean_length"] = float(np.mean(self.lengths)) if self.lengths else float("nan")
        return out


def split_observation(observation: Any, info: Mapping[str, Any] | None) -> tuple[Any, np.ndarray | None]:
    """The policy input and the action mask, from PettingZoo's `{"observation", "action_mask"}` convention."""
    mask = None
    if isinstance(observation, Mapping) and "action_mask" in observation:
        mask = np.asarray(observation["action_mask"])
        observation = observation.get("observation", observation)
    elif info is not None and "action_mask" in info:
        mask = np.asarray(info["action_mask"])
    return observation, mask


def _act(policy: Policy, observation: Any, mask: np.ndarray | None, rng: np.random.Generator) -> Any:
    batch_obs = np.asarray(observation)[None] if not isinstance(observation, Mapping) else np.zeros((1, 1))
    batch_mask = None if mask is None else mask[None]
    action = policy.act(batch_obs, batch_mask, rng=rng)[0]
    return action.item() if np.ndim(action) == 0 else action


def play_episodes(
    env: Any,
    policies: Mapping[AgentID, Policy] | None = None,
    *,
    episodes: int,
    seed: int,
) -> EpisodeStats:
    """Play `episodes` episodes; `policies=None` means uniform random for every agent.

    Episode length counts environment steps: joint steps in a ParallelEnv, single moves in an
    AECEnv. Seeds: episode k resets with `seed + k`; actions are drawn from one generator seeded
    with `seed`, so the same seed gives the same numbers.
    """
    from pettingzoo.utils.env import ParallelEnv

    rng = np.random.default_rng(seed)
    agents = list(env.possible_agents)
    table: dict[AgentID, Policy] = dict(policies) if policies is not None else {}
    for agent in agents:
        if agent not in table:
            table[agent] = UniformRandomPolicy(env.action_space(agent))
    returns: dict[AgentID, list[float]] = {agent: [] for agent in agents}
    lengths: list[int] = []
    run: Callable[..., tuple[dict[AgentID, float], int]] = (
        _parallel_episode if isinstance(env, ParallelEnv) else _aec_episode
    )
    for episode in range(episodes):
        totals, length = run(env, table, rng, seed + episode)
        for agent in agents:
            returns[agent].append(totals.get(agent, 0.0))
        lengths.append(length)
    return EpisodeStats(returns=returns, lengths=lengths)


def _parallel_episode(env: Any, table: Mapping[AgentID, Policy], rng: np.random.Generator, seed: int):
    observations, infos = env.reset(seed=seed)
    totals: dict[AgentID, float] = {}
    length = 0
    while env.agents:
        actions = {}
        for agent in env.agents:
            obs, mask = split_observation(observations[agent], infos.get(agent))
            actions[agent] = _act(table[agent], obs, mask, rng)
        observations, rewards, terminations, truncations, infos = env.step(actions)
        length += 1
        for agent, reward in rewards.items():
            totals[agent] = totals.get(agent, 0.0) + float(reward)
    return totals, length


def _aec_episode(env: Any, table: Mapping[AgentID, Policy], rng: np.random.Generator, seed: int):
    env.reset(seed=seed)
    totals: dict[AgentID, float] = {}
    length = 0
    for agent in env.agent_iter():
        observation, reward, termination, truncation, info = env.last()
        totals[agent] = totals.get(agent, 0.0) + float(reward)
        if termination or truncation:
            env.step(None)
            continue
        obs, mask = split_observation(observation, info)
        env.step(_act(table[agent], obs, mask, rng))
        length += 1
    return totals, length
