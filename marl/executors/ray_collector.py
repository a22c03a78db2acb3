"""`RayVectorCollector`: `marl.collector.VectorCollector`'s interface with the env copies in Ray actors.

The `num_envs` copies are split into W shards (W = min(num_envs, executor.num_workers or the
cluster's CPUs)); shard w is one Ray actor holding a plain ``VectorCollector(env_factory, n_w,
seed_w)`` over its n_w copies (n_w as even as possible, larger shards first). Every ``collect``
puts the policies into the object store once (``ray.put``: the weights travel as one object that
every actor reads) and each actor steps its copies ``num_steps`` lockstep steps with its own
batched policy calls; the driver keeps the learner, concatenates the shards' transitions and
returns them in VectorCollector's format.

How the data relates to the local collector:

- W = 1 (one worker, or ``num_envs = 1``): the single shard is ``VectorCollector(env_factory,
  num_envs, seed)`` with the same seed, so the data is bit-for-bit the local collector's
  (the tests check it).
- W > 1: shard w uses ``seed_w = SeedSequence([seed, w])``; each shard is an exact local collector
  over its copies, so the data has the same distribution as the local collector's but is not the
  same sample (the local collector draws all copies' actions from one generator in one batch).
  It is reproducible: the same seed and W give the same data.

Format. Per agent, the shards' transitions are concatenated in shard order; ``info["env_index"]``
is the global copy index (shard w's copies are numbered after shard w-1's), so each (copy,
agent) stream stays in time order, and ``info["episode_id"]`` is ``local_id * W + w``, unique over
all copies (equal to the local ids when W = 1). ``episode_stats()`` concatenates the shards'
statistics likewise. ``collect_episodes(n)`` gives shard w ``n_w`` of the episodes in proportion
to its copies (shards with none sit out).

An actor that dies (its node lost) is not restarted: its copies' episode state is gone, so
the next call raises `marl.errors.MarlError`; a training run resumes from its last checkpoint.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping

import numpy as np

from marl.config import ExecutorConfig
from marl.core import AgentID, Policy, Transitions
from marl.errors import ConfigError, MarlError

__all__ = ["RayVectorCollector", "shard_sizes"]


def shard_sizes(num_envs: int, num_shards: int) -> list[int]:
    """`num_envs` copies split into `num_shards` near-equal shards, larger first."""
    base, extra = divmod(num_envs, num_shards)
    return [base + (1 if w < extra else 0) for w in range(num_shards)]


class _Shard:
    """The actor body: one VectorCollector over a shard's copies."""

    def __init__(self, env_factory: Callable[[], Any], num_envs: int, seed: int) -> None:
        import torch

        from marl.collector import VectorCollector

        torch.set_num_threads(1)  # a shard is one CPU's worth of work
        self.collector = VectorCollector(env_factory, num_envs, seed)

    def collect(self, policies: Any, num_steps: int) -> tuple[dict[AgentID, Transitions], Any, int]:
        """`VectorCollector.collect` on this shard, with the episode stats and the step count since the start."""
        out = self.collector.collect(policies, num_steps)
        return out, self.collector.episode_stats(), self.collector.num_env_steps

    def collect_episodes(self, policies: Any, num_episodes: int) -> tuple[dict[AgentID, Transitions], Any, int]:
        """`VectorCollector.collect_episodes` on this shard, with the episode stats and the step count."""
        out = self.collector.collect_episodes(policies, num_episodes)
        return out, self.collector.episode_stats(), self.collector.num_env_steps

    def close(self) -> None:
        """Close the shard's copies."""
        self.collector.close()


