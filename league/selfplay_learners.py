"""The learner side of a self-play league: its learners, its members as policies, a round's training, its matches.

A self-play league (`league.selfplay.SelfPlayLeague`) splits into a driver -- the population, the
payoff table, the matchmaker, the history, the league RNG, the saved state -- and the work the
driver hands out, which lives here:

- `LeagueWorker` holds the league's game (`league.selfplay_play.SelfPlayGame`), some of its
  learners (all of them in this process, or one per Ray actor: `league.selfplay_ray`) and the
  frozen members it has been sent, as policies built once and cached.
- `LeagueWorker.train_round` runs one learner's part of a round from a `RoundPlan` the driver
  made: its segments (an opponent, a step share and one collector seed per seat played), then its
  evaluation against uniform play. Everything random in it comes from the plan's seeds and the
  learner's own state, so the same plan on the same learner state gives the same `RoundResult`
  wherever it runs.
- `LeagueWorker.play` plays one payoff-table match between two members (`MemberSpec`s).

A member travels as a `MemberSpec`: its id, population, policy record, the learner that made it
and -- for a snapshot -- the tensors of its member file, so a worker on another machine needs no
shared file system.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np

from league.errors import LeagueConfigError, LeagueStateError
from league.population import AnchorPolicy, CheckpointPolicy, Policy, UniformPolicy
from league.selfplay_config import SEARCH_LEARNERS, SelfPlayConfig, learner_choice
from league.selfplay_play import BOTH, MatchLearner, SelfPlayGame, WinningRandomPolicy

__all__ = ["LeagueWorker", "MatchJob", "MemberSpec", "RoundPlan", "RoundResult", "Segment"]


@dataclass(frozen=True)
class MemberSpec:
    """A member as a worker plays it: id, population, policy record, owner learner, member-file tensors."""

    id: str
    population: int
    policy: Policy
    owner: str | None = None  # the learner a snapshot froze (None: the uniform member, an anchor)
    tensors: Mapping[str, Any] | None = None  # a snapshot's member file: {"learner": ...} or {"network": ...}


@dataclass(frozen=True)
class Segment:
    """One training segment: `steps` env steps against `opponent`, one collector seed per seat played."""

    opponent: Any  # a MemberSpec (a Ray pool sends an object reference to one)
    steps: int
    seeds: tuple[int, ...]


@dataclass(frozen=True)
class RoundPlan:
    """One learner's part of a round, as the driver planned it (`LeagueWorker.train_round`)."""

    learner_id: str
    segments: tuple[Segment, ...]  # empty for a search learner, which trains on its own games
    first_segment: int  # the id of the first collector; episode ids of segment k start at k << 32
    uniform_seeds: tuple[int, ...]  # one per seat of the evaluation against uniform play (empty: none)


@dataclass
class RoundResult:
    """What a learner's round produced: steps, mean update metrics, the vs-uniform record, its state."""

    learner_id: str
    steps: int
    metrics: dict[str, float]
    vs_uniform: dict[str, Any]
    state: dict[str, Any]  # learner.state_dict() at the end of the round
    frozen: dict[str, Any] = field(default_factory=dict)  # what a snapshot taken now stores


@dataclass(frozen=True)
class MatchJob:
    """A payoff-table match: `episodes` episodes of `first` in seat 0 against `second` in seat 1."""

    first: Any  # MemberSpec (or an object reference to one)
    second: Any
    episodes: int
    seed: int


