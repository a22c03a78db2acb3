"""Joint learners made of per-agent learners: independent learning and parameter sharing.

`IndependentLearners` gives every agent its own single-agent Learner; each treats the others
as part of its environment. `SharedLearners` trains one Learner on the pooled data of a group
of agents (parameter sharing); with ``append_agent_id=True`` each agent's observation gets its
one-hot index in the group appended, so the shared policy can still act differently per agent.
`RunLearners` is what a `marl train` run with per-agent learners drives: a shared group and/or
independent learners, plus fixed opponents that only play.

Metrics come back keyed ``"<agent>/<metric>"`` (``"player_0/losses/td_error"``); a shared
group reports under its name (``"shared/losses/..."`` by default).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping, Sequence

import numpy as np

from marl.buffers import AGENT_INDEX, concat_transitions
from marl.core import AgentID, DiscretePolicy, Learner, Policy, Transitions
from marl.errors import CheckpointError, ConfigError
from marl.networks import flatten_obs

__all__ = ["AgentIdPolicy", "IndependentLearners", "RunLearners", "SharedLearners", "append_agent_ids"]


def append_agent_ids(obs: np.ndarray, agent_indices: np.ndarray, num_agents: int) -> np.ndarray:
    """Flattened float32 observations `[B, D]` with each row's agent one-hot appended: `[B, D + num_agents]`."""
    flat = flatten_obs(obs)
    indices = np.asarray(agent_indices, dtype=np.int64).reshape(-1)
    if indices.size != flat.shape[0]:
        raise ConfigError(f"{indices.size} agent indices for {flat.shape[0]} observations")
    out = np.zeros((flat.shape[0], flat.shape[1] + num_agents), dtype=np.float32)
    out[:, : flat.shape[1]] = flat
    out[np.arange(flat.shape[0]), flat.shape[1] + indices] = 1.0
    return out