class RayVectorCollector:
    """VectorCollector's interface (collect, collect_episodes, episode_stats, num_env_steps, close) over Ray actors."""

    def __init__(self, env_factory: Callable[[], Any], num_envs: int, seed: int,
                 executor_config: ExecutorConfig | None = None) -> None:
        """Start one actor per shard (see the module docstring); `env_factory` must be picklable."""
        import ray

        from marl.executors.ray import connect

        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ConfigError(f"num_envs must be a positive int, got {num_envs!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError(f"seed must be a non-negative int, got {seed!r}")
        address = None if executor_config is None else executor_config.address
        workers = None if executor_config is None else executor_config.num_workers
        self._started = connect(address, workers)
        if workers is None:
            workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self.num_envs = int(num_envs)
        self.seed = int(seed)
        self.num_shards = min(self.num_envs, int(workers))
        self.sizes = shard_sizes(self.num_envs, self.num_shards)
        self.offsets = [int(o) for o in np.cumsum([0, *self.sizes[:-1]])]
        if self.num_shards == 1:
            seeds = [self.seed]
        else:
            seeds = [int(np.random.SeedSequence([self.seed, w]).generate_state(1)[0]) for w in range(self.num_shards)]
        # num_cpus=0: an actor's CPU is what it computes on while the driver waits; reserving one
        # per actor would leave no CPU for the tasks of a league or evaluation on a small machine.
        # Without a CPU demand the scheduler would pack the actors onto one node: SPREAD them.
        actor = ray.remote(num_cpus=0, max_restarts=0)(_Shard).options(scheduling_strategy="SPREAD")
        self._actors = [actor.remote(env_factory, n, s) for n, s in zip(self.sizes, seeds)]
        self._stats: list[Any] = []
        self._steps = [0] * self.num_shards
        self.possible_agents: list[AgentID] | None = None

    @property
    def num_env_steps(self) -> int:
        """Environment steps taken over all copies (AEC: moves)."""
        return int(sum(self._steps))

    def collect(self, policies: Mapping[AgentID, Policy] | Policy, num_steps: int) -> dict[AgentID, Transitions]:
        """Advance every copy `num_steps` steps on its actor; the shards' transitions, concatenated."""
        import ray

        if isinstance(num_steps, bool) or not isinstance(num_steps, (int, np.integer)) or num_steps < 0:
            raise ConfigError(f"num_steps must be a non-negative int, got {num_steps!r}")
        shipped = ray.put(dict(policies) if isinstance(policies, Mapping) else policies)
        return self._gather([a.collect.remote(shipped, int(num_steps)) for a in self._actors], range(self.num_shards))

    def collect_episodes(self, policies: Mapping[AgentID, Policy] | Policy, num_episodes: int) -> dict[AgentID, Transitions]:
        """Exactly `num_episodes` fresh episodes, split over the shards in proportion to their copies."""
        import ray

        if isinstance(num_episodes, bool) or not isinstance(num_episodes, (int, np.integer)) or num_episodes < 1:
            raise ConfigError(f"num_episodes must be a positive int, got {num_episodes!r}")
        # Shards' copies differ by at most one, larger first; so do their shares of the episodes.
        shares = shard_sizes(int(num_episodes), self.num_shards)
        shipped = ray.put(dict(policies) if isinstance(policies, Mapping) else policies)
        busy = [w for w in range(self.num_shards) if shares[w] > 0]
        return self._gather([self._actors[w].collect_episodes.remote(shipped, shares[w]) for w in busy], busy)

    def _gather(self, refs: list[Any], shards: Any) -> dict[AgentID, Transitions]:
        import ray

        try:
            results = ray.get(refs)
        except ray.exceptions.RayActorError as error:
            raise MarlError(f"a sampling actor died ({type(error).__name__}); resume the run from its checkpoint") from None
        parts: dict[AgentID, list[Transitions]] = {}
        for w, (out, stats, steps) in zip(shards, results):
            self._steps[w] = int(steps)
            self._stats.append((w, stats))
            for agent, transitions in out.items():
                parts.setdefault(agent, []).append(self._globalise(transitions, w))
        if self.possible_agents is None:
            self.possible_agents = list(parts)
        return {agent: _concatenate(chunks) for agent, chunks in parts.items()}

    def _globalise(self, transitions: Transitions, w: int) -> Transitions:
        info = dict(transitions.info)
        info["env_index"] = np.asarray(info["env_index"], dtype=np.int64) + self.offsets[w]
        info["episode_id"] = np.asarray(info["episode_id"], dtype=np.int64) * self.num_shards + w
        return Transitions(
            obs=transitions.obs, actions=transitions.actions, rewards=transitions.rewards, next_obs=transitions.next_obs,
            terminated=transitions.terminated, truncated=transitions.truncated, legal_mask=transitions.legal_mask,
            next_legal_mask=transitions.next_legal_mask, info=info,
        )

    def episode_stats(self) -> Any:
        """Returns (per agent), lengths and global ids of the episodes completed since the last call, shard by shard."""
        from marl.collector import CollectorEpisodeStats

        agents = self.possible_agents or []
        merged = CollectorEpisodeStats(returns={agent: [] for agent in agents}, lengths=[], episode_ids=[], env_indices=[])
        for w, stats in self._stats:
            for agent, values in stats.returns.items():
                merged.returns.setdefault(agent, []).extend(values)
            merged.lengths.extend(stats.lengths)
            merged.episode_ids.extend(int(i) * self.num_shards + w for i in stats.episode_ids)
            merged.env_indices.extend(int(k) + self.offsets[w] for k in stats.env_indices)
        self._stats = []
        return merged

    def close(self) -> None:
        """Close the copies, end the actors, and shut Ray down if this collector started it."""
        import ray

        if self._actors:
            try:
                ray.get([a.close.remote() for a in self._actors])
            except ray.exceptions.RayActorError:
                pass  # already dead: nothing to close
            for actor in self._actors:
                ray.kill(actor)
            self._actors = []
        if self._started and ray.is_initialized():
            ray.shutdown()
        self._started = False


def _concatenate(chunks: list[Transitions]) -> Transitions:
    if len(chunks) == 1:
        return chunks[0]

    def cat(name: str) -> Any:
        values = [getattr(c, name) for c in chunks]
        if all(v is None for v in values):
            return None
        if any(v is None for v in values):
            raise MarlError(f"shards disagree on whether transitions carry {name}")
        return np.concatenate(values)

    info_keys = chunks[0].info.keys()
    return Transitions(
        obs=cat("obs"), actions=cat("actions"), rewards=cat("rewards"), next_obs=cat("next_obs"),
        terminated=cat("terminated"), truncated=cat("truncated"), legal_mask=cat("legal_mask"),
        next_legal_mask=cat("next_legal_mask"),
        info={key: np.concatenate([c.info[key] for c in chunks]) for key in info_keys},
    )
