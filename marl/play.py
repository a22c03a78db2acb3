"""Fixed policies and whole episodes played with them, in any registered game (AEC or parallel).

`UniformRandomPolicy` needs no learning (the anchor of evaluations, fixed opponents),
`policy_table` gives every agent its policy, `sample_actions` draws from a batch of action
probabilities, and `play_episodes` plays seeded episodes with a table of policies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from marl.core import AgentID, Policy

__all__ = ["EpisodeStats", "NeedsEpisodes", "Turn", "UniformRandomPolicy", "act_in_env", "play_episodes", "policy_table", "sample_actions", "split_observation"]


class NeedsEpisodes:
    """A `marl.core.RecurrentPolicy` that cannot act on observations alone: its `act` refuses, naming why.

    A subclass says in ``needs_episodes`` what it keeps per episode ("its per-episode memory");
    it acts through ``act_recurrent``, which `marl.collector.VectorCollector` calls with each
    (episode, agent)'s state.
    """

    needs_episodes = "its per-episode memory"

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """Not defined without episodes: play it through `marl.collector.VectorCollector`, which keeps the states."""
        from marl.errors import MarlError

        raise MarlError(f"{type(self).__name__} needs {self.needs_episodes}: play it through "
                        "marl.collector.VectorCollector (act_recurrent), not act()")


class UniformRandomPolicy:
    """Uniform over legal actions for a Discrete space; uniform over the box for a Box space.

    Build it from a gymnasium space: ``UniformRandomPolicy(env.action_space(agent))``.
    """

    def __init__(self, action_space: Any) -> None:
        """The uniform policy over `action_space` (Discrete or Box)."""
        from gymnasium import spaces

        if isinstance(action_space, spaces.Discrete):
            self.num_actions: int | None = int(action_space.n)
            self.start = int(action_space.start)
            self.low = self.high = None
        elif isinstance(action_space, spaces.Box):
            self.num_actions = None
            self.start = 0
            self.low = np.asarray(action_space.low, dtype=action_space.dtype)
            self.high = np.asarray(action_space.high, dtype=action_space.dtype)
            self.dtype = action_space.dtype
        else:
            raise TypeError(f"UniformRandomPolicy supports Discrete and Box spaces, not {action_space}")

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """Uniform probabilities over the legal actions, `[B, A]`."""
        if self.num_actions is None:
            raise TypeError("action_probabilities is defined for Discrete action spaces only")
        batch = len(obs)
        if legal_mask is None:
            return np.full((batch, self.num_actions), 1.0 / self.num_actions)
        mask = np.asarray(legal_mask, dtype=np.float64).reshape(batch, self.num_actions)
        counts = mask.sum(axis=1, keepdims=True)
        if np.any(counts == 0):
            raise ValueError("a row of legal_mask has no legal action")
        return mask / counts

    def act(
        self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator
    ) -> np.ndarray:
        """Sample one action per row of `obs`."""
        batch = len(obs)
        if self.num_actions is None:
            assert self.low is not None and self.high is not None
            return rng.uniform(self.low, self.high, size=(batch, *self.low.shape)).astype(self.dtype)
        probs = self.action_probabilities(obs, legal_mask)
        cumulative = probs.cumsum(axis=1)
        draws = rng.random((batch, 1))
        actions = (draws < cumulative).argmax(axis=1)
        return actions + self.start


def policy_table(policies: Mapping[AgentID, Policy] | Policy, agents: Sequence[AgentID]) -> dict[AgentID, Policy]:
    """One policy shared by every agent, or a mapping checked to cover every agent."""
    if isinstance(policies, Mapping):
        missing = [a for a in agents if a not in policies]
        if missing:
            raise KeyError(f"no policy for agents {missing}")
        return dict(policies)
    return {agent: policies for agent in agents}


def sample_actions(probs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One action index per row of probabilities `[B, A]` (rows need not be normalised), never a zero-probability one.

    One uniform draw per row, scaled to the row's total and compared with its cumulative sums.
    """
    probs = np.asarray(probs)
    cumulative = probs.cumsum(axis=1)
    draws = rng.random((len(probs), 1)) * cumulative[:, -1:]
    actions = np.minimum((draws >= cumulative).sum(axis=1), probs.shape[1] - 1)
    for i in np.flatnonzero(probs[np.arange(len(probs)), actions] <= 0.0):
        actions[i] = np.flatnonzero(probs[i] > 0.0)[-1]  # round-off at an edge: never a zero-probability action
    return actions.astype(np.int64)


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