class AgentIdPolicy:
    """A shared policy seen from one agent of its group: appends the agent's one-hot id before acting.

    `marl.collector.VectorCollector` recognises these and batches every agent wrapping the same
    `inner` policy into one call.
    """

    def __init__(self, inner: Policy, agent_index: int, num_agents: int) -> None:
        """Wrap `inner` for the agent at `agent_index` of a group of `num_agents`."""
        if not 0 <= agent_index < num_agents:
            raise ConfigError(f"agent_index {agent_index} outside a group of {num_agents}")
        self.inner = inner
        self.agent_index = int(agent_index)
        self.num_agents = int(num_agents)

    def _augment(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        return append_agent_ids(obs, np.full(len(obs), self.agent_index), self.num_agents)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """The inner policy's actions on the id-augmented observations."""
        return self.inner.act(self._augment(obs), legal_mask, rng=rng)

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """The inner policy's action probabilities on the id-augmented observations (discrete inner policies)."""
        if not isinstance(self.inner, DiscretePolicy):
            raise TypeError(f"{type(self.inner).__name__} gives no action probabilities")
        return self.inner.action_probabilities(self._augment(obs), legal_mask)


class IndependentLearners:
    """A JointLearner made of one independent Learner per agent."""

    def __init__(self, learners: Mapping[AgentID, Learner]) -> None:
        """`learners` maps each agent id to its own Learner (distinct objects)."""
        if not learners:
            raise ConfigError("IndependentLearners needs at least one agent")
        if len({id(learner) for learner in learners.values()}) != len(learners):
            raise ConfigError("IndependentLearners got one learner object for several agents; use SharedLearners")
        self.learners: dict[AgentID, Learner] = dict(learners)

    @property
    def trained_agents(self) -> list[AgentID]:
        """The agents with a learner, in the order given."""
        return list(self.learners)

    def policies(self, explore: bool = True) -> dict[AgentID, Policy]:
        """Every agent's current policy."""
        return {agent: learner.policy(explore) for agent, learner in self.learners.items()}

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """Hand each agent's transitions to its learner (agents without transitions are skipped)."""
        unknown = sorted(set(transitions) - set(self.learners))
        if unknown:
            raise ConfigError(f"transitions for agents without a learner: {unknown}")
        for agent, batch in transitions.items():
            if len(batch):
                self.learners[agent].observe(batch)

    def update(self) -> dict[str, float]:
        """One update of every learner; metrics keyed ``"<agent>/<metric>"``."""
        metrics: dict[str, float] = {}
        for agent, learner in self.learners.items():
            for key, value in learner.update().items():
                metrics[f"{agent}/{key}"] = value
        return metrics

    def state_dict(self) -> dict[str, Any]:
        """Each learner's state under its agent id."""
        return {"learners": {agent: learner.state_dict() for agent, learner in self.learners.items()}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore every learner (the agent ids must match)."""
        try:
            states = state["learners"]
        except (KeyError, TypeError):
            raise CheckpointError("independent learners state has no 'learners' entry") from None
        if set(states) != set(self.learners):
            raise CheckpointError(f"state holds agents {sorted(states)}, these learners {sorted(self.learners)}")
        for agent, learner in self.learners.items():
            learner.load_state_dict(states[agent])


class SharedLearners:
    """A JointLearner in which a group of agents shares one Learner (parameter sharing)."""

    def __init__(self, group: Sequence[AgentID], learner: Learner, append_agent_id: bool = True, name: str = "shared") -> None:
        """One `learner` for every agent of `group`; with `append_agent_id` observations get the agent's one-hot."""
        group = list(group)
        if not group or len(set(group)) != len(group):
            raise ConfigError(f"a shared group needs distinct agents, got {group}")
        self.group = group
        self.learner = learner
        self.append_agent_id = bool(append_agent_id)
        self.name = name
        self._index = {agent: i for i, agent in enumerate(group)}

    @property
    def trained_agents(self) -> list[AgentID]:
        """The group's agents, in the order that fixes their one-hot ids."""
        return list(self.group)

    def policies(self, explore: bool = True) -> dict[AgentID, Policy]:
        """The one shared policy, seen by each agent (id-appending wrappers around the same inner policy)."""
        inner = self.learner.policy(explore)
        if not self.append_agent_id:
            return {agent: inner for agent in self.group}
        return {agent: AgentIdPolicy(inner, i, len(self.group)) for agent, i in self._index.items()}

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """Pool the group's transitions (ids appended, ``info["agent_index"]`` set) into one batch for the learner."""
        unknown = sorted(set(transitions) - set(self.group))
        if unknown:
            raise ConfigError(f"transitions for agents outside the shared group: {unknown}")
        parts = []
        for agent in self.group:
            batch = transitions.get(agent)
            if batch is None or not len(batch):
                continue
            index = self._index[agent]
            info = dict(batch.info)
            info[AGENT_INDEX] = np.full(len(batch), index, dtype=np.int64)
            if self.append_agent_id:
                ids = np.full(len(batch), index)
                batch = dataclasses.replace(
                    batch,
                    obs=append_agent_ids(batch.obs, ids, len(self.group)),
                    next_obs=append_agent_ids(batch.next_obs, ids, len(self.group)),
                )
            parts.append(dataclasses.replace(batch, info=info))
        if parts:
            self.learner.observe(concat_transitions(parts))

    def update(self) -> dict[str, float]:
        """One update of the shared learner; metrics keyed ``"<name>/<metric>"``."""
        return {f"{self.name}/{key}": value for key, value in self.learner.update().items()}

    def state_dict(self) -> dict[str, Any]:
        """The shared learner's state and the group it serves."""
        return {"group": list(self.group), "learner": self.learner.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the shared learner (the group must match, in order: it fixes the one-hot ids)."""
        try:
            group, learner_state = list(state["group"]), state["learner"]
        except (KeyError, TypeError):
            raise CheckpointError("shared learners state needs 'group' and 'learner' entries") from None
        if group != self.group:
            raise CheckpointError(f"state was saved for group {group}, these learners serve {self.group}")
        self.learner.load_state_dict(learner_state)


class RunLearners:
    """The JointLearner of a run: a parameter-sharing group and/or independent learners, plus fixed opponents."""

    def __init__(self, shared: SharedLearners | None, independent: IndependentLearners | None,
                 fixed: Mapping[AgentID, Policy]) -> None:
        """`shared` a SharedLearners, `independent` an IndependentLearners (either may be None), `fixed` opponents."""
        self.shared = shared
        self.independent = independent
        self.fixed = dict(fixed)
        self.shared_agents = shared.trained_agents if shared is not None else []
        self.independent_agents = independent.trained_agents if independent is not None else []
        self.trained_agents = self.shared_agents + self.independent_agents

    def policies(self, explore: bool = True) -> dict[AgentID, Policy]:
        """Every agent's policy: the learners' (exploring or greedy) and the fixed opponents'."""
        table: dict[AgentID, Policy] = dict(self.fixed)
        if self.shared is not None:
            table.update(self.shared.policies(explore))
        if self.independent is not None:
            table.update(self.independent.policies(explore))
        return table

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """Route each agent's transitions to its learner; the fixed opponents' are dropped."""
        if self.shared is not None:
            self.shared.observe({a: transitions[a] for a in self.shared_agents if a in transitions})
        if self.independent is not None:
            self.independent.observe({a: transitions[a] for a in self.independent_agents if a in transitions})

    def update(self) -> dict[str, float]:
        """One update of every learner; keys ``"<agent or group>/<metric>"``."""
        metrics: dict[str, float] = {}
        if self.shared is not None:
            metrics.update(self.shared.update())
        if self.independent is not None:
            metrics.update(self.independent.update())
        return metrics

    def state_dict(self) -> dict[str, Any]:
        """The shared group's and the independent learners' states."""
        return {
            "shared": None if self.shared is None else self.shared.state_dict(),
            "independent": None if self.independent is None else self.independent.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore both parts (the checkpoint must have been written for the same agents and learners)."""
        try:
            shared, independent = state["shared"], state["independent"]
        except (KeyError, TypeError):
            raise CheckpointError("the checkpoint's learner state needs 'shared' and 'independent' entries") from None
        if (shared is None) != (self.shared is None) or (independent is None) != (self.independent is None):
            raise CheckpointError("the checkpoint was written for a different split into shared and independent learners")
        if self.shared is not None:
            self.shared.load_state_dict(shared)
        if self.independent is not None:
            self.independent.load_state_dict(independent)
