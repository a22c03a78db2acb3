"""Self-play leagues of RL learners: latest / fictitious / prioritised self-play and AlphaStar roles (seed A13.262).

Where PSRO (`league.loop`) adds exact best responses to a population, a self-play league trains
RL learners (any learner of `marl.learners.registry`, e.g. PPO) against opponents that
`league.matchmaking.Matchmaker` draws from a growing population of frozen snapshots, as in
AlphaStar (Vinyals et al. 2019): main agents, main exploiters and league exploiters, with their
snapshot and reset rules, or plain latest / fictitious / prioritised fictitious self-play.
`SelfPlayLeague` is the ``selfplay`` kind of the one league interface (`league.engine.LeagueEngine`);
its config is `league.selfplay_config.SelfPlayConfig`, its matches are played by
`league.selfplay_play.SelfPlayGame`.

One round, in three steps:

1. Plan (the driver, learner by learner): the matchmaker draws each learner's opponents (members)
   from its role, using win rates read off the payoff table as the round starts
   (`league.win_rates.WinRates.from_payoffs`), and the league RNG draws every seed the learner's
   training and evaluation will use (`league.selfplay_learners.RoundPlan`).
2. Train (the learner pool): every learner trains for ``steps_per_round`` env steps against its
   frozen opponents, half of them in each seat (symmetric games: one learner plays both seats),
   with the collect -> observe -> update step of `marl train` (`marl.train.collect_and_update`)
   on a `marl.collector.VectorCollector` (with ``matches_per_round: K`` the round's steps are split
   into K segments, each against its own draw of step 1), then is evaluated against uniform
   play. Locally the learners train one after another in this process
   (`league.selfplay_learners.LocalLearners`); under a Ray executor all at once, each in its own
   actor (`league.selfplay_ray.RayLearners`). The plan fixes everything random, so both give the
   same round.
3. Snapshots (the driver, in learner order): if the role's snapshot rule fires, the learner's
   greedy policy is frozen into a new member (its learner state saved once, ``members/<id>.pt``),
   the payoff table gains the new member's row and column -- *sampled*: ``eval_episodes`` episodes
   per new pair, split over both seat orders, each pair one match job of the pool (a Ray task on
   Ray) -- and the role's reset rule may re-initialise the learner.

Every collector of a round is a segment of `marl train`'s bookkeeping: its seed is in the plan, and
the episode ids of segment k start at ``k << 32``, so that no learner takes a new episode for the
continuation of an old one.

After every round the whole league -- learners (weights, optimisers, buffers, RNGs), the
matchmaker's state, the population, the payoff table, the league RNG and the history -- is written
atomically as one checkpoint (``league.pt``, `marl.checkpoint`, loaded with
``weights_only=True``), so a killed run resumes from its last round; ``league.json`` declares the
directory's kind and format version (`league.manifest.write_manifest`). Each history row records
every learner's win rate against uniform random play (both seats) and the Elo of the members
(`league.elo`, from the sampled table).

Two layouts: a symmetric two-player game (``sides`` unset: one population, members play either
seat; connect four) and a team game (``sides: {adversary: [...], agent: [...]}``: one population
per side, each learner controls one side with parameters shared by the side's agents and its
agent-id one-hot appended; simple_tag). In team games the opponents come from the other side's
population, so only the pool-"league" roles (fictitious or prioritised fictitious self-play) apply.

Anchor (``selfplay.anchor``, symmetric leagues; not part of AlphaStar). A fixed member joins right
after the generation-0 uniform member, and main agents give ``anchor.share`` of their matches to
it (`league.matchmaking.MainAgent`), the AlphaStar branches keeping their proportions in the rest.
It is an ordinary member otherwise: payoff entries, Elo, a candidate for PFSP. ``winning_random``
plays uniformly but takes an immediate win (`games.tactics`), so it punishes every threat a
learner leaves open, on boards as varied as uniform play makes them.

Per-learner algorithms. Every learner is built from ``selfplay.learner`` / ``selfplay.learner_config``
unless its entry of ``selfplay.learners`` names its own ``learner`` / ``learner_config``. Besides
the per-agent learners of `marl.learners.registry`, a learner may be ``alphazero`` (seed A13.217,
`marl.planning.alphazero`), a search learner of symmetric two-player OpenSpiel games:

- Training. AlphaZero learns by self-play with PUCT search, so it spends its ``steps_per_round``
  on its own `AlphaZero.train_step`s (self-play moves, both sides its best network). The
  matchmaker still draws its opponent every round (recorded in the history, advancing the
  matchmaker's state as for any learner), but that opponent is not used for its training: it
  meets the population only in its payoff entries, its vs-uniform evaluation and its snapshot rule
  (which reads the payoff table like every learner's). A per-agent learner that draws a search
  member as its opponent trains against that member's policy head
  (`league.selfplay_play.head_for_player`).
- Members. A snapshot freezes its best network (``members/<id>.pt`` holds only those weights);
  the member plays with greedy search (``eval_simulations``) from the game state. The trainer
  itself -- both networks, Adam's state, the replay and its counters, from which AlphaZero derives
  every random choice -- is part of ``league.pt``, so a resumed league continues exactly.
- Matches. A game with a search member on either side is played on the registry env itself
  (`league.selfplay_play.SelfPlayGame.play_with_search`); other matches use the vectorised collector.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from games.io import json_safe
from league.errors import LeagueConfigError, LeagueError, LeagueStateError
from league.matchmaking import (
    FICTITIOUS_SELF_PLAY,
    LATEST_SELF_PLAY,
    LEAGUE_EXPLOITER,
    MAIN_AGENT,
    MAIN_EXPLOITER,
    PRIORITIZED_FICTITIOUS_SELF_PLAY,
    FictitiousSelfPlay,
    LatestSelfPlay,
    Learner,
    LeagueExploiter,
    MainAgent,
    MainExploiter,
    Matchmaker,
    PrioritizedFictitiousSelfPlay,
    SnapshotRule,
    snapshot_info,
)
from league.payoffs import PayoffTable
from league.population import (
    AnchorPolicy,
    CheckpointPolicy,
    Member,
    Policy,
    Population,
    UniformPolicy,
    policy_to_json,
)
from league.selfplay_config import SEARCH_LEARNERS, SelfPlayConfig, config_from_dict, dump_config, learner_choice
from league.selfplay_learners import LeagueWorker, LocalLearners, MatchJob, MemberSpec, RoundPlan, RoundResult, Segment
from league.selfplay_play import BOTH, SelfPlayGame
from league.win_rates import WinRates
from marl.checkpoint import StateFields
from marl.ownership import Claim, claim, run_owned

__all__ = ["CONFIG_FILE", "FORMAT_VERSION", "STATE_FILE", "SelfPlayLeague", "config_from_dict"]

STATE_FILE = "league.pt"
CONFIG_FILE = "config.yaml"
# The format of league.pt. A directory without league.json (written before the manifest existed)
# holds the same format, version 1.
FORMAT_VERSION = 1
_KIND = "marl-selfplay-league"  # meta["kind"] of league.pt


def _strategy(role: str, rule: SnapshotRule, anchor_share: float = 0.0, weighting: str | None = None) -> Any:
    """The matchmaking strategy of a role with this league's snapshot rule (team games: pool "league");
    main agents give `anchor_share` of their matches to the anchor members; `weighting` replaces the
    PFSP weighting of the roles that draw by win rate (None: the role's default)."""
    pfsp = {} if weighting is None else {"weighting": weighting}
    return {
        MAIN_AGENT: lambda: MainAgent(snapshot=rule, anchor_share=anchor_share, **pfsp),
        MAIN_EXPLOITER: lambda: MainExploiter(snapshot=rule, **pfsp),
        LEAGUE_EXPLOITER: lambda: LeagueExploiter(snapshot=rule, **pfsp),
        LATEST_SELF_PLAY: lambda: LatestSelfPlay(snapshot=rule),
        FICTITIOUS_SELF_PLAY: lambda: FictitiousSelfPlay(pool="league", snapshot=rule),
        PRIORITIZED_FICTITIOUS_SELF_PLAY: lambda: PrioritizedFictitiousSelfPlay(pool="league", snapshot=rule, **pfsp),
    }[role]()


def _pool(config: SelfPlayConfig, executor: Any) -> Any:
    """Where the learners train: this process (no executor, or the local one), or Ray actors (a RayExecutor)."""
    from marl.executors import LocalExecutor
    from marl.executors.ray import RayExecutor

    if executor is None or isinstance(executor, LocalExecutor):
        return LocalLearners(config)
    if isinstance(executor, RayExecutor):
        from league.selfplay_ray import RayLearners

        return RayLearners(config, executor)
    raise LeagueConfigError(f"executor: a self-play league trains on the local or the Ray executor, "
                            f"not a {type(executor).__name__}")


class SelfPlayLeague:
    """A resumable self-play league of RL learners (see the module docstring)."""

    kind = "selfplay"
    format_version = FORMAT_VERSION

    def __init__(self, config: SelfPlayConfig, out: str | os.PathLike[str] | None, executor: Any = None) -> None:
        """The league of `config` with its learners built (on `executor`'s machines), writing to `out`; see `create`."""
        self.config = config
        self.out = Path(out) if out is not None else None
        self.game = SelfPlayGame(config)
        self.agents = self.game.agents
        self.observation_spaces = self.game.observation_spaces
        self.action_spaces = self.game.action_spaces
        self.seat_population = self.game.seat_population
        self.populations = [Population(i, (i,) if config.sides else (0, 1)) for i in range(len(self.game.sides))]
        self.payoffs = PayoffTable(2, (0, 0))
        self.rng = np.random.default_rng(config.seed)
        rule = SnapshotRule(**dataclasses.asdict(config.snapshot))
        # Every learner starts from its population's generation-0 member (uniform play), so a role
        # that plays "the latest main agent" has an opponent before the first snapshot.
        specs = [Learner(s.id, s.role, initial_member=self._initial_member_id(s.side)) for s in config.learners]
        self.matchmaker = Matchmaker(specs, np.random.default_rng([config.seed, 1]),
                                     {s.id: _strategy(s.role, rule, config.anchor.share if config.anchor else 0.0,
                                                      s.weighting) for s in config.learners})
        self.learner_side = {s.id: (s.side if s.side is not None else BOTH) for s in config.learners}
        self.algorithms = {s.id: learner_choice(config, s) for s in config.learners}
        self.pool = _pool(config, executor)
        self.learner_states = self.pool.states()  # every learner's state at the last round's end
        self.learner_steps = {s.id: 0 for s in config.learners}
        self.resets = {s.id: 0 for s in config.learners}
        self.segments = 0  # training collectors started so far
        self.round = 0
        self.history: list[dict[str, Any]] = []
        self.elapsed_before = 0.0
        self._session_start = time.perf_counter()
        self._members: dict[str, MemberSpec] = {}  # member id -> what a worker needs to play it
        self._local: LeagueWorker | None = None  # plays members in this process (`member_policy`)
        self.claim: Claim | None = None  # this process's claim on `out` while it writes it (`marl.ownership`)

    def _own(self) -> None:
        """Claim the directory for this process unless it holds it already (`marl.ownership`)."""
        if self.out is not None and (self.claim is None or not self.claim.held):
            self.claim = claim(self.out)

    def _initial_member_id(self, side: str | None) -> str:
        population = 0 if side is None else self.game.population_of(side)
        return Population(population, (population,)).next_id()  # the id the generation-0 member gets

    # --- learners and policies ----------------------------------------------------------------------

    def is_search(self, learner_id: str) -> bool:
        """Whether the learner is a search learner (AlphaZero: trains on its own games, plays from states)."""
        return self.algorithms[learner_id][0] in SEARCH_LEARNERS

    def _local_pool(self) -> LocalLearners:
        if not isinstance(self.pool, LocalLearners):
            raise LeagueError("the learners of this league train in Ray actors, not in this process; "
                              "load the league directory without an executor to use them here")
        return self.pool

    @property
    def learners(self) -> dict[str, Any]:
        """The learner objects by id (leagues whose learners train in this process only)."""
        return self._local_pool().learners

    def greedy_policy(self, learner_id: str) -> Any:
        """The learner's current test-time policy (leagues whose learners train in this process only)."""
        return self._local_pool().worker.greedy_policy(learner_id)

    def member_spec(self, member: Member, tensors: bool = True) -> MemberSpec:
        """What a worker needs to play `member`; a snapshot's tensors unless `tensors` is False.

        A league with a directory reads the tensors from the member file when asked, so the
        driver does not hold every member's weights; an in-memory league keeps them. The pools
        cache the members they were sent (`knows`), so the driver sends tensors only once.
        """
        spec = self._members.get(member.id)
        if spec is None:
            owner = member.info.get("learner")
            spec = MemberSpec(member.id, member.population, member.policy, None if owner is None else str(owner))
            self._members[member.id] = spec
        if tensors and spec.tensors is None and isinstance(member.policy, CheckpointPolicy):
            spec = dataclasses.replace(spec, tensors=self._member_file(member))
        return spec

    def _sent(self, member: Member) -> MemberSpec:
        """`member` as the pool is sent it: without tensors when the pool has the member already."""
        return self.member_spec(member, tensors=not self.pool.knows(member.id))

    def _member_file(self, member: Member) -> dict[str, Any]:
        from marl.checkpoint import load_checkpoint
        from marl.errors import CheckpointError

        if self.out is None:
            raise LeagueError(f"member {member.id} has no file: the league has no directory")
        try:
            tensors, _ = load_checkpoint(self.out / member.policy.file)
        except CheckpointError as error:
            raise LeagueStateError(f"member {member.id}: {error}") from None
        return tensors

    def member_policy(self, member: Member) -> Any:
        """The frozen policy of a member, built in this process (cached)."""
        worker = self.pool.worker if isinstance(self.pool, LocalLearners) else self._local
        if worker is None:
            worker = self._local = LeagueWorker(self.config)
        return worker.member_policy(self.member_spec(member))

    def play(self, first: Any, second: Any, episodes: int, seed: int, swap: bool = False) -> np.ndarray:
        """Returns [episodes, 2] of payoff seats 0 and 1 with `first` in seat 0 (`SelfPlayGame.play`)."""
        return self.game.play(first, second, episodes, seed, swap)

    # --- the population -----------------------------------------------------------------------------

    def _win_rates(self) -> WinRates:
        return WinRates.from_payoffs(self.payoffs, self.populations, self.seat_population,
                                     return_range=self._return_range())

    def _return_range(self) -> tuple[float, float]:
        filled = self.payoffs.filled()
        if not filled.any():
            return (-1.0, 1.0)
        scale = float(np.nanmax(np.abs(self.payoffs.mean[:, filled]))) or 1.0
        return (-scale, scale)

    def _candidates(self, learner_id: str) -> Population:
        if self.config.sides is None:
            return self.populations[0]
        return self.populations[1 - self.game.sides.index(self.learner_side[learner_id])]

    def _add_member(self, population: int, role: str, policy: Policy, info: dict[str, Any]) -> Member:
        pop = self.populations[population]
        member = Member(id=pop.next_id(), population=population, role=role, generation=self.round,
                        policy=policy, created_at=time.time(), info=info)
        pop.add(member)
        self._grow_payoffs(member)
        return member

    def _grow_payoffs(self, member: Member) -> None:
        """Sample the new member's matchups against every member it can meet (both seat orders).

        The matches are independent jobs (`LeagueWorker.play`), seeded here in table order, so
        the table is the same whether they run one after another or as Ray tasks.
        """
        new = tuple(len(self.populations[p]) for p in self.seat_population)
        self.payoffs.grow(new)
        half = max(1, self.config.eval_episodes // 2)
        mine = self._sent(member)
        entries, jobs = [], []
        for seat in (0, 1):
            if self.seat_population[seat] != member.population:
                continue
            index = len(self.populations[member.population]) - 1
            others = self.populations[self.seat_population[1 - seat]]
            for j, other in enumerate(others):
                entry = (index, j) if seat == 0 else (j, index)
                if self.payoffs.filled()[entry] or entry in entries:
                    continue
                theirs = self._sent(other)
                # Table entry (i, j) is member i in seat 0 against member j in seat 1.
                first, second = (mine, theirs) if seat == 0 else (theirs, mine)
                entries.append(entry)
                jobs.append(MatchJob(first, second, 2 * half, int(self.rng.integers(2**31 - 1))))
        for entry, played in zip(entries, self.pool.play(jobs), strict=True):
            self.payoffs.add_samples(entry, played)

    def _snapshot(self, learner_id: str, frozen: dict[str, Any]) -> Member:
        """Freeze the learner (its round result's `frozen` tensors) into a new member of its population."""
        from marl.checkpoint import save_checkpoint

        population = self.game.population_of(self.learner_side[learner_id])
        member_id = self.populations[population].next_id()
        relative = f"members/{member_id}.pt"
        if self.out is not None:
            save_checkpoint(self.out / relative, frozen,
                            {"kind": "marl-selfplay-member", "member": member_id, "learner": learner_id})
        self._members[member_id] = MemberSpec(member_id, population, CheckpointPolicy(relative), learner_id,
                                              None if self.out is not None else frozen)
        spec = next(s for s in self.config.learners if s.id == learner_id)
        info = {**snapshot_info(Learner(spec.id, spec.role)), "steps": self.learner_steps[learner_id]}
        return self._add_member(population, spec.role, CheckpointPolicy(relative), info)

    def _elo(self) -> dict[str, float] | None:
        from league.elo import member_elo

        elo = member_elo(self.payoffs, self.populations, self.seat_population)
        return None if elo is None else dict(zip(elo["names"], elo["ratings"]))

    def _initialize(self) -> None:
        for population in range(len(self.populations)):
            self._add_member(population, "initial", UniformPolicy(), {"initial_policy": "uniform"})
        if self.config.anchor is not None:  # symmetric leagues only (config_from_dict): one population
            policy = self.config.anchor.policy
            self._add_member(0, "anchor", AnchorPolicy(policy), {"anchor": policy})
        self._save()

    # --- the loop -----------------------------------------------------------------------------------

    @property
    def finished(self) -> bool:
        """True once every round has run."""
        return self.round >= self.config.rounds

    def step(self) -> dict[str, Any]:
        """One round: every learner's matches drawn, every learner trained, then due snapshots join in order; saved."""
        if self.finished:
            raise LeagueError("the self-play league has run all its rounds")
        self._own()
        self.round += 1
        plans = {spec.id: self._plan(spec.id) for spec in self.config.learners}
        results = self.pool.train_round({lid: plan for lid, (plan, _) in plans.items()})
        entry: dict[str, Any] = {"round": self.round, "learners": {}}
        for spec in self.config.learners:
            entry["learners"][spec.id] = self._finish(spec.id, plans[spec.id][1], results[spec.id])
        entry["elo"] = self._elo()
        entry["population_sizes"] = [len(p) for p in self.populations]
        entry["wall_time"] = self.wall_time
        self.history.append(entry)
        self._save()
        return entry

    def _plan(self, learner_id: str) -> tuple[RoundPlan, dict[str, Any]]:
        """A learner's matches for this round, drawn from the table as the round starts, with every seed its
        training and evaluation use; and the start of its history record."""
        candidates = self._candidates(learner_id)
        rates = self._win_rates()
        count = 1 if self.is_search(learner_id) else self.config.matches_per_round
        matches = [self.matchmaker.next_matches(candidates, rates, [learner_id])[0] for _ in range(count)]
        segments = []
        first_segment = self.segments
        if not self.is_search(learner_id):  # a search learner trains on its own games: no opponent is used
            seats = 2 if self.config.sides is None else 1
            for k, match in enumerate(matches):
                # Segment k gets its share of the round's steps (the remainder goes to the first ones).
                share = self.config.steps_per_round // count + (k < self.config.steps_per_round % count)
                opponent = self._sent(next(m for m in candidates if m.id == match.opponent))
                seeds = tuple(int(self.rng.integers(2**31 - 1)) for _ in range(seats))
                segments.append(Segment(opponent, share, seeds))
                self.segments += seats
        uniform_seeds: tuple[int, ...] = ()
        if self.config.uniform_eval_episodes > 0:
            uniform_seeds = tuple(int(self.rng.integers(2**31 - 1)) for _ in range(2 if self.config.sides is None else 1))
        record: dict[str, Any] = {"opponent": matches[0].opponent, "branch": matches[0].branch}
        if count > 1:
            record["opponents"] = [m.opponent for m in matches]
            record["branches"] = [m.branch for m in matches]
        return RoundPlan(learner_id, tuple(segments), first_segment, uniform_seeds), record

    def _finish(self, learner_id: str, record: dict[str, Any], result: RoundResult) -> dict[str, Any]:
        """A learner's round after its training: its steps and state, a due snapshot (and reset); its record."""
        self.learner_steps[learner_id] += result.steps
        self.learner_states[learner_id] = result.state
        record = {"opponent": record["opponent"], "branch": record["branch"], "steps": self.learner_steps[learner_id],
                  "metrics": result.metrics, **{k: v for k, v in record.items() if k in ("opponents", "branches")},
                  **result.vs_uniform}
        candidates = self._candidates(learner_id)
        due = self.matchmaker.should_snapshot(learner_id, candidates, self._win_rates(), self.learner_steps)
        if due or self.round == self.config.rounds:
            record["snapshot"] = self._snapshot(learner_id, result.frozen).id
            if self.matchmaker.record_snapshot(learner_id, self.learner_steps[learner_id]):
                self.resets[learner_id] += 1
                self.learner_states[learner_id] = self.pool.reset(learner_id, self.resets[learner_id])
                record["reset"] = True
        return record

    def run(self, callback: Callable[["SelfPlayLeague", dict[str, Any]], None] | None = None) -> "SelfPlayLeague":
        """Run the remaining rounds; `callback(league, entry)` after each; the directory's claim is released at the end."""
        self._own()
        run_owned(self, callback)
        return self

    @property
    def wall_time(self) -> float:
        """Seconds this league has run, over all its sessions."""
        return self.elapsed_before + (time.perf_counter() - self._session_start)

    # --- saving and loading -------------------------------------------------------------------------

    def _save(self) -> None:
        """Write ``league.pt`` atomically (and ``league.json`` where the directory has none yet)."""
        if self.out is None:
            return
        from league.manifest import MANIFEST_FILE, write_manifest
        from marl.checkpoint import save_checkpoint

        tensors = {"learners": dict(self.learner_states), "payoffs": self.payoffs.to_arrays()}
        meta = {
            "kind": _KIND,
            "config_yaml": dump_config(self.config),
            "round": self.round,
            "learner_steps": self.learner_steps,
            "resets": self.resets,
            "segments": self.segments,
            "rng": json_safe(self.rng.bit_generator.state),
            "matchmaker": self.matchmaker.state_dict(),
            "populations": [{"index": p.index, "seats": list(p.seats),
                             "members": [{**m.metadata(), "policy": policy_to_json(m.policy)} for m in p]}
                            for p in self.populations],
            "history": self.history,
            "elapsed": self.wall_time,
        }
        save_checkpoint(self.out / STATE_FILE, tensors, meta)
        if not (self.out / MANIFEST_FILE).exists():  # a new league, or one written before league.json existed
            write_manifest(self.out, self.kind, FORMAT_VERSION)

    @classmethod
    def create(cls, config: SelfPlayConfig, out: str | os.PathLike[str] | None = None,
               executor: Any = None) -> "SelfPlayLeague":
        """A new league in `out` (default ``config.out``; it must not hold a league yet), with its generation-0 members."""
        from games.io import atomic_write_text
        from league.manifest import MANIFEST_FILE

        if out is None:
            out = config.out
        if out is None:
            raise LeagueConfigError("selfplay.out: no output directory; set selfplay.out or give --out DIR")
        out = Path(out)
        if any((out / name).exists() for name in (STATE_FILE, MANIFEST_FILE, "state.json")):
            raise LeagueConfigError(f"{out} already holds a league; resume it with `marl league resume {out}`")
        league = cls(config, out, executor)
        try:
            league._own()  # a start racing this one is refused before either writes
            atomic_write_text(out / CONFIG_FILE, dump_config(config))
            league._initialize()
        except BaseException:
            league.close()
            raise
        return league

    @classmethod
    def load(cls, out: str | os.PathLike[str], executor: Any = None, generations: int | None = None) -> "SelfPlayLeague":
        """The league saved in `out` (its last completed round); `generations` raises its number of rounds."""
        from marl.checkpoint import load_checkpoint
        from marl.errors import CheckpointError
        from marl.schema import load_yaml_text

        out = Path(out)
        _check_format(out)
        where = out / STATE_FILE
        try:
            tensors, meta = load_checkpoint(where)
            if meta.get("kind") != _KIND:
                raise CheckpointError("not a self-play league state")
            text = StateFields(meta, "meta").get("config_yaml", str)
        except CheckpointError as error:
            raise LeagueStateError(f"{where}: {str(error).removeprefix(f'checkpoint {where} ')}") from None
        config = config_from_dict(load_yaml_text(text, f"{where} (config)"))
        league = cls(config, out, executor)
        try:
            league._restore(tensors, meta)
            if generations is not None:
                if generations < max(1, league.round):
                    raise LeagueConfigError(f"generations: {generations} would shrink the league, which has run "
                                            f"{league.round} rounds already")
                league.config = dataclasses.replace(league.config, rounds=generations)
                league._own()
        except BaseException:
            league.close()
            raise
        return league

    def _restore(self, tensors: Mapping[str, Any], meta: Mapping[str, Any]) -> None:
        """Counters, learners, RNGs, matchmaker, members, payoffs, history; every field type-checked first.

        A field of the wrong type or out of range is a LeagueStateError naming it (``meta.resets.main``,
        ``tensors.learners.main``), raised before any learner is touched.
        """
        from marl.errors import CheckpointError

        where = str(self.out / STATE_FILE)
        ids = [s.id for s in self.config.learners]
        try:
            head, body = StateFields(meta, "meta"), StateFields(tensors, "tensors")
            round_ = head.count("round")
            steps, resets = head.keyed("learner_steps", ids), head.keyed("resets", ids)
            segments = head.count("segments")
            states = body.keyed("learners", ids, Mapping)
            rng, matchmaker = head.get("rng", Mapping), head.get("matchmaker", Mapping)
            history = head.get("history", list)
            if len(history) != round_ or not all(isinstance(e, Mapping) for e in history):
                raise CheckpointError(f"meta.history: expected {round_} round records, got {len(history)}")
            elapsed = head.get("elapsed", (int, float))
            payoffs = body.get("payoffs", Mapping)
            populations = self._read_populations(head.get("populations", list), where)
        except CheckpointError as error:
            raise LeagueStateError(f"{where}: {error}") from None
        generator = np.random.default_rng()
        try:
            generator.bit_generator.state = dict(rng)
        except (KeyError, TypeError, ValueError) as error:
            raise LeagueStateError(f"{where}: meta.rng: not a numpy generator state ({error})") from None
        try:
            self.matchmaker.load_state_dict(matchmaker)
        except LeagueStateError as error:
            raise LeagueStateError(f"{where}: meta.matchmaker: {str(error).removeprefix('matchmaker state: ')}") from None
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as error:
            raise LeagueStateError(f"{where}: meta.matchmaker: not a matchmaker state ({error})") from None
        self.payoffs = PayoffTable.from_arrays(dict(payoffs), where)
        sizes = tuple(len(populations[p]) for p in self.seat_population)
        if tuple(self.payoffs.sizes) != sizes:
            raise LeagueStateError(f"{where}: tensors.payoffs: sizes {tuple(self.payoffs.sizes)} do not fit the population "
                                   f"sizes {sizes}")
        self.pool.load(states, resets)
        self.round, self.learner_steps, self.resets, self.segments = round_, steps, resets, segments
        self.rng, self.populations, self.history = generator, populations, [dict(e) for e in history]
        self.learner_states, self.elapsed_before = dict(states), float(elapsed)

    def _read_populations(self, data: list[Any], where: str) -> list[Population]:
        """The populations of a saved state (CheckpointError naming the field)."""
        from marl.errors import CheckpointError

        if len(data) != len(self.game.sides):
            raise CheckpointError(f"meta.populations: expected {len(self.game.sides)} populations, got {len(data)}")
        populations = []
        for k, item in enumerate(data):
            fields = StateFields(item, f"meta.populations[{k}]")
            index, seats, members = fields.count("index"), fields.get("seats", list), fields.get("members", list)
            if index != k or seats != list(self.populations[k].seats):
                raise CheckpointError(f"meta.populations[{k}]: index {index} / seats {seats} do not fit this league")
            population = Population(k, tuple(seats))
            for entry in members:
                entry = dict(StateFields(entry, f"meta.populations[{k}].members").tree)
                if "policy" not in entry:
                    raise CheckpointError(f"meta.populations[{k}].members: a member without a policy")
                policy = entry.pop("policy")
                try:
                    population.add(Member.from_metadata(entry, policy, f"meta.populations[{k}].members"))
                except LeagueError as error:
                    raise CheckpointError(str(error)) from None
            populations.append(population)
        return populations

    def close(self) -> None:
        """Release the directory's claim and the learner pool (a Ray pool's actors)."""
        if self.claim is not None:
            self.claim.release()
        self.pool.close()

    def summary(self) -> dict[str, Any]:
        """JSON-ready: kind, game, rounds, learners' last results, population sizes, Elo, the directory."""
        return _summary(self.config, self.round, self.learner_steps, self.history, [len(p) for p in self.populations],
                        self.wall_time, self.out)

    @classmethod
    def read_config(cls, out: str | os.PathLike[str]) -> SelfPlayConfig:
        """The config of the league saved in `out`, from ``league.pt``'s JSON header; nothing is built."""
        return cls._read_header(Path(out))[0]

    @classmethod
    def read_status(cls, out: str | os.PathLike[str]) -> tuple[dict[str, Any], list[dict[str, Any]], bool]:
        """``(summary, history, finished)`` of the league in `out` from ``league.pt``'s JSON header (`marl league status`).

        No learner or game is built and the tensors are not read (`load` checks those).
        """
        out = Path(out)
        config, meta = cls._read_header(out)
        where = out / STATE_FILE
        try:
            round_, elapsed = int(meta["round"]), float(meta["elapsed"])
            steps = {str(k): int(v) for k, v in dict(meta["learner_steps"]).items()}
            history = [dict(entry) for entry in meta["history"]]
            sizes = [len(list(population["members"])) for population in meta["populations"]]
        except (KeyError, TypeError, ValueError) as error:
            raise LeagueStateError(f"{where}: not a self-play league state ({error})") from None
        return _summary(config, round_, steps, history, sizes, elapsed, out), history, round_ >= config.rounds

    @classmethod
    def _read_header(cls, out: Path) -> tuple[SelfPlayConfig, dict[str, Any]]:
        """The config and the JSON header of ``league.pt`` in `out`, checked (LeagueStateError otherwise)."""
        from marl.checkpoint import read_meta
        from marl.errors import CheckpointError
        from marl.schema import load_yaml_text

        _check_format(out)
        where = out / STATE_FILE
        try:
            meta = read_meta(where)
            if meta.get("kind") != _KIND or not isinstance(meta.get("config_yaml"), str):
                raise CheckpointError(f"{where}: not a self-play league state")
        except CheckpointError as error:
            raise LeagueStateError(str(error)) from None
        return config_from_dict(load_yaml_text(meta["config_yaml"], f"{where} (config)")), meta

    def report(self, out: str | os.PathLike[str]) -> list[Path]:
        """Write the league's plots and ``report.md`` under `out` (`league.report.write_report`); return the files."""
        from league.report import write_report

        return write_report(self, out)


def _summary(config: SelfPlayConfig, round_: int, learner_steps: Mapping[str, int], history: list[dict[str, Any]],
             population_sizes: list[int], wall_time: float, out: Path | None) -> dict[str, Any]:
    """The summary of a league of `config` after `round_` rounds (`SelfPlayLeague.summary`)."""
    last = history[-1] if history else {}
    algorithms = {s.id: learner_choice(config, s)[0] for s in config.learners}
    names = list(dict.fromkeys(algorithms.values()))
    return {
        "kind": SelfPlayLeague.kind,
        "game": config.game,
        "learner": config.learner if names == [config.learner] else ", ".join(names),
        "algorithms": algorithms,
        "roles": {s.id: s.role for s in config.learners},
        "round": round_,
        "rounds": config.rounds,
        "status": "finished" if round_ >= config.rounds else "running",
        "learner_steps": dict(learner_steps),
        "last": last.get("learners", {}),
        "population_sizes": population_sizes,
        "elo": last.get("elo"),
        "wall_time": wall_time,
        "out": None if out is None else str(out),
    }


def _check_format(out: Path) -> None:
    """LeagueStateError unless `out` holds a self-play league of a format this code reads (one line naming it).

    A directory without ``league.json`` holding ``league.pt`` is format version 1 (`league.manifest.read_manifest`).
    """
    from league.manifest import read_manifest

    manifest = read_manifest(out)
    if manifest["kind"] != SelfPlayLeague.kind:
        raise LeagueStateError(f"{out}: a {manifest['kind']} league, not a self-play league")
    if not 1 <= manifest["format_version"] <= FORMAT_VERSION:
        raise LeagueStateError(f"{out}: a self-play league of format version {manifest['format_version']}; "
                               f"this version of marl reads format versions 1 to {FORMAT_VERSION}")

