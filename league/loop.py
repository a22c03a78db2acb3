"""The PSRO league engine (kind "psro"): generations over an exact game, saved after every generation.

One generation (Lanctot et al. 2017; seed A13.262 for the self-play view):

1. every population's oracle answers the meta-strategy mixture of the other seats
   (`league.oracles`, run through the executor);
2. the answers join their populations (an exact duplicate adds a copy instead of a member);
3. the payoff table grows and its new entries are evaluated (executor jobs, `league.backends`);
4. the meta-solver turns the table into the next meta-strategy (`league.meta_solvers`);
5. the exploitability of that meta-strategy (its reach-weighted mixture) is measured: exactly, or
   (``exploitability.method``: approximate, or auto on a game with many information states) as a
   one-sided LOWER BOUND from learned best responses (`league.approx_exploitability`);
6. the state is written atomically (`league.state`).

An approximate generation's history entry holds the lower bounds where an exact one holds the
values (``exploitability``, ``nash_conv``, and ``best_response_values`` = each seat's exact value
plus its gain's lower bound), says so in ``exploitability_bound`` ("lower bound (learned best
responses: ...)"), and adds ``exploitability_estimate``, ``nash_conv_estimate``,
``nash_conv_stderr``, ``confidence`` and ``approximate`` (each seat's `SeatGain`). Its seed comes
from the league RNG, drawn only by approximate leagues, so exact leagues are unchanged.

Fictitious play on a two-player normal-form game may run many generations per step
(`league.generations_per_step`, league.fictitious): one history entry and one save per step.

Generation 0 is the initial population. Randomness comes only from one `np.random.Generator`
seeded by the config, whose state is saved with the league, so a league killed at any point and
loaded again ends bit-for-bit where an uninterrupted run ends (wall times aside).

`League` implements `league.engine.LeagueEngine`: its directory declares kind "psro", format
version 1, in ``league.json``. Directories without the manifest (``state.json`` only) are the
same format and load as version 1. While a process writes the directory (from `create`, or a
`load` with more generations, to the end of `run`) it holds a claim on it (`marl.ownership`):
a second process is refused in one line.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from league import fictitious
from league.approx_exploitability import approximate_seat_job, combine, seat_gain_from_dict
from league.backends import exploitability_job, make_backend, payoff_block_job
from league.config import Config, config_from_dict, dump_config, with_overrides
from league.errors import LeagueConfigError, LeagueError, LeagueStateError
from league.evaluation_schedule import openspiel_sampler, sample_until_bound
from league.manifest import read_manifest, write_manifest
from league.meta_solvers import solve_meta_game
from league.oracles import ResponseRequest, make_oracle
from league.payoffs import PayoffTable, new_blocks
from league.population import Member, Population, check_distribution
from league.state import LeagueDirectory, LeagueState
from marl.executors import LocalExecutor
from marl.ownership import Claim, claim, run_owned

Callback = Callable[["League", dict[str, Any]], None]


class League:
    """A PSRO league over an exact model: populations, payoff table, meta-strategy and history."""

    kind = "psro"
    format_version = 1

    def __init__(self, config: Config, directory: LeagueDirectory | None = None, executor: Any = None) -> None:
        self.config = config
        self.directory = directory
        # Where the jobs run: the caller's executor (the CLI makes it from `config.executor`), else this process.
        self.executor = executor if executor is not None else LocalExecutor()
        self.game = make_backend(config.league.game)
        self.exploitability_method = self._exploitability_method()
        # Oracles see the resolved method (never "auto"): a trained oracle may then leave out its
        # exact best response when the league measures no exact exploitability either.
        resolved = dataclasses.replace(config.exploitability, method=self.exploitability_method)
        self.oracle = make_oracle(config.league.oracle, dataclasses.replace(config, exploitability=resolved))
        self.rng = np.random.default_rng(config.league.seed)
        self.seat_population: list[int] = []
        self.populations: list[Population] = []
        self.payoffs = PayoffTable(self.game.num_players)
        self.payoffs_version = 0
        self.meta_strategy: list[np.ndarray] = []
        self.history: list[dict[str, Any]] = []
        self.generation = -1
        self.status = "running"
        self.stop_reason: str | None = None
        self.counters: dict[str, Any] = {"oracle_jobs": 0, "payoff_jobs": 0, "elapsed_seconds": 0.0}
        self._session_start = time.perf_counter()
        self._elapsed_before = 0.0
        self._mixtures: list[Any] | None = None
        self._payoff_sampling: dict[str, Any] | None = None  # this generation's, with payoffs.method "sampled"
        self.path: Path | None = directory.path if directory is not None else None
        self.claim: Claim | None = None  # this process's claim on the directory while it writes it

    # --- construction ---------------------------------------------------------------------------

    @classmethod
    def create(cls, config: Config, out: str | os.PathLike | None = None, executor: Any = None) -> "League":
        """A new league at generation 0; with `out` its directory (and manifest) is created and the state saved."""
        directory = LeagueDirectory(out) if out is not None else None
        league = cls(config, directory, executor)
        shared = league._shared_population()  # every check runs before the directory is touched
        if directory is not None:
            directory.create(dump_config(config))
            league._own()
            write_manifest(directory.path, cls.kind, cls.format_version)
        league._initialize(shared)
        return league

    def _own(self) -> None:
        """Claim the directory for this process unless it holds it already (`marl.ownership`)."""
        if self.directory is not None and (self.claim is None or not self.claim.held):
            self.claim = claim(self.directory.path)

    @classmethod
    def load(cls, out: str | os.PathLike, executor: Any = None, generations: int | None = None) -> "League":
        """The league saved in `out`, checked, ready to step; `generations` raises its total.

        Nothing is written unless `generations` is given (then the config, before the first step);
        history lines a killed run wrote past the saved state are dropped by the next save.
        """
        directory = LeagueDirectory(out)
        config, state = _read(directory)
        if generations is not None:
            if generations < state.generation:
                raise LeagueError(
                    f"the league is already at generation {state.generation}; --generations {generations} would shrink it"
                )
            config = with_overrides(config, {"league.generations": generations})
        league = cls(config, directory, executor)
        league._restore(state)
        # Everything is checked; from here on the directory may be written.
        if generations is not None:
            league._own()
            directory.write_config(dump_config(config))
            if league.status == "finished" and league.stop_reason == "generations" and generations > league.generation:
                league.status, league.stop_reason = "running", None
                league._save()
        return league

    def _restore(self, state: LeagueState) -> None:
        """Adopt a loaded state (checked against this config's game)."""
        sizes_ok = len(state.seat_population) == self.game.num_players
        if not sizes_ok:
            raise LeagueStateError(
                f"the saved league has {len(state.seat_population)} seats but {self.config.league.game} has "
                f"{self.game.num_players} players"
            )
        expected_seats = [p.index for p in state.populations for _ in p.seats]
        if sorted(state.seat_population) != sorted(expected_seats):
            raise LeagueStateError("the saved seats and populations do not agree")
        for population in state.populations:
            for member in population:
                try:
                    self.game.check_policy(population.seats[0], member.policy, f"saved member {member.id}")
                except LeagueError as error:
                    raise LeagueStateError(f"{error} of {self.config.league.game}") from None
        self.seat_population = list(state.seat_population)
        self.populations = state.populations
        self.payoffs = state.payoffs
        self.payoffs_version = state.payoffs_version
        for weights, population in zip(state.meta_strategy, self.populations):
            check_distribution(weights, len(population), f"saved meta-strategy of population {population.index}")
        # The saved lists, not renormalised copies, are what the interrupted run had in memory.
        self.meta_strategy = [np.asarray(m, dtype=np.float64) for m in state.meta_strategy]
        try:
            self.rng.bit_generator.state = state.rng_state
        except (TypeError, ValueError, KeyError) as error:
            raise LeagueStateError(f"the saved RNG state does not fit this league's generator ({error})") from None
        self.history = state.history
        self.generation = state.generation
        self.status = state.status
        self.stop_reason = state.stop_reason
        self.counters = dict(state.counters)
        self._elapsed_before = float(self.counters.get("elapsed_seconds", 0.0))
        self._session_start = time.perf_counter()
        self._mixtures = None

    # --- the loop --------------------------------------------------------------------------------

    @property
    def finished(self) -> bool:
        """True once the league has run its generations or reached its target exploitability."""
        return self.status == "finished"

    def run(self, callback: Callback | None = None, max_generations: int | None = None) -> "League":
        """Step until finished (or `max_generations` more steps); `callback(league, entry)` after each.

        The directory's claim is released when the run returns or raises.
        """
        self._own()
        run_owned(self, callback, max_generations)
        return self

    def step(self) -> dict[str, Any]:
        """Run one generation and save the state; returns its history entry."""
        if self.finished:
            raise LeagueError(f"the league is finished ({self.stop_reason}); resume with more generations to go on")
        self._own()
        block = self._fictitious_block()
        if block is not None:
            return block
        generation = self.generation + 1
        mixtures = self._current_mixtures()
        # One seed per population per generation, drawn even by exact oracles, so that the
        # generator's stream does not depend on which oracle ran.
        seeds = [int(s) for s in self.rng.integers(0, 2**31 - 1, size=len(self.populations))]
        requests = []
        for population, seed in zip(self.populations, seeds):
            seat = population.seats[0]
            opponents = [None if s == seat else mixtures[self.seat_population[s]] for s in range(self.game.num_players)]
            requests.append(ResponseRequest(population.index, seat, opponents, seed, mixtures[population.index]))
        responses = self.oracle.respond(self.game, requests, self.executor)
        self.counters["oracle_jobs"] += len(requests)
        added = []
        for population, request, response in zip(self.populations, requests, responses):
            position = population.find(response.policy) if self.config.league.deduplicate else None
            if position is not None:
                population.members[position].copies += 1
                continue
            member = Member(
                id=population.next_id(),
                population=population.index,
                role="best_response",
                generation=generation,
                policy=response.policy,
                created_at=time.time(),
                info={**response.info, "seed": request.seed},
            )
            population.add(member)
            added.append(member.id)
        best_response_values = [r.value for r in responses]
        return self._finish_generation(generation, added, best_response_values)

    def _is_fictitious_play(self) -> bool:
        """Whether this league is fictitious play on a two-player normal-form game (league.fictitious)."""
        league = self.config.league
        return fictitious.applicable(self.game.payoff_tensor(), league.meta_solver, league.oracle, league.deduplicate)

    def _fictitious_block(self) -> dict[str, Any] | None:
        """Up to `league.generations_per_step` fictitious-play generations in one loop (league.fictitious).

        None when the league is not fictitious play on a two-player normal-form game, when the
        setting is 1, or when the next generation's best response is not yet a member (the
        generic step adds it).
        """
        league = self.config.league
        if league.generations_per_step <= 1 or not self._is_fictitious_play():
            return None
        target = league.target_exploitability
        result = fictitious.run_block(
            self.game.payoff_tensor(),
            self.populations,
            self.seat_population,
            self.rng,
            min(league.generations_per_step, league.generations - self.generation),
            None if target is None else target * self.game.num_players,
        )
        if result.generations == 0:
            return None
        self.counters["oracle_jobs"] += result.generations * len(self.populations)
        return self._finish_generation(
            self.generation + result.generations, [], result.response_values, generations_in_step=result.generations
        )

    def _shared_population(self) -> bool:
        """Whether all seats share one population (league.populations, checked against the game)."""
        if self.config.league.meta_solver == "nash" and self.game.num_players > 2:
            # Gambit's N-player solvers (gnm, logit) can run for minutes on the degenerate
            # meta-games PSRO builds (near-duplicate members); the other meta-solvers handle N.
            raise LeagueError(
                f"league.meta_solver: 'nash' needs a two-player game; {self.config.league.game} has "
                f"{self.game.num_players} players (use prd, alpharank or uniform)"
            )
        league = self.config.league
        if league.generations_per_step > 1 and not self._is_fictitious_play():
            raise LeagueError(
                f"league.generations_per_step: {league.generations_per_step} needs fictitious play on a two-player "
                "normal-form game (meta_solver uniform, oracle exact_br, deduplicate true); "
                f"this league ({league.game}, {league.meta_solver}, {league.oracle}) runs one generation per step"
            )
        symmetric = self.game.symmetric()
        mode = self.config.league.populations
        if mode == "shared" and not symmetric:
            raise LeagueError(
                f"league.populations: 'shared' needs a symmetric two-player normal-form game; "
                f"{self.config.league.game} is not (use per_seat or auto)"
            )
        return mode == "shared" or (mode == "auto" and symmetric)

    def _exploitability_method(self) -> str:
        """``exact`` or ``approximate``: `exploitability.method`, with ``auto`` decided by the game's size.

        auto is approximate for an OpenSpiel game with more than `auto_max_information_states`
        information states (every player's, from the sequence form the backend holds), exact
        otherwise. A lower bound cannot show that a target was reached: with a target set, an
        approximate league is refused.
        """
        settings = self.config.exploitability
        method = settings.method
        if method == "auto":
            large = self.game.kind == "openspiel" and sum(len(k) for k in self.game.form.keys) > settings.auto_max_information_states
            method = "approximate" if large else "exact"
        if method == "approximate" and self.config.league.target_exploitability is not None:
            count = sum(len(k) for k in self.game.form.keys)
            raise LeagueConfigError(
                f"league.target_exploitability: {self.config.league.game} has {count} information states, more than "
                f"exploitability.auto_max_information_states ({settings.auto_max_information_states}), so its "
                "exploitability is measured as a lower bound, which cannot show that a target was reached (unset the "
                "target, or set exploitability.method: exact)"
            )
        return method

    def _initialize(self, shared: bool) -> None:
        """Generation 0: one initial member per population, its payoffs, meta-strategy and exploitability."""
        if shared:
            self.seat_population = [0] * self.game.num_players
            self.populations = [Population(0, tuple(range(self.game.num_players)))]
        else:
            self.seat_population = list(range(self.game.num_players))
            self.populations = [Population(p, (p,)) for p in range(self.game.num_players)]
        added = []
        for population in self.populations:
            policy = self.game.initial_policy(population.seats[0], self.config.league.initial_policy, self.rng)
            member = Member(
                id=population.next_id(),
                population=population.index,
                role="initial",
                generation=0,
                policy=policy,
                created_at=time.time(),
                info={"initial_policy": self.config.league.initial_policy},
            )
            population.add(member)
            added.append(member.id)
        self._finish_generation(0, added, None)

    def _finish_generation(
        self, generation: int, added: list[str], best_response_values: list[float] | None, generations_in_step: int = 1
    ) -> dict[str, Any]:
        self._payoff_sampling = None
        self._evaluate_new_entries(generation)
        shared = len(self.populations) == 1 and self.game.num_players > 1
        self.meta_strategy = solve_meta_game(
            self.config.league.meta_solver,
            self.payoffs.values(),
            [p.copies() for p in self.populations],
            shared,
            self.config,
        )
        self._mixtures = None
        mixtures = self._current_mixtures()
        profile = [mixtures[self.seat_population[s]] for s in range(self.game.num_players)]
        if self.exploitability_method == "approximate":
            result = self._approximate_exploitability(profile)
        else:
            result = self.executor.map(exploitability_job, [self.game.exploitability_job(profile)])[0]
        elapsed = self._elapsed_before + (time.perf_counter() - self._session_start)
        self.counters["elapsed_seconds"] = elapsed
        entry = {
            "generation": generation,
            "wall_time": elapsed,
            "exploitability": float(result["exploitability"]),
            "nash_conv": float(result["nash_conv"]),
            "values": [float(v) for v in result["values"]],
            "best_response_values": [float(v) for v in result["best_response_values"]],
            "oracle_values": best_response_values,
            "population_sizes": [len(p) for p in self.populations],
            "new_members": added,
            "meta_strategy": [[float(w) for w in m] for m in self.meta_strategy],
            "meta_game_values": self._meta_game_values(),
        }
        if "bound" in result:
            entry["exploitability_bound"] = str(result["bound"])
        for key in ("exploitability_estimate", "nash_conv_estimate", "nash_conv_stderr", "confidence", "approximate"):
            if key in result:
                entry[key] = result[key]
        if generations_in_step > 1:
            entry["generations_in_step"] = generations_in_step
        if self._payoff_sampling is not None:
            entry["payoff_sampling"] = self._payoff_sampling
        self.history.append(entry)
        self.generation = generation
        target = self.config.league.target_exploitability
        if target is not None and entry["exploitability"] <= target:
            self.status, self.stop_reason = "finished", "target_exploitability"
        elif generation >= self.config.league.generations:
            self.status, self.stop_reason = "finished", "generations"
        self._save()
        return entry

    def _approximate_exploitability(self, profile: list[Any]) -> dict[str, Any]:
        """Lower bounds from learned best responses to `profile` (one executor job per seat), as an entry's fields.

        The profile's own values are exact (the backend's payoffs: the sequence form) unless
        `approximate.profile_values` is ``sampled``.
        """
        settings = self.config.exploitability.approximate
        seed = int(self.rng.integers(0, 2**31 - 1))
        values = [float(v) for v in self.game.payoffs([[p] for p in profile]).reshape(self.game.num_players)]
        sampled = settings.profile_values == "sampled"
        jobs = [{"game": self.game.game_id, "seat": seat, "tables": profile, "config": dataclasses.asdict(settings),
                 "seed": seed, "value": None if sampled else values[seat]} for seat in range(self.game.num_players)]
        measured = combine([seat_gain_from_dict(r) for r in self.executor.map(approximate_seat_job, jobs)], settings)
        self.counters["approximate_jobs"] = int(self.counters.get("approximate_jobs", 0)) + len(jobs)
        return {
            "exploitability": measured.exploitability_lower_bound,
            "nash_conv": measured.nash_conv_lower_bound,
            "values": measured.values,
            "best_response_values": measured.best_response_lower_bounds,
            "bound": measured.describe(),
            "exploitability_estimate": measured.exploitability_estimate,
            "nash_conv_estimate": measured.nash_conv_estimate,
            "nash_conv_stderr": measured.nash_conv_stderr,
            "confidence": measured.confidence,
            "approximate": [dataclasses.asdict(s) for s in measured.seats],
        }

    def _meta_game_values(self) -> list[float]:
        """Each seat's expected return when every seat plays its meta-strategy (exact payoffs)."""
        table = self.payoffs.values()
        weights = [self.meta_strategy[self.seat_population[s]] for s in range(self.game.num_players)]
        values = []
        for seat in range(self.game.num_players):
            value = table[seat]
            for w in reversed(weights):
                value = value @ w
            values.append(float(value))
        return values

    def _evaluate_new_entries(self, generation: int) -> None:
        if self.config.payoffs.method == "sampled":
            self._sample_entries(generation)
            return
        old = self.payoffs.sizes
        new = tuple(len(self.populations[p]) for p in self.seat_population)
        if new == old:
            return
        self.payoffs.grow(new)
        blocks = new_blocks(old, new)
        jobs = []
        for block in blocks:
            policies = [
                [self.game.job_policy(self.populations[self.seat_population[s]][i].policy) for i in block[s]]
                for s in range(len(block))
            ]
            jobs.append(self.game.payoff_job(policies))
        results = self.executor.map(payoff_block_job, jobs)
        for block, values in zip(blocks, results):
            self.payoffs.set_exact(block, values)
        self.counters["payoff_jobs"] += len(jobs)
        self.payoffs_version += 1

    def _sample_entries(self, generation: int) -> None:
        """``payoffs.method: sampled``: episodes of the members until the meta-strategy's bound holds (or the budget)."""
        settings = self.config.payoffs
        self.payoffs.grow(tuple(len(self.populations[p]) for p in self.seat_population))
        tables = [[self.game.job_policy(m.policy) for m in self.populations[self.seat_population[s]]] for s in (0, 1)]
        sampler = openspiel_sampler(self.game.model, tables[0], tables[1])
        # One generator per generation, from the league's seed: a resumed league samples the same episodes.
        rng = np.random.default_rng([self.config.league.seed, generation, 7])
        result = sample_until_bound(self.payoffs, sampler, settings.schedule, settings.epsilon, rng,
                                    budget=settings.budget, min_samples=settings.min_samples, chunk=settings.chunk)
        self._payoff_sampling = {"episodes": result.samples, "bound": result.bound, "bound_reached": result.stopped,
                                 "total_episodes": int(self.payoffs.count.sum())}
        self.payoffs_version += 1

    def _current_mixtures(self) -> list[Any]:
        """Per population, the meta-strategy mixture as one policy (cached until the meta-strategy changes)."""
        if self._mixtures is None:
            self._mixtures = []
            for population, weights in zip(self.populations, self.meta_strategy):
                keep = np.flatnonzero(np.asarray(weights) > 0.0)
                members = [population[i] for i in keep]
                self._mixtures.append(self.game.mixture(population.seats[0], members, np.asarray(weights)[keep]))
        return self._mixtures

    def mixture(self, population: int) -> Any:
        """The current meta-strategy of `population` as one policy (a table or a strategy vector)."""
        return self._current_mixtures()[population]

    # --- saving ----------------------------------------------------------------------------------

    def state(self) -> LeagueState:
        """The current state as saved on disk."""
        return LeagueState(
            generation=self.generation,
            seat_population=list(self.seat_population),
            populations=self.populations,
            payoffs=self.payoffs,
            meta_strategy=[[float(w) for w in m] for m in self.meta_strategy],
            rng_state=self.rng.bit_generator.state,
            history=self.history,
            counters=dict(self.counters),
            status=self.status,
            stop_reason=self.stop_reason,
            payoffs_version=self.payoffs_version,
        )

    def _save(self) -> None:
        if self.directory is not None:
            self.directory.save(self.state())
            if not self.directory.has_manifest():  # a directory written before manifests existed
                write_manifest(self.directory.path, self.kind, self.format_version)

    # --- reporting -------------------------------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        """A JSON-ready summary: game, progress, last exploitability, populations, payoff table."""
        return _summary(self.config, self.state(), self.path)

    @classmethod
    def read_config(cls, out: str | os.PathLike) -> Config:
        """The config of the league saved in `out`, checked as `load` checks it; nothing is built."""
        return _read(LeagueDirectory(out))[0]

    @classmethod
    def read_status(cls, out: str | os.PathLike) -> tuple[dict[str, Any], list[dict[str, Any]], bool]:
        """``(summary, history, finished)`` of the league saved in `out`, checked but without building its game.

        What `marl league status` prints: the config and state are read and checked as `load`
        reads them, but no backend, oracle or executor is made, so no game library is imported.
        """
        directory = LeagueDirectory(out)
        config, state = _read(directory)
        return _summary(config, state, directory.path), state.history, state.status == "finished"

    def report(self, out: str | os.PathLike) -> list[Path]:
        """Write the league's plots and ``report.md`` under `out` (`league.report`); return the files."""
        from league.report import write_report

        return write_report(self, out)


def _summary(config: Config, state: LeagueState, path: Path | None) -> dict[str, Any]:
    """The summary of a league of `config` in `state` (`League.summary`)."""
    last = state.history[-1] if state.history else {}
    return {
        "kind": League.kind,
        "game": config.league.game,
        "meta_solver": config.league.meta_solver,
        "oracle": config.league.oracle,
        "seed": config.league.seed,
        "generation": state.generation,
        "generations": config.league.generations,
        "status": state.status,
        "stop_reason": state.stop_reason,
        "exploitability": last.get("exploitability", math.nan),
        "nash_conv": last.get("nash_conv", math.nan),
        # Where the last measurement is a bound ("lower bound (...)"), what kind; None when exact.
        "exploitability_bound": last.get("exploitability_bound"),
        "wall_time": last.get("wall_time", math.nan),
        "population_sizes": [len(p) for p in state.populations],
        "meta_strategy": [[float(w) for w in m] for m in state.meta_strategy],
        "members": [[m.id for m in p] for p in state.populations],
        "payoffs": state.payoffs.summary(),
        "out": str(path) if path is not None else None,
    }


def _read(directory: LeagueDirectory) -> tuple[Config, LeagueState]:
    """The checked config and state of a psro league directory (LeagueStateError otherwise); writes nothing."""
    manifest = read_manifest(directory.path)
    if manifest["kind"] != League.kind:
        raise LeagueStateError(f"{directory.path} holds a {manifest['kind']} league, not a {League.kind} league")
    if manifest["format_version"] != League.format_version:
        raise LeagueStateError(
            f"{directory.path}: a {League.kind} league of format version {manifest['format_version']}; "
            f"this marl reads format version {League.format_version}"
        )
    if not directory.is_league():
        raise LeagueStateError(f"{directory.path} is not a league directory (no state.json)")
    text = directory.read_config_text()
    try:
        config = config_from_dict(_stored_config_data(text, str(directory.config_file)))
    except LeagueError as error:
        raise LeagueStateError(f"the league's config is invalid: {error}") from None
    return config, directory.load()


def _stored_config_data(text: str, source: str) -> Any:
    """The data of a league directory's config.yaml, without the keys format 1 wrote that the schema has dropped.

    ``rl.warm_start: false`` (the only value that was ever accepted) is such a key.
    """
    from marl.errors import ConfigError
    from marl.schema import load_yaml_text

    try:
        data = load_yaml_text(text, source)
    except ConfigError as error:
        raise LeagueConfigError(str(error)) from None
    rl = data.get("rl") if isinstance(data, dict) else None
    if isinstance(rl, dict) and rl.get("warm_start") is False:
        data = {**data, "rl": {key: value for key, value in rl.items() if key != "warm_start"}}
    return data