def act_in_env(policy: Any, env: Any, observation: Any, info: Mapping[str, Any] | None, rng: np.random.Generator) -> Any:
    """One action of `policy` at the env's current turn: a search (``act_state`` on the env's game state) or `act`.

    A policy with ``act_state`` (AlphaZero's search, an OpenSpiel bot) decides from the state of an
    env that exposes one (marl's OpenSpiel games: ``env.state``); any other policy acts on the
    observation and action mask, as the collector hands them.
    """
    if hasattr(policy, "act_state"):
        state = getattr(env, "state", None)
        if state is None or callable(state):  # PettingZoo's AECEnv.state() is a method, not a game state
            from marl.errors import MarlError

            raise MarlError(f"{type(policy).__name__} searches from a game state; this env exposes none "
                            "(an OpenSpiel game of the registry does)")
        return int(policy.act_state(state, rng))
    obs, mask = split_observation(observation, info)
    return _act(policy, obs, mask, rng)


@dataclass(frozen=True)
class Turn:
    """One agent's turn in a turn-based episode, as `play_episodes` hands it to ``on_turn``."""

    episode: int  # 0, 1, ... in the order played
    agent: AgentID
    observation: Any  # as env.last() gives it (with the action mask, where the game has one)
    info: Mapping[str, Any] | None
    reward: float  # what the agent received since its previous turn
    terminated: bool
    truncated: bool
    action: Any  # what it played; None where its episode is over
    opening: bool  # a uniform opening move rather than its policy's


def play_episodes(
    env: Any,
    policies: Mapping[AgentID, Policy] | None = None,
    *,
    episodes: int,
    seed: int,
    opening_moves: int = 0,
    on_turn: Callable[[Turn], None] | None = None,
) -> EpisodeStats:
    """Play `episodes` episodes; `policies=None` means uniform random for every agent.

    In turn-based games a policy with ``act_state`` searches from the env's game state
    (`act_in_env`), the first `opening_moves` moves of every episode are uniform over the legal
    moves (so that deterministic players meet in more than one game), and `on_turn`, if given,
    sees every turn of every agent (`Turn`; recording demonstrations uses it).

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
    if (opening_moves or on_turn is not None) and isinstance(env, ParallelEnv):
        raise ValueError("opening_moves and on_turn apply to turn-based (AEC) games")
    for episode in range(episodes):
        if isinstance(env, ParallelEnv):
            totals, length = _parallel_episode(env, table, rng, seed + episode)
        else:
            totals, length = _aec_episode(env, table, rng, seed + episode, opening_moves, on_turn, episode)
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


def _aec_episode(env: Any, table: Mapping[AgentID, Policy], rng: np.random.Generator, seed: int, opening_moves: int = 0,
                 on_turn: Callable[[Turn], None] | None = None, episode: int = 0):
    env.reset(seed=seed)
    totals: dict[AgentID, float] = {}
    length = 0
    for agent in env.agent_iter():
        observation, reward, termination, truncation, info = env.last()
        totals[agent] = totals.get(agent, 0.0) + float(reward)
        action, opening = None, length < opening_moves
        if not (termination or truncation):
            policy = UniformRandomPolicy(env.action_space(agent)) if opening else table[agent]
            action = act_in_env(policy, env, observation, info, rng)
        if on_turn is not None:
            on_turn(Turn(episode, agent, observation, info, float(reward), bool(termination), bool(truncation), action,
                         opening))
        env.step(action)
        if action is not None:
            length += 1
    return totals, length
