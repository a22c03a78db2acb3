"""The learning layer's interfaces (docs/design.md, "The learning layer"): protocols and the data they exchange.

Everything is batched and numpy in/out. Runtime data is keyed by PettingZoo agent id. What
`marl.train.Trainer` needs from what it drives is declared here: a `JointLearner` (its
``trained_agents`` among them), optionally `SelfCollecting` (it plays its own episodes),
`UsesExecutor` (it runs jobs on a settable executor) and `DescribesProtocol` (it can put what
its agents learned to say in words). Implementations live elsewhere: uniform-random play in
`marl.play`, the local executor in `marl.executors`, joint learners in `marl.independent` and
`marl.ctde`.

Metric keys. ``update()`` and ``train_step()`` return metrics named ``losses/<name>`` (what the
optimiser minimises) and ``charts/<name>`` (anything else); a joint learner prefixes them with
the agent or group they belong to (``agent_0/losses/td_error``). A non-finite ``losses/*``
value is divergence: the Trainer stops the run there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Protocol, TypeVar, runtime_checkable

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
class RecurrentDiscretePolicy(RecurrentPolicy, Protocol):
    """A policy with memory over a discrete action set that can say how likely each action is.

    `games.extensive.tabularize` steps it along a game tree to turn it into an information-state table.
    """

    def action_probabilities_recurrent(
        self, obs: np.ndarray, legal_mask: np.ndarray | None, states: list[Any]
    ) -> tuple[np.ndarray, list[Any]]:
        """Probabilities `[B, A]` (zero on illegal actions) of what `act_recurrent` takes, and each row's next state."""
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

    obs: np.ndarray  # [B, ...] what the agent observed when it acted
    actions: np.ndarray  # [B] (Discrete) or [B, *shape] (Box)
    rewards: np.ndarray  # [B] everything the agent received until its next move or the episode's end
    next_obs: np.ndarray  # [B, ...] its observation at that next move (or the final one)
    terminated: np.ndarray  # [B] bool: the episode ended (nothing to bootstrap from)
    truncated: np.ndarray  # [B] bool: cut by a time limit (bootstrap from next_obs)
    legal_mask: np.ndarray | None = None  # [B, A] int8, 1 = legal, where the game has action masks
    next_legal_mask: np.ndarray | None = None
    info: dict[str, np.ndarray] = field(default_factory=dict)  # per-row extras: env_index, episode_id, ...

    def __len__(self) -> int:
        """The number of transitions in the batch."""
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
        """One learning step; returns metrics (`losses/*`, `charts/*`; ``{}`` while there is too little data to learn)."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume: weights, optimiser, buffer, RNG state, counters."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`."""
        ...


@runtime_checkable
class JointLearner(Protocol):
    """What a training loop drives: every agent's policy, data and update at once.

    ``trained_agents`` lists the agents it trains, in the game's order; the others (fixed
    opponents) only play. Episode returns and evaluations are reported for the trained agents.
    """

    trained_agents: list[AgentID]

    def policies(self, explore: bool = True) -> dict[AgentID, Policy]:
        """The current policy of every agent."""
        ...

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """Take a batch of joint transitions keyed by agent id."""
        ...

    def update(self) -> dict[str, float]:
        """One learning step for all agents; metrics keyed ``"<agent or group>/<losses or charts>/<name>"``."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`."""
        ...


@runtime_checkable
class Collector(Protocol):
    """Steps K copies of a game in lockstep with batched policy calls (`marl.collector.VectorCollector`).

    ``num_env_steps`` counts the environment steps taken so far over all copies (in turn-based
    games: moves).
    """

    num_env_steps: int

    def collect(self, policies: Mapping[AgentID, Policy], num_steps: int) -> dict[AgentID, Transitions]:
        """Run `num_steps` lockstep steps and return each agent's transitions."""
        ...

    def collect_episodes(self, policies: Mapping[AgentID, Policy], num_episodes: int) -> dict[AgentID, Transitions]:
        """Play exactly `num_episodes` fresh, complete episodes over the copies and return each agent's transitions."""
        ...

    def episode_stats(self) -> Any:
        """Returns and lengths of the episodes that ended since the last call (``returns`` per agent, ``lengths``)."""
        ...

    def close(self) -> None:
        """Close every copy of the game."""
        ...


@runtime_checkable
class SavesEpisodes(Protocol):
    """A collector that can checkpoint its episodes in flight (`marl.collector.VectorCollector`), so a resume continues them."""

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue the episodes in flight: pending transitions, RNG, counters, env calls."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Continue the episodes `state_dict` saved (raises `marl.collector.ReplayMismatch` if an env does not replay them)."""
        ...


@runtime_checkable
class Executor(Protocol):
    """Runs independent jobs: locally, or as Ray tasks (`marl.executors.ray`)."""

    def map(self, fn: Callable[[J], R], jobs: Iterable[J]) -> list[R]:
        """`[fn(job) for job in jobs]`, possibly in parallel; results in job order."""
        ...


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
class SelfCollecting(JointLearner, Protocol):
    """A joint trainer that plays its own episodes (DIAL: gradients cross agents and time; AlphaZero: search).

    `marl.train.Trainer` calls ``train_step`` instead of collect -> observe -> update, and
    ``evaluate`` instead of its own evaluation; metrics, checkpoints and resume are as for every run.
    """

    def train_step(self, max_env_steps: int) -> TrainStep:
        """Play and learn; take at most `max_env_steps` env steps (at least one)."""
        ...

    def evaluate(self, num_episodes: int, seed: int) -> dict[str, float]:
        """Test-time play over `num_episodes` seeded by `seed`: ``eval/...`` keys, ``eval/mean_return`` among them."""
        ...


@runtime_checkable
class UsesExecutor(Protocol):
    """A joint trainer that runs independent jobs (AlphaZero's self-play games) on ``executor``, an `Executor`.

    It is built with a local executor; `marl.train.Trainer` sets ``executor`` to the run's
    configured one (``train.executor``) when that is not local.
    """

    executor: Executor


@runtime_checkable
class DescribesProtocol(Protocol):
    """A joint trainer whose agents learn to communicate (DIAL, RIAL) and can say what their messages mean."""

    def describe_protocol(self) -> str:
        """The learned communication protocol in words (the run's summary holds it as ``protocol``)."""
        ...
