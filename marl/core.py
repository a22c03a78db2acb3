"""The learning layer's interfaces (DESIGN.md, "The learning layer").

Everything is batched and numpy in/out. Runtime data is keyed by PettingZoo agent id.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Protocol, Sequence, TypeVar, runtime_checkable

import numpy as np

AgentID = str
J = TypeVar("J")
R = TypeVar("R")


@runtime_checkable
class Policy(Protocol):
    """A frozen, cheap-to-copy mapping from a batch of observations to a batch of actions."""

    def act(
        self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator
    ) -> np.ndarray:
        """Actions for a batch of observations `[B, ...]`; illegal actions are never chosen."""
        ...


@runtime_checkable
class RecurrentPolicy(Policy, Protocol):
    """A policy with memory (e.g. a recurrent Q-network): the caller keeps one state per (episode, agent).

    `marl.collector.VectorCollector` hands every row the state its policy returned for that agent
    at the previous step of the same episode, and None at an episode's first move, so the memory
    restarts with every episode and survives a change of policy object (new weights) mid-episode.
    """

    def act_recurrent(
        self, obs: np.ndarray, legal_mask: np.ndarray | None, states: list[Any], *, rng: np.random.Generator
    ) -> tuple[np.ndarray, list[Any]]:
        """Actions for a batch `[B, ...]` and each row's next state (`states[i]` None: an episode's first move)."""
        ...


@runtime_checkable
class DiscretePolicy(Policy, Protocol):
    """A policy over a discrete action set that can say how likely each action is."""

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """Probabilities `[B, A]` (rows sum to 1, zero on illegal actions)."""
        ...


@dataclass
class Transitions:
    """A batch of one agent's transitions, as a Collector hands them to a Learner."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    legal_mask: np.ndarray | None = None
    next_legal_mask: np.ndarray | None = None
    info: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(len(self.rewards))


@runtime_checkable
class Learner(Protocol):
    """One agent's learning algorithm; owns its buffer and its optimiser."""

    def policy(self, explore: bool = True) -> Policy:
        """The current policy (with exploration for collecting data, greedy for evaluation)."""
        ...

    def observe(self, transitions: Transitions) -> None:
        """Take a batch of this agent's transitions."""
        ...

    def update(self) -> dict[str, float]:
        """One learning step; returns metrics (`losses/*`, `charts/*`)."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume: weights, optimiser, buffer, RNG state, counters."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`."""
        ...


@runtime_checkable
class JointLearner(Protocol):
    """What a training loop drives: every agent's policy, data and update at once."""

    def policies(self, explore: bool = True) -> dict[AgentID, Policy]:
        """The current policy of every agent."""
        ...

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """Take a batch of joint transitions keyed by agent id."""
        ...

    def update(self) -> dict[str, float]:
        """One learning step for all agents; returns metrics."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`."""
        ...


@runtime_checkable
class Collector(Protocol):
    """Steps K copies of a game in lockstep with batched policy calls."""

    def collect(self, policies: Mapping[AgentID, Policy], num_steps: int) -> dict[AgentID, Transitions]:
        """Run `num_steps` lockstep steps and return each agent's transitions."""
        ...


@runtime_checkable
class Executor(Protocol):
    """Runs independent jobs: locally, or as Ray tasks (`marl.executors.ray`)."""

    def map(self, fn: Callable[[J], R], jobs: Iterable[J]) -> list[R]:
        """`[fn(job) for job in jobs]`, possibly in parallel; results in job order."""
        ...


class LocalExecutor:
    """Runs jobs one after another in this process."""

    def map(self, fn: Callable[[J], R], jobs: Iterable[J]) -> list[R]:
        """`[fn(job) for job in jobs]`."""
        return [fn(job) for job in jobs]


class UniformRandomPolicy:
    """Uniform over legal actions for a Discrete space; uniform over the box for a Box space.

    Build it from a gymnasium space: ``UniformRandomPolicy(env.action_space(agent))``.
    """

    def __init__(self, action_space: Any) -> None:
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


@dataclass(frozen=True)
class GameHandle:
    """What a joint trainer is built for: a factory of fresh copies of the game and the game's agents and spaces."""

    game_id: str
    game_options: dict[str, Any]
    make_env: Callable[[], Any]
    agents: tuple[AgentID, ...]
    observation_spaces: dict[AgentID, Any]
    action_spaces: dict[AgentID, Any]
    kind: str  # the spec's kind: "zero-sum", "cooperative", "general-sum", ...


@dataclass
class TrainStep:
    """What one `SelfCollecting.train_step` did: env steps taken, learner metrics, the episodes that finished."""

    env_steps: int
    metrics: dict[str, float] = field(default_factory=dict)
    returns: dict[AgentID, list[float]] = field(default_factory=dict)  # per agent, one entry per finished episode
    lengths: list[float] = field(default_factory=list)  # one entry per finished episode


@runtime_checkable
class SelfCollecting(Protocol):
    """A joint trainer that plays its own episodes (DIAL: gradients cross agents and time; AlphaZero: search).

    `marl.train.Trainer` calls ``train_step`` instead of collect -> observe -> update, and
    ``evaluate`` instead of its own evaluation; metrics, checkpoints and resume are as for every run.
    """

    trained_agents: list[AgentID]

    def train_step(self, max_env_steps: int) -> TrainStep:
        """Play and learn; take at most `max_env_steps` env steps (at least one)."""
        ...

    def evaluate(self, num_episodes: int, seed: int) -> dict[str, float]:
        """Test-time play over `num_episodes` seeded by `seed`: ``eval/...`` keys, ``eval/mean_return`` among them."""
        ...