class LeagueWorker:
    """The league's game, some of its learners, and the members it was sent as cached policies."""

    def __init__(self, config: SelfPlayConfig, learner_ids: Iterable[str] = ()) -> None:
        """Build the game of `config` and a generation-0 learner for each id of `learner_ids`."""
        self.config = config
        self.game = SelfPlayGame(config)
        self.agents = self.game.agents
        self.algorithms = {s.id: learner_choice(config, s) for s in config.learners}
        self.learner_side = {s.id: (s.side if s.side is not None else BOTH) for s in config.learners}
        self.learners = {lid: self.new_learner(lid, 0) for lid in learner_ids}
        self._policies: dict[str, Any] = {}
        self._templates: dict[str, Any] = {}  # owner id -> a learner whose shapes a search member's network takes

    # --- learners -----------------------------------------------------------------------------------

    def is_search(self, learner_id: str) -> bool:
        """Whether the learner is a search learner (AlphaZero: trains on its own games, plays from states)."""
        return self.algorithms[learner_id][0] in SEARCH_LEARNERS

    def new_learner(self, learner_id: str, generation: int) -> Any:
        """A fresh learner, seeded from the league seed, its id and how often it was reset (`generation`)."""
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

    def reset(self, learner_id: str, generation: int) -> dict[str, Any]:
        """Re-initialise the learner as its `generation`-th reset builds it; its new state."""
        self.learners[learner_id] = self.new_learner(learner_id, generation)
        return self.learners[learner_id].state_dict()

    def load(self, learner_id: str, state: Mapping[str, Any], resets: int) -> None:
        """Set the learner to a saved `state` (built as its `resets`-th reset first, so its shapes and seed match)."""
        if resets or learner_id not in self.learners:
            self.learners[learner_id] = self.new_learner(learner_id, resets)
        try:
            self.learners[learner_id].load_state_dict(state)
        except (KeyError, TypeError, ValueError, RuntimeError, IndexError) as error:
            first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise LeagueStateError(f"learners.{learner_id}: the saved state does not fit its learner ({first})") from None

    def state(self, learner_id: str) -> dict[str, Any]:
        """The learner's state dict."""
        return self.learners[learner_id].state_dict()

    def greedy_policy(self, learner_id: str) -> Any:
        """The learner's current test-time policy (AlphaZero: greedy search with ``eval_simulations``)."""
        learner = self.learners[learner_id]
        if self.is_search(learner_id):
            # Searching from the state, the player-0 policy serves either seat (the mover is read off the state).
            return learner.policies(explore=False)[self.agents[0]]
        return learner.policy(explore=False)

    def frozen(self, learner_id: str) -> dict[str, Any]:
        """What a snapshot of the learner stores: the learner's state, or a search learner's best network only."""
        learner = self.learners[learner_id]
        if self.is_search(learner_id):  # the trainer's own state is in the league's state file
            return {"network": {k: v.detach().clone() for k, v in learner.best.state_dict().items()}}
        return {"learner": learner.state_dict()}

    # --- members ------------------------------------------------------------------------------------

    def knows(self, member_id: str) -> bool:
        """Whether this worker has the member's policy already."""
        return member_id in self._policies

    def member_policy(self, spec: MemberSpec) -> Any:
        """The frozen policy of a member (built on first sight, then cached by id)."""
        cached = self._policies.get(spec.id)
        if cached is None:
            cached = self._policies[spec.id] = self._build_member(spec)
        return cached

    def _build_member(self, spec: MemberSpec) -> Any:
        side = self.game.sides[spec.population]
        record = spec.policy
        if isinstance(record, UniformPolicy) or record == AnchorPolicy("uniform"):
            return self.game.uniform_policy(side)
        if record == AnchorPolicy("winning_random"):
            from games.tactics import winning_moves

            actions = self.game.action_spaces[self.game.side_agents[side][0]].n
            return WinningRandomPolicy(actions, winning_moves(self.game.game_id))
        if not isinstance(record, CheckpointPolicy):
            raise LeagueStateError(f"member {spec.id}: a self-play league cannot play a {type(record).__name__}")
        owner, tensors = str(spec.owner), spec.tensors
        if owner not in self.algorithms:
            raise LeagueStateError(f"member {spec.id}: made by learner {owner!r}, which this league does not have")
        if not isinstance(tensors, Mapping):
            raise LeagueStateError(f"member {spec.id}: its file holds no tensors")
        key = "network" if self.is_search(owner) else "learner"
        if key not in tensors:
            raise LeagueStateError(f"member {spec.id}: its file holds no {key!r} entry")
        if self.is_search(owner):
            return self._search_member(spec.id, owner, tensors["network"])
        learner = self.new_learner(owner, 0)
        try:
            learner.load_state_dict(tensors["learner"])
        except (KeyError, TypeError, ValueError, RuntimeError, IndexError) as error:
            raise LeagueStateError(f"member {spec.id}: its learner state does not fit learner {owner} ({error})") from None
        return learner.policy(explore=False)

    def _search_member(self, member_id: str, owner: str, weights: Any) -> Any:
        """A frozen AlphaZero network as a member: greedy search with its learner's ``eval_simulations``."""
        import torch

        from marl.planning.alphazero import AlphaZeroPolicy, PolicyValueNet

        trainer = self.learners.get(owner) or self._templates.get(owner)
        if trainer is None:
            trainer = self._templates[owner] = self.new_learner(owner, 0)
        config = trainer.config
        with torch.random.fork_rng(devices=[]):  # building the module must not move the global torch RNG
            net = PolicyValueNet(trainer.input_size, trainer.num_actions, config.hidden_sizes)
        try:
            net.load_state_dict(dict(weights))
        except (RuntimeError, TypeError, ValueError) as error:
            raise LeagueStateError(f"member {member_id}: its network does not fit learner {owner}'s config ({error})") from None
        return AlphaZeroPolicy(trainer.game, net, 0, config.search_config(config.eval_simulations), explore=False,
                               temperature=config.temperature)

    def play(self, job: MatchJob) -> np.ndarray:
        """[episodes, 2] of payoff seats 0 and 1 of one match (`SelfPlayGame.play`)."""
        first, second = self.member_policy(job.first), self.member_policy(job.second)
        return self.game.play(first, second, job.episodes, job.seed)

    # --- a round ------------------------------------------------------------------------------------

    def train_round(self, plan: RoundPlan) -> RoundResult:
        """The learner's part of a round: its segments (or its own search games), then its vs-uniform evaluation."""
        lid = plan.learner_id
        if self.is_search(lid):
            steps, metrics = self._train_search(lid)
        else:
            steps, collected, segment = 0, {}, plan.first_segment
            for part in plan.segments:
                opponent = self.member_policy(part.opponent)
                steps += self._train(lid, opponent, part, segment, collected)
                segment += len(part.seeds)
            metrics = {k: float(np.mean(v)) for k, v in collected.items()}
        vs_uniform = self._vs_uniform(lid, plan.uniform_seeds) if plan.uniform_seeds else {}
        return RoundResult(lid, steps, metrics, vs_uniform, self.state(lid), self.frozen(lid))

    def _train_search(self, learner_id: str) -> tuple[int, dict[str, float]]:
        """``steps_per_round`` self-play moves of a search learner through its own `train_step`s (A13.217).

        AlphaZero learns from games against itself with search; the matchmaker's opponent takes
        no part. The last train step may take up to one game's moves more.
        """
        trainer = self.learners[learner_id]
        metrics: dict[str, list[float]] = {}
        done = 0
        while done < self.config.steps_per_round:
            result = trainer.train_step(self.config.steps_per_round - done)
            done += int(result.env_steps)
            for key, value in result.metrics.items():
                metrics.setdefault(key, []).append(float(value))
        return done, {k: float(np.mean(v)) for k, v in metrics.items()}

    def _train(self, learner_id: str, opponent: Any, part: Segment, segment: int, metrics: dict[str, list[float]]) -> int:
        """`part.steps` env steps of the learner against `opponent`, split evenly over the seats it plays.

        Each seat is one collector (`part.seeds` seeds it, `segment` numbers it), stepped one
        lockstep step per collect -> observe -> update (`marl.train.collect_and_update`); the
        update metrics are appended to `metrics`. Returns the steps taken.
        """
        from marl.train import collect_and_update

        side = self.learner_side[learner_id]
        seats = [0, 1] if self.config.sides is None else [self.game.sides.index(side)]
        taken = 0
        for seat, seed, number in zip(seats, part.seeds, range(segment + 1, segment + 1 + len(seats)), strict=True):
            steps = part.steps // len(seats)
            collector = self.game.collector(seed)
            try:
                match = MatchLearner(self.game, self.learners[learner_id], opponent, side, seat)
                done = 0
                while done < steps:
                    count, update = collect_and_update(collector, match, 1, number)
                    done += count
                    for key, value in update.items():
                        metrics.setdefault(key, []).append(float(value))
                taken += done
            finally:
                collector.close()
        return taken

    def _vs_uniform(self, learner_id: str, seeds: tuple[int, ...]) -> dict[str, Any]:
        """The learner's greedy win rate and mean return against uniform play, half the episodes in each seat
        (symmetric games: also the win rate in each seat)."""
        side = self.learner_side[learner_id]
        greedy = self.greedy_policy(learner_id)
        half = max(1, self.config.uniform_eval_episodes // 2)
        wins, returns, by_seat = [], [], []
        if self.config.sides is None:
            uniform = self.game.uniform_policy(side)
            for seat, seed in zip((0, 1), seeds, strict=True):
                table = (greedy, uniform) if seat == 0 else (uniform, greedy)
                played = self.game.play(*table, half, seed)
                won = played[:, seat] > played[:, 1 - seat]
                wins.extend(won)
                returns.extend(played[:, seat])
                by_seat.append(float(np.mean(won)))
        else:
            seat = self.game.sides.index(side)
            uniform = self.game.uniform_policy(self.game.sides[1 - seat])
            table = (greedy, uniform) if seat == 0 else (uniform, greedy)
            played = self.game.play(*table, 2 * half, seeds[0])
            wins.extend(played[:, seat] > played[:, 1 - seat])
            returns.extend(played[:, seat])
        result = {"win_rate_vs_uniform": float(np.mean(wins)), "return_vs_uniform": float(np.mean(returns))}
        if by_seat:
            result["win_rate_vs_uniform_by_seat"] = by_seat  # [as player 0, as player 1]
        return result


class LocalLearners:
    """The learner pool of a league whose learners all train in this process, one after another."""

    def __init__(self, config: SelfPlayConfig) -> None:
        """One `LeagueWorker` with every learner of `config`."""
        self.worker = LeagueWorker(config, [s.id for s in config.learners])

    @property
    def learners(self) -> dict[str, Any]:
        """The learner objects, by id."""
        return self.worker.learners

    def states(self) -> dict[str, dict[str, Any]]:
        """Every learner's state dict."""
        return {lid: self.worker.state(lid) for lid in self.worker.learners}

    def load(self, states: Mapping[str, Mapping[str, Any]], resets: Mapping[str, int]) -> None:
        """Set every learner to its saved state (`LeagueWorker.load`)."""
        for lid, state in states.items():
            self.worker.load(lid, state, int(resets.get(lid, 0)))

    def train_round(self, plans: Mapping[str, RoundPlan]) -> dict[str, RoundResult]:
        """Every plan, in order."""
        return {lid: self.worker.train_round(plan) for lid, plan in plans.items()}

    def reset(self, learner_id: str, generation: int) -> dict[str, Any]:
        """Re-initialise a learner (`LeagueWorker.reset`)."""
        return self.worker.reset(learner_id, generation)

    def knows(self, member_id: str) -> bool:
        """Whether the worker has built this member's policy (it needs no tensors for it again)."""
        return self.worker.knows(member_id)

    def play(self, jobs: list[MatchJob]) -> list[np.ndarray]:
        """Every match, in order."""
        return [self.worker.play(job) for job in jobs]

    def close(self) -> None:
        """Nothing to release."""
