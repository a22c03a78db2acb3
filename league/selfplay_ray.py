"""A self-play league's learners in Ray actors, its payoff-table matches as Ray tasks (`RayLearners`).

Under ``--executor ray`` the driver (`league.selfplay.SelfPlayLeague`) keeps the population, the
payoff table, the matchmaker, the history and the league RNG, and saves the league after every
round as it does locally; what it hands out runs on the cluster:

- Learners. Each learner lives in its own actor (`LearnerActor`: a `league.selfplay_learners.
  LeagueWorker` holding that one learner, its weights, optimiser, buffer and RNGs). A round sends
  every actor its `RoundPlan` at once, so the learners train at the same time, each against the
  frozen opponents its plan names; an actor returns its learner's state with its result, so the
  round the driver saves is complete. Actors are spread over the cluster's nodes (Ray's SPREAD
  strategy) and reserve no CPU of their own: the round's learners time-share the cores of their
  nodes while they train, and the match tasks that follow get the CPUs.
- Matches. A new member's payoff entries are one Ray task per match (`RayExecutor.map`), each
  playing `league.selfplay_learners.LeagueWorker.play` on a worker that builds the league's game
  once per process and caches the members it has seen.
- Members travel as `MemberSpec`s put into the object store once each (their tensors included),
  so no node needs the league's directory.

Faults. A learner actor that dies (its process killed, its node lost) is replaced by a new actor
loaded with the learner's state from the round's start -- the state the driver saved with the last
round -- and the round's plan is sent again: the plan carries every seed, so the replayed round
ends exactly as the lost one would have. After ``executor.max_retries`` replacements in one round
the round fails with a MarlError. A match task whose worker dies is resubmitted by Ray with the
same job (same seed). A driver that dies leaves the last saved round; ``marl league resume DIR``
continues from it on new actors.

Determinism. Everything random in a round comes from the plan's seeds and the learner states, and
the driver draws the plans and merges the results in learner order, so a league run here ends
identical to the same league run in one process (torch with one thread in both: the actors set
it, the driver's thread count is the caller's).

``ray`` is imported inside the functions, as in `marl.executors.ray`.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from typing import Any, Mapping

import numpy as np

from league.selfplay_config import SelfPlayConfig, config_from_dict, dump_config
from league.selfplay_learners import LeagueWorker, MatchJob, MemberSpec, RoundPlan, RoundResult, Segment
from marl.errors import MarlError

__all__ = ["LearnerActor", "RayLearners", "play_match"]


def _worker(config_yaml: str, learner_ids: tuple[str, ...] = ()) -> LeagueWorker:
    """A LeagueWorker for the league whose config is `config_yaml`, with torch on one thread."""
    import torch

    from marl.schema import load_yaml_text

    torch.set_num_threads(1)
    return LeagueWorker(config_from_dict(load_yaml_text(config_yaml, "the league's config")), learner_ids)


def _resolve(spec: Any) -> MemberSpec:
    """A MemberSpec, fetched from the object store when it was sent as a reference."""
    import ray

    return spec if isinstance(spec, MemberSpec) else ray.get(spec)


def _node() -> str:
    import ray

    return ray.get_runtime_context().get_node_id()


class LearnerActor:
    """One league learner in a Ray actor: trains its rounds, resets, reports its state, its pid and node."""

    def __init__(self, config_yaml: str, learner_id: str) -> None:
        """Build the league's game and a generation-0 learner `learner_id`."""
        self.learner_id = learner_id
        self.worker = _worker(config_yaml, (learner_id,))

    def load(self, state: Mapping[str, Any], resets: int) -> None:
        """Set the learner to a saved state (`LeagueWorker.load`)."""
        self.worker.load(self.learner_id, state, resets)

    def state(self) -> dict[str, Any]:
        """The learner's state dict."""
        return self.worker.state(self.learner_id)

    def train_round(self, plan: RoundPlan) -> RoundResult:
        """The learner's part of a round, its opponents fetched from the object store."""
        segments = tuple(dataclasses.replace(s, opponent=_resolve(s.opponent)) for s in plan.segments)
        return self.worker.train_round(dataclasses.replace(plan, segments=segments))

    def reset(self, generation: int) -> dict[str, Any]:
        """Re-initialise the learner; its new state."""
        return self.worker.reset(self.learner_id, generation)

    def where(self) -> tuple[int, str]:
        """(pid, node id) of this actor."""
        import os

        return os.getpid(), _node()


_WORKERS: dict[str, LeagueWorker] = {}  # per Ray worker process: config text -> its match-playing worker


def play_match(job: tuple[str, MatchJob]) -> tuple[np.ndarray, str]:
    """A Ray task: one payoff-table match of the league whose config is `job[0]`; its payoffs and the node."""
    config_yaml, match = job
    worker = _WORKERS.get(config_yaml)
    if worker is None:
        _WORKERS.clear()  # one league at a time per worker process
        worker = _WORKERS[config_yaml] = _worker(config_yaml)
    played = worker.play(MatchJob(_resolve(match.first), _resolve(match.second), match.episodes, match.seed))
    return played, _node()


