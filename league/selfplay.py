"""Self-play leagues of RL learners: latest / fictitious / prioritised self-play and AlphaStar roles (seed A13.262).

Where PSRO (`league.loop`) adds exact best responses to a population, a self-play league trains
RL learners (any learner of `marl.learners.registry`, e.g. PPO) against opponents that
`league.matchmaking.Matchmaker` draws from a growing population of frozen snapshots, as in
AlphaStar (Vinyals et al. 2019): main agents, main exploiters and league exploiters, with their
snapshot and reset rules, or plain latest / fictitious / prioritised fictitious self-play.
`SelfPlayLeague` is the ``selfplay`` kind of the one league interface (`league.engine.LeagueEngine`);
its config is `league.selfplay_config.SelfPlayConfig`, its matches are played by
`league.selfplay_play.SelfPlayGame`.

One round, for every learner in turn:

1. the matchmaker draws its opponent (a member) from the learner's role, using win rates read
   off the payoff table (`league.win_rates.WinRates.from_payoffs`);
2. the learner trains for ``steps_per_round`` env steps against that frozen opponent, half of
   them in each seat (symmetric games: one learner plays both seats), with the collect ->
   observe -> update step of `marl train` (`marl.train.collect_and_update`) on a
   `marl.collector.VectorCollector` (with ``matches_per_round: K`` the round's steps are split
   into K segments, each against a fresh draw of step 1);
3. if the role's snapshot rule fires, the learner's greedy policy is frozen into a new member
   (its learner state saved once, ``members/<id>.pt``), the payoff table gains the new member's
   row and column -- *sampled*: ``eval_episodes`` episodes per new pair, split over both seat
   orders -- and the role's reset rule may re-initialise the learner.

Every collector of a round is a segment of `marl train`'s bookkeeping: it is seeded from the
league RNG, and the episode ids of segment k start at ``k << 32``, so that no learner takes a new
episode for the continuation of an old one.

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
from league.selfplay_play import BOTH, MatchLearner, SelfPlayGame, WinningRandomPolicy
from league.win_rates import WinRates
from marl.ownership import Claim, claim

__all__ = ["CONFIG_FILE", "FORMAT_VERSION", "STATE_FILE", "SelfPlayLeague", "config_from_dict"]

STATE_FILE = "league.pt"
CONFIG_FILE = "config.yaml"
# The format of league.pt. A directory without league.json (written before the manifest existed)
# holds the same format, version 1.
FORMAT_VERSION = 1
_KIND = "marl-selfplay-league"  # meta["kind"] of league.pt


def _strategy(role: str, rule: SnapshotRule, anchor_share: float = 0.0) -> Any:
    """The matchmaking strategy of a role with this league's snapshot rule (team games: pool "league");
    main agents give `anchor_share` of their matches to the anchor members."""
    return {
        MAIN_AGENT: lambda: MainAgent(snapshot=rule, anchor_share=anchor_share),
        MAIN_EXPLOITER: lambda: MainExploiter(snapshot=rule),
        LEAGUE_EXPLOITER: lambda: LeagueExploiter(snapshot=rule),
        LATEST_SELF_PLAY: lambda: LatestSelfPlay(snapshot=rule),
        FICTITIOUS_SELF_PLAY: lambda: FictitiousSelfPlay(pool="league", snapshot=rule),
        PRIORITIZED_FICTITIOUS_SELF_PLAY: lambda: PrioritizedFictitiousSelfPlay(pool="league", snapshot=rule),
    }[role]()


def _check_executor(executor: Any) -> None:
    """Self-play leagues train in this process: an executor other than the local one is refused, not ignored."""
    from marl.executors import LocalExecutor

    if executor is not None and not isinstance(executor, LocalExecutor):
        raise LeagueConfigError("executor: a self-play league trains its learners in this process; "
                                "only PSRO leagues run their jobs on an executor")


class SelfPlayLeague:
    """A resumable self-play league of RL learners (see the module docstring)."""

    kind = "selfplay"
    format_version = FORMAT_VERSION

    def __init__(self, config: SelfPlayConfig, out: str | os.PathLike[str] | None) -> None:
        """The league of `config` with its learners built, writing to `out` (None: in memory); see `create`."""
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
                                     {s.id: _strategy(s.role, rule, config.anchor.share if config.anchor else 0.0)
                                      for s in config.learners})
        self.learner_side = {s.id: (s.side if s.side is not None else BOTH) for s in config.learners}
        self.algorithms = {s.id: learner_choice(config, s) for s in config.learners}
        self.learners = {s.id: self._new_learner(s.id, 0) for s in config.learners}
        self.learner_steps = {s.id: 0 for s in config.learners}
        self.resets = {s.id: 0 for s in config.learners}
        self.segments = 0  # training collectors started so far
        self.round = 0
        self.history: list[dict[str, Any]] = []
        self.elapsed_before = 0.0
        self._session_start = time.perf_counter()
        self._policy_cache: dict[str, Any] = {}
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

    def _new_learner(self, learner_id: str, generation: int) -> Any:
        from marl.envs import seed_int
        from marl.learners.registry import build_learner

        name, overrides = self.algorithms[learner_id]
        seed = seed_int(self.config.seed, 7, len(learner_id), generation, *map(ord, learner_id))
        if name in SEARCH_LEARNERS:
            return self._new_search_learner(learner_id, name, overrides, seed)
        obs_space, act_space, _ = self.game.side_space(self.learner_side[learner_id])
        return build_learner(name, overrides, obs_space, act_space, seed, "selfplay")

    def _new_search_learner(self, learner_id: str, name: str, overrides: dict[str, Any], seed: int) -> Any:
        """A joint trainer of marl.ctde.registry (AlphaZero) for the league's game, built as `marl train` builds it."""
        from marl.ctde.registry import build_trainer
        from marl.errors import ConfigError

        index = [s.id for s in self.config.learners].index(learner_id)
        try:
            return build_trainer(name, overrides, self.game.handle, seed, "selfplay")
        except ConfigError as error:  # e.g. not an OpenSpiel game, not two-player zero-sum
            raise LeagueConfigError(f"selfplay.learners[{index}].learner: {str(error).removeprefix('train.trainer: ')}") from None

    def greedy_policy(self, learner_id: str) -> Any:
        """The learner's current test-time policy (AlphaZero: greedy search with ``eval_simulations``)."""
        learner = self.learners[learner_id]
        if self.is_search(learner_id):
            # Searching from the state, the player-0 policy serves either seat (the mover is read off the state).
            return learner.policies(explore=False)[self.agents[0]]
        return learner.policy(explore=False)

    def _search_member(self, learner_id: str, weights: Mapping[str, Any]) -> Any:
        """A frozen AlphaZero network as a member: greedy search with its learner's ``eval_simulations``."""
        import torch

        from marl.planning.alphazero import AlphaZeroPolicy, PolicyValueNet

        trainer = self.learners[learner_id]
        config = trainer.config
        with torch.random.fork_rng(devices=[]):  # building the module must not move the global torch RNG
            net = PolicyValueNet(trainer.input_size, trainer.num_actions, config.hidden_sizes)
        try:
            net.load_state_dict(dict(weights))
        except RuntimeError as error:
            raise LeagueStateError(f"member network of {learner_id} does not fit its config ({error})") from None
        return AlphaZeroPolicy(trainer.game, net, 0, config.search_config(config.eval_simulations), explore=False,
                               temperature=config.temperature)

    def member_policy(self, member: Member) -> Any:
        """The frozen policy of a member (loaded from its file once, then cached)."""
        cached = self._policy_cache.get(member.id)
        if cached is None:
            cached = self._policy_cache[member.id] = self._load_member_policy(member)
        return cached

    def _load_member_policy(self, member: Member) -> Any:
        from marl.checkpoint import load_checkpoint

        side = self.game.sides[member.population]
        record = member.policy
        if isinstance(record, UniformPolicy) or record == AnchorPolicy("uniform"):
            return self.game.uniform_policy(side)
        if record == AnchorPolicy("winning_random"):
            from games.tactics import winning_moves

            return WinningRandomPolicy(self.action_spaces[self.game.side_agents[side][0]].n, winning_moves(self.game.game_id))
        if not isinstance(record, CheckpointPolicy):
            raise LeagueStateError(f"member {member.id}: a self-play league cannot play a {type(record).__name__}")
        if self.out is None:
            raise LeagueError(f"member {member.id} has no file: the league has no directory")
        tensors, _ = load_checkpoint(self.out / record.file)
        owner = str(member.info.get("learner"))
        if owner in self.algorithms and self.is_search(owner):
            return self._search_member(owner, tensors["network"])
        learner = self._new_learner(owner, 0)
        learner.load_state_dict(tensors["learner"])
        return learner.policy(explore=False)

    def play(self, first: Any, second: Any, episodes: int, seed: int, swap: bool = False) -> np.ndarray:
        """Returns [episodes, 2] of payoff seats 0 and 1 with `first` in seat 0 (`SelfPlayGame.play`)."""
        return self.game.play(first, second, episodes, seed, swap)

    # --- training -----------------------------------------------------------------------------------

    def _train_search(self, learner_id: str) -> dict[str, float]:
        """``steps_per_round`` self-play moves of a search learner through its own `train_step`s (A13.217).

        AlphaZero learns from games against itself with search; the matchmaker's opponent takes
        no part (module docstring). The last train step may take up to one game's moves more.
        """
        trainer = self.learners[learner_id]
        metrics: dict[str, list[float]] = {}
        done = 0
        while done < self.config.steps_per_round:
            result = trainer.train_step(self.config.steps_per_round - done)
            done += int(result.env_steps)
            for key, value in result.metrics.items():
                metrics.setdefault(key, []).append(float(value))
        self.learner_steps[learner_id] += done
        return {k: float(np.mean(v)) for k, v in metrics.items()}

    def _train(self, learner_id: str, opponent: Any, total_steps: int, metrics: dict[str, list[float]]) -> None:
        """`total_steps` env steps of the learner against `opponent`, half in each seat (symmetric games).

        Each seat is one segment: a fresh collector, one lockstep step per collect -> observe ->
        update (`marl.train.collect_and_update`). The update metrics are appended to `metrics`.
        """
        from marl.train import collect_and_update

        side = self.learner_side[learner_id]
        seats = [0, 1] if self.config.sides is None else [self.game.sides.index(side)]
        for seat in seats:
            steps = total_steps // len(seats)
            collector = self.game.collector(int(self.rng.integers(2**31 - 1)))
            self.segments += 1
            try:
                match = MatchLearner(self.game, self.learners[learner_id], opponent, side, seat)
                done = 0
                while done < steps:
                    taken, update = collect_and_update(collector, match, 1, self.segments)
                    done += taken
                    for key, value in update.items():
                        metrics.setdefault(key, []).append(float(value))
                self.learner_steps[learner_id] += done
            finally:
                collector.close()

    def _vs_uniform(self, learner_id: str) -> dict[str, Any]:
        """The learner's greedy win rate and mean return against uniform play, half the episodes in each seat
        (symmetric games: also the win rate in each seat)."""
        side = self.learner_side[learner_id]
        greedy = self.greedy_policy(learner_id)
        half = max(1, self.config.uniform_eval_episodes // 2)
        wins, returns, by_seat = [], [], []
        if self.config.sides is None:
            uniform = self.game.uniform_policy(side)
            for seat in (0, 1):
                table = (greedy, uniform) if seat == 0 else (uniform, greedy)
                played = self.play(*table, half, int(self.rng.integers(2**31 - 1)))
                won = played[:, seat] > played[:, 1 - seat]
                wins.extend(won)
                returns.extend(played[:, seat])
                by_seat.append(float(np.mean(won)))
        else:
            seat = self.game.sides.index(side)
            uniform = self.game.uniform_policy(self.game.sides[1 - seat])
            table = (greedy, uniform) if seat == 0 else (uniform, greedy)
            played = self.play(*table, 2 * half, int(self.rng.integers(2**31 - 1)))
            wins.extend(played[:, seat] > played[:, 1 - seat])
            returns.extend(played[:, seat])
        result = {"win_rate_vs_uniform": float(np.mean(wins)), "return_vs_uniform": float(np.mean(returns))}
        if by_seat:
            result["win_rate_vs_uniform_by_seat"] = by_seat  # [as player 0, as player 1]
        return result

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
        """Sample the new member's matchups against every member it can meet (both seat orders)."""
        new = tuple(len(self.populations[p]) for p in self.seat_population)
        self.payoffs.grow(new)
        half = max(1, self.config.eval_episodes // 2)
        policy = self.member_policy(member)
        for seat in (0, 1):
            if self.seat_population[seat] != member.population:
                continue
            index = len(self.populations[member.population]) - 1
            others = self.populations[self.seat_population[1 - seat]]
            for j, other in enumerate(others):
                entry = (index, j) if seat == 0 else (j, index)
                if self.payoffs.filled()[entry]:
                    continue
                first, second = (policy, self.member_policy(other)) if seat == 0 else (self.member_policy(other), policy)
                # Table entry (i, j) is member i in seat 0 against member j in seat 1.
                self.payoffs.add_samples(entry, self.play(first, second, 2 * half, int(self.rng.integers(2**31 - 1))))

    def _snapshot(self, learner_id: str) -> Member:
        from marl.checkpoint import save_checkpoint

        population = self.game.population_of(self.learner_side[learner_id])
        member_id = self.populations[population].next_id()
        relative = f"members/{member_id}.pt"
        learner = self.learners[learner_id]
        if self.out is not None:
            if self.is_search(learner_id):  # the frozen best network only; the trainer's state is in league.pt
                frozen = {"network": {k: v.detach().clone() for k, v in learner.best.state_dict().items()}}
            else:
                frozen = {"learner": learner.state_dict()}
            save_checkpoint(self.out / relative, frozen,
                            {"kind": "marl-selfplay-member", "member": member_id, "learner": learner_id})
        spec = next(s for s in self.config.learners if s.id == learner_id)
        info = {**snapshot_info(Learner(spec.id, spec.role)), "steps": self.learner_steps[learner_id]}
        if self.out is None:  # in-memory leagues keep the frozen policy object itself
            self._policy_cache[member_id] = self.greedy_policy(learner_id)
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
        """One round: every learner trains against its matched opponent; due snapshots join; state saved."""
        if self.finished:
            raise LeagueError("the self-play league has run all its rounds")
        self._own()
        self.round += 1
        entry: dict[str, Any] = {"round": self.round, "learners": {}}
        for spec in self.config.learners:
            entry["learners"][spec.id] = self._round_of(spec.id)
        entry["elo"] = self._elo()
        entry["population_sizes"] = [len(p) for p in self.populations]
        entry["wall_time"] = self.wall_time
        self.history.append(entry)
        self._save()
        return entry

    def _round_of(self, learner_id: str) -> dict[str, Any]:
        """One learner's part of a round: its matches, its training, its evaluation, a due snapshot; its record."""
        candidates = self._candidates(learner_id)
        rates = self._win_rates()
        segments = 1 if self.is_search(learner_id) else self.config.matches_per_round
        matches = [self.matchmaker.next_matches(candidates, rates, [learner_id])[0] for _ in range(segments)]
        if self.is_search(learner_id):
            metrics = self._train_search(learner_id)  # its own self-play games; the opponent is not used
        else:
            collected: dict[str, list[float]] = {}
            for k, segment in enumerate(matches):
                # Segment k gets its share of the round's steps (the remainder goes to the first ones).
                share = self.config.steps_per_round // segments + (k < self.config.steps_per_round % segments)
                opponent = self.member_policy(next(m for m in candidates if m.id == segment.opponent))
                self._train(learner_id, opponent, share, collected)
            metrics = {k: float(np.mean(v)) for k, v in collected.items()}
        record = {"opponent": matches[0].opponent, "branch": matches[0].branch, "steps": self.learner_steps[learner_id],
                  "metrics": metrics}
        if segments > 1:
            record["opponents"] = [m.opponent for m in matches]
            record["branches"] = [m.branch for m in matches]
        if self.config.uniform_eval_episodes > 0:
            record.update(self._vs_uniform(learner_id))
        due = self.matchmaker.should_snapshot(learner_id, candidates, self._win_rates(), self.learner_steps)
        if due or self.round == self.config.rounds:
            record["snapshot"] = self._snapshot(learner_id).id
            if self.matchmaker.record_snapshot(learner_id, self.learner_steps[learner_id]):
                self.resets[learner_id] += 1
                self.learners[learner_id] = self._new_learner(learner_id, self.resets[learner_id])
                record["reset"] = True
        return record

    def run(self, callback: Callable[["SelfPlayLeague", dict[str, Any]], None] | None = None) -> "SelfPlayLeague":
        """Run the remaining rounds; `callback(league, entry)` after each; the directory's claim is released at the end."""
        self._own()
        try:
            while not self.finished:
                entry = self.step()
                if self.claim is not None:
                    self.claim.beat()
                if callback is not None:
                    callback(self, entry)
        finally:
            if self.claim is not None:
                self.claim.release()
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

        tensors = {
            "learners": {lid: learner.state_dict() for lid, learner in self.learners.items()},
            "payoffs": self.payoffs.to_arrays(),
        }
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

        _check_executor(executor)
        if out is None:
            out = config.out
        if out is None:
            raise LeagueConfigError("selfplay.out: no output directory; set selfplay.out or give --out DIR")
        out = Path(out)
        if any((out / name).exists() for name in (STATE_FILE, MANIFEST_FILE, "state.json")):
            raise LeagueConfigError(f"{out} already holds a league; resume it with `marl league resume {out}`")
        league = cls(config, out)
        league._own()  # a start racing this one is refused before either writes
        try:
            atomic_write_text(out / CONFIG_FILE, dump_config(config))
            league._initialize()
        except BaseException:
            league.claim.release()
            raise
        return league

    @classmethod
    def load(cls, out: str | os.PathLike[str], executor: Any = None, generations: int | None = None) -> "SelfPlayLeague":
        """The league saved in `out` (its last completed round); `generations` raises its number of rounds."""
        from marl.checkpoint import load_checkpoint
        from marl.errors import CheckpointError
        from marl.schema import load_yaml_text

        _check_executor(executor)
        out = Path(out)
        _check_format(out)
        try:
            tensors, meta = load_checkpoint(out / STATE_FILE)
        except CheckpointError as error:
            raise LeagueStateError(str(error)) from None
        if meta.get("kind") != _KIND:
            raise LeagueStateError(f"{out / STATE_FILE}: not a self-play league state")
        config = config_from_dict(load_yaml_text(meta["config_yaml"], f"{out / STATE_FILE} (config)"))
        league = cls(config, out)
        try:
            league._restore(tensors, meta)
        except (KeyError, TypeError, ValueError) as error:
            raise LeagueStateError(f"{out / STATE_FILE}: not a self-play league state ({error})") from None
        if generations is not None:
            if generations < max(1, league.round):
                raise LeagueConfigError(f"generations: {generations} would shrink the league, which has run "
                                        f"{league.round} rounds already")
            league.config = dataclasses.replace(league.config, rounds=generations)
            league._own()
        return league

    def _restore(self, tensors: Mapping[str, Any], meta: Mapping[str, Any]) -> None:
        """Counters, learners (re-initialised as often as they were reset), RNGs, matchmaker, members, payoffs, history."""
        where = str(self.out / STATE_FILE)
        self.round = int(meta["round"])
        self.learner_steps = {k: int(v) for k, v in meta["learner_steps"].items()}
        self.resets = {k: int(v) for k, v in meta["resets"].items()}
        for lid, count in self.resets.items():
            if count:
                self.learners[lid] = self._new_learner(lid, count)
        for lid, state in tensors["learners"].items():
            self.learners[lid].load_state_dict(state)
        self.segments = int(meta["segments"])
        self.rng.bit_generator.state = meta["rng"]
        self.matchmaker.load_state_dict(meta["matchmaker"])
        self.populations = []
        for data in meta["populations"]:
            population = Population(int(data["index"]), tuple(data["seats"]))
            for entry in data["members"]:
                entry = dict(entry)
                policy = entry.pop("policy")
                population.add(Member.from_metadata(entry, policy, where))
            self.populations.append(population)
        self.payoffs = PayoffTable.from_arrays(tensors["payoffs"], where)
        self.history = list(meta["history"])
        self.elapsed_before = float(meta["elapsed"])

    def summary(self) -> dict[str, Any]:
        """JSON-ready: kind, game, rounds, learners' last results, population sizes, Elo, the directory."""
        return _summary(self.config, self.round, self.learner_steps, self.history, [len(p) for p in self.populations],
                        self.wall_time, self.out)

    @classmethod
    def read_status(cls, out: str | os.PathLike[str]) -> tuple[dict[str, Any], list[dict[str, Any]], bool]:
        """``(summary, history, finished)`` of the league in `out` from ``league.pt``'s JSON header (`marl league status`).

        No learner or game is built and the tensors are not read (`load` checks those).
        """
        from marl.checkpoint import read_meta
        from marl.errors import CheckpointError
        from marl.schema import load_yaml_text

        out = Path(out)
        _check_format(out)
        where = out / STATE_FILE
        try:
            meta = read_meta(where)
            if meta.get("kind") != _KIND or not isinstance(meta.get("config_yaml"), str):
                raise CheckpointError(f"{where}: not a self-play league state")
        except CheckpointError as error:
            raise LeagueStateError(str(error)) from None
        config = config_from_dict(load_yaml_text(meta["config_yaml"], f"{where} (config)"))
        try:
            round_, elapsed = int(meta["round"]), float(meta["elapsed"])
            steps = {str(k): int(v) for k, v in dict(meta["learner_steps"]).items()}
            history = [dict(entry) for entry in meta["history"]]
            sizes = [len(list(population["members"])) for population in meta["populations"]]
        except (KeyError, TypeError, ValueError) as error:
            raise LeagueStateError(f"{where}: not a self-play league state ({error})") from None
        return _summary(config, round_, steps, history, sizes, elapsed, out), history, round_ >= config.rounds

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