class RayLearners:
    """The learner pool of a league on Ray: one actor per learner, matches as tasks (module docstring)."""

    def __init__(self, config: SelfPlayConfig, executor: Any) -> None:
        """Start one actor per learner of `config` on the cluster `executor` (a RayExecutor) is connected to."""
        import ray

        self.config_yaml = dump_config(config)
        self.executor = executor
        self.ids = [s.id for s in config.learners]
        self._actor_class = ray.remote(LearnerActor).options(num_cpus=0, max_restarts=0, scheduling_strategy="SPREAD")
        self._actors = {lid: self._actor_class.remote(self.config_yaml, lid) for lid in self.ids}
        self._start: dict[str, tuple[Any, int]] = {}  # the state each learner starts the round from, and its resets
        self._specs: dict[str, Any] = {}  # member id -> object reference to its MemberSpec
        self.restarts = 0  # actors replaced so far
        self.match_nodes: Counter[str] = Counter()  # node id -> matches it played
        self.learner_nodes = {lid: node for lid, (_, node) in self.where().items()}

    def where(self) -> dict[str, tuple[int, str]]:
        """Each learner's actor as (pid, node id)."""
        import ray

        return dict(zip(self.ids, ray.get([self._actors[lid].where.remote() for lid in self.ids])))

    def states(self) -> dict[str, dict[str, Any]]:
        """Every learner's state dict (and the round-start states a replaced actor would load)."""
        import ray

        states = dict(zip(self.ids, ray.get([self._actors[lid].state.remote() for lid in self.ids])))
        self._start = {lid: (states[lid], self._start.get(lid, (None, 0))[1]) for lid in self.ids}
        return states

    def load(self, states: Mapping[str, Mapping[str, Any]], resets: Mapping[str, int]) -> None:
        """Set every learner to its saved state."""
        import ray

        ray.get([self._actors[lid].load.remote(states[lid], int(resets.get(lid, 0))) for lid in self.ids])
        self._start = {lid: (states[lid], int(resets.get(lid, 0))) for lid in self.ids}

    def knows(self, member_id: str) -> bool:
        """Whether the member is in the object store already (the driver need not send its tensors again)."""
        return member_id in self._specs

    def _ref(self, spec: Any) -> Any:
        import ray

        if not isinstance(spec, MemberSpec):
            return spec
        ref = self._specs.get(spec.id)
        if ref is None:
            ref = self._specs[spec.id] = ray.put(spec)
        return ref

    def _shipped(self, plan: RoundPlan) -> RoundPlan:
        segments = tuple(Segment(self._ref(s.opponent), s.steps, s.seeds) for s in plan.segments)
        return dataclasses.replace(plan, segments=segments)

    def train_round(self, plans: Mapping[str, RoundPlan]) -> dict[str, RoundResult]:
        """Every plan at once, one per actor; a dead actor is replaced from the round-start state and its plan replayed."""
        import ray

        shipped = {lid: self._shipped(plan) for lid, plan in plans.items()}
        pending = {self._actors[lid].train_round.remote(plan): lid for lid, plan in shipped.items()}
        results: dict[str, RoundResult] = {}
        replaced = 0
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            lid = pending.pop(done[0])
            try:
                results[lid] = ray.get(done[0])
            except ray.exceptions.RayActorError:
                replaced += 1
                if replaced > self.executor.max_retries:
                    raise MarlError(f"learner {lid}'s actor died {replaced} times in one round "
                                    f"(executor.max_retries={self.executor.max_retries})") from None
                self._replace(lid)
                pending[self._actors[lid].train_round.remote(shipped[lid])] = lid
        for lid, result in results.items():
            self._start[lid] = (result.state, self._start[lid][1])
        return {lid: results[lid] for lid in plans}

    def _replace(self, learner_id: str) -> None:
        """A new actor for `learner_id`, loaded with the state it started the round from."""
        import ray

        state, resets = self._start[learner_id]
        actor = self._actor_class.remote(self.config_yaml, learner_id)
        ray.get(actor.load.remote(state, resets))
        self._actors[learner_id] = actor
        self.restarts += 1
        self.learner_nodes[learner_id] = ray.get(actor.where.remote())[1]

    def reset(self, learner_id: str, generation: int) -> dict[str, Any]:
        """Re-initialise a learner in its actor; its new state (also the next round's start)."""
        import ray

        state = ray.get(self._actors[learner_id].reset.remote(generation))
        self._start[learner_id] = (state, generation)
        return state

    def play(self, jobs: list[MatchJob]) -> list[np.ndarray]:
        """Every match as one Ray task (`RayExecutor.map`: retried with the same job if its worker dies)."""
        shipped = [(self.config_yaml, MatchJob(self._ref(j.first), self._ref(j.second), j.episodes, j.seed)) for j in jobs]
        results = self.executor.map(play_match, shipped)
        self.match_nodes.update(node for _, node in results)
        return [played for played, _ in results]

    def close(self) -> None:
        """Stop the actors."""
        import ray

        if ray.is_initialized():
            for actor in self._actors.values():
                ray.kill(actor)
        self._actors = {}
