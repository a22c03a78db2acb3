"""Self-play leagues of RL learners: latest / fictitious / prioritised self-play and AlphaStar roles (seed A13.262).

Where PSRO (`league.loop`) adds exact best responses to a population, a self-play league trains
RL learners (any learner of `marl.learners.registry`, e.g. PPO) against opponents that
`league.matchmaking.Matchmaker` draws from a growing population of frozen snapshots, as in
AlphaStar (Vinyals et al. 2019): main agents, main exploiters and league exploiters, with their
snapshot and reset rules, or plain latest / fictitious / prioritised fictitious self-play.

One round, for every learner in turn:

1. the matchmaker draws its opponent (a member) from the learner's role, using win rates read
   off the payoff table (`WinRates.from_payoffs`);
2. the learner trains for ``steps_per_round`` env steps against that frozen opponent, half of
   them in each seat (symmetric games: one learner plays both seats), through a
   `marl.collector.VectorCollector` exactly as `marl train` trains against fixed opponents
   (with ``matches_per_round: K`` the round's steps are split into K segments, each against a
   fresh draw of step 1);
3. if the role's snapshot rule fires, the learner's greedy policy is frozen into a new member
   (its learner state saved once, ``members/<id>.pt``), the payoff table gains the new member's
   row and column — *sampled*: ``eval_episodes`` episodes per new pair, split over both seat
   orders — and the role's reset rule may re-initialise the learner.

After every round the whole league — learners (weights, optimisers, buffers, RNGs), the
matchmaker's state, the population, the payoff table, the league RNG and the history — is written
atomically as one checkpoint (``league.pt``, `marl.checkpoint`, loaded with
``weights_only=True``), so a killed run resumes from its last round. Each history row records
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
learner leaves open, on boards as varied as uniform play makes them (`AnchorSpec`).

Per-learner algorithms. Every learner is built from ``selfplay.learner`` / ``selfplay.learner_config``
unless its entry of ``selfplay.learners`` names its own ``learner`` / ``learner_config`` (a learner
that names another algorithm but no config gets that algorithm's defaults). Besides the per-agent
learners of `marl.learners.registry`, a learner may be ``alphazero`` (seed A13.217,
`marl.learners.alphazero`), a search learner of symmetric two-player OpenSpiel games:

- Training. AlphaZero learns by self-play with PUCT search, so it spends its ``steps_per_round``
  on its own `AlphaZero.train_step`s (self-play moves, both sides its best network). The
  matchmaker still draws its opponent every round (recorded in the history, advancing the
  matchmaker's state as for any learner), but that opponent is not used for its training: it
  meets the population only in its payoff entries, its vs-uniform evaluation and its snapshot rule
  (which reads the payoff table like every learner's). A per-agent learner that draws a search
  member as its opponent trains against that member's policy head (the collector hands policies
  observations, not states; `_head_for_player`).
- Members. A snapshot freezes its best network (``members/<id>.pt`` holds only those weights);
  the member plays with greedy search (``eval_simulations``) from the game state. The trainer
  itself — both networks, Adam's state, the replay and its counters, from which AlphaZero derives
  every random choice — is part of ``league.pt``, so a resumed league continues exactly.
- Matches. A game with a search member on either side is played on the registry env itself
  (`_play_with_search`): a search policy acts with ``act_state`` on the env's pyspiel state, any
  other policy on the observation and action mask the env gives its player, which is exactly what
  it trained on (`marl.play.split_observation`, as in `marl.play.play_episodes`). Matches without
  a search member use the vectorised collector as before.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

from games.io import json_safe
from league.errors import LeagueConfigError, LeagueError, LeagueStateError
from league.matchmaking import (
    FICTITIOUS_SELF_PLAY,
    PRIORITIZED_FICTITIOUS_SELF_PLAY,
    FictitiousSelfPlay,
    LatestSelfPlay,
    LeagueExploiter,
    MainAgent,
    MainExploiter,
    Matchmaker,
    PrioritizedFictitiousSelfPlay,
    SnapshotRule,
    WinRates,
    snapshot_info,
)
from league.matchmaking import Learner as LeagueLearner
from league.payoffs import PayoffTable
from league.population import Member, Population

STATE_FILE = "league.pt"
CONFIG_FILE = "config.yaml"
_KIND = "marl-selfplay-league"
_SEGMENT_BITS = 32
# Learners that are joint trainers of marl.ctde.registry playing their own games with search (A13.217).
SEARCH_LEARNERS = ("alphazero",)


@runtime_checkable
class SearchPolicy(Protocol):
    """A policy that decides from the game state itself (`marl.learners.alphazero.AlphaZeroPolicy`)."""

    def act_state(self, state: Any, rng: np.random.Generator) -> int:
        """The action a search from `state` (a pyspiel state) chooses."""
        ...


@dataclass
class LearnerSpec:
    """One learning agent of the league: its id, its role, (team games) the side it plays, its own algorithm.

    `learner` / `learner_config` replace the league's ``selfplay.learner`` / ``selfplay.learner_config``
    for this learner (None: the league's; a learner that names another algorithm than the league's
    but no `learner_config` gets that algorithm's defaults). ``learner: alphazero`` makes it a
    search learner (module docstring).
    """

    id: str
    role: str = "self_play"
    side: str | None = None
    learner: str | None = None
    learner_config: dict[str, Any] | None = None


@dataclass
class SnapshotSpec:
    """When a learner is frozen into the league (league.matchmaking.SnapshotRule; steps are the learner's env steps)."""

    win_rate_threshold: float = 0.7
    min_steps: int = field(default=0, metadata={"min": 0})
    step_budget: int = field(default=100_000, metadata={"min": 1})


ANCHOR_POLICIES = ("winning_random", "uniform")


@dataclass
class AnchorSpec:
    """A fixed opponent that joins the league at the start and that main agents play `share` of their matches against.

    ``winning_random``: uniform over the legal moves, except that it plays an immediate win when it
    has one (`games.tactics`; connect four). Against it a learner loses at once wherever it leaves a
    threat open, in positions as varied as uniform play makes them, which self-play members that
    settle on one plan never show it. ``uniform``: uniform play, as the generation-0 member.
    Not part of AlphaStar's league (its members are all learned); measured on connect four in
    ``configs/league/connect_four_alphastar.yaml``.
    """

    policy: str = "winning_random"
    share: float = 0.25


@dataclass
class SelfPlayConfig:
    """A self-play league: game, learner, roles, how long, how it is measured."""

    game: str
    learner: str = "ppo"
    learner_config: dict[str, Any] = field(default_factory=dict)
    learners: list[LearnerSpec] = field(default_factory=lambda: [LearnerSpec("main")])
    sides: dict[str, list[str]] | None = None  # team games: side -> agent ids (None: a symmetric two-player game)
    # A round's training steps are split into this many equal segments, each against an opponent
    # the matchmaker draws afresh (1: one opponent per round). AlphaStar samples per game; more
    # segments bring a round's opponents closer to the role's mixture.
    matches_per_round: int = field(default=1, metadata={"min": 1})
    # Symmetric games: append the seat's one-hot id to the observation of the learner that plays
    # both seats (team sides always append it when a side has several agents).
    agent_id: bool = False
    # Symmetric games: [start_a, start_b, length] -- for the player in seat 1, observation features
    # [start_a, start_a + length) and [start_b, start_b + length) trade places, so a learner that
    # plays both seats sees every board from the mover's side (connect four: [0, 42, 42] exchanges
    # the two players' piece planes). Applied wherever the league feeds a seat-1 policy or stores a
    # seat-1 transition (`_seat_policy`, `_renumbered`); None: observations as the game gives them.
    perspective_swap: list[int] | None = None
    # A fixed opponent for main agents (AnchorSpec); None: every opponent is a learner's snapshot or
    # the generation-0 uniform member.
    anchor: AnchorSpec | None = None
    rounds: int = field(default=10, metadata={"min": 1})
    steps_per_round: int = field(default=20_000, metadata={"min": 2})
    num_envs: int = field(default=8, metadata={"min": 1})
    snapshot: SnapshotSpec = field(default_factory=SnapshotSpec)
    eval_episodes: int = field(default=40, metadata={"min": 2})  # per new payoff entry (both seat orders)
    uniform_eval_episodes: int = field(default=100, metadata={"min": 0})  # per learner per round, vs uniform
    seed: int = field(default=0, metadata={"min": 0})
    out: str | None = None


@dataclass
class SelfPlayFile:
    """The root of a self-play league config file."""

    selfplay: SelfPlayConfig


def is_selfplay_config(data: Any) -> bool:
    """Whether a loaded YAML document is a self-play league config (it has a ``selfplay:`` section)."""
    return isinstance(data, Mapping) and "selfplay" in data


def learner_choice(config: SelfPlayConfig, spec: LearnerSpec) -> tuple[str, dict[str, Any]]:
    """The algorithm and config overrides of one league learner: its own where given, else the league's."""
    name = spec.learner if spec.learner is not None else config.learner
    if spec.learner_config is not None:
        return name, dict(spec.learner_config)
    return name, dict(config.learner_config) if name == config.learner else {}


def _check_learner(name: str, overrides: dict[str, Any], key_path: str) -> None:
    """Validate an algorithm name and its overrides (per-agent learner or search learner); ConfigError names the key."""
    import difflib

    from marl.schema import from_dict
    from marl.errors import ConfigError
    from marl.learners.registry import learner_config, learner_names

    if name in SEARCH_LEARNERS:
        from marl.learners.alphazero import AlphaZeroConfig

        from_dict(AlphaZeroConfig, overrides, f"{key_path}.learner_config")
        return
    choices = [*learner_names(), *SEARCH_LEARNERS]
    if name not in choices:
        close = difflib.get_close_matches(name, choices, n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"{key_path}.learner: unknown learner {name!r} (choose from {', '.join(choices)}){hint}")
    learner_config(name, overrides, key_path)


def config_from_dict(data: Any) -> SelfPlayConfig:
    """A validated SelfPlayConfig (errors name the key path, as LeagueConfigError)."""
    from marl.schema import from_dict
    from marl.errors import ConfigError

    try:
        config = from_dict(SelfPlayFile, data, "").selfplay
        _check_learner(config.learner, config.learner_config, "selfplay")
        for index, spec in enumerate(config.learners):
            if spec.learner is not None or spec.learner_config is not None:
                _check_learner(*learner_choice(config, spec), f"selfplay.learners[{index}]")
    except ConfigError as error:
        raise LeagueConfigError(str(error)) from None
    ids = [spec.id for spec in config.learners]
    if not ids or len(set(ids)) != len(ids):
        raise LeagueConfigError(f"selfplay.learners: need at least one learner and distinct ids, got {ids}")
    for index, spec in enumerate(config.learners):
        LeagueLearner(spec.id, spec.role)  # checks the role
        where = f"selfplay.learners[{index}]"
        name, _ = learner_choice(config, spec)
        if name in SEARCH_LEARNERS and config.sides is not None:
            key = f"{where}.learner" if spec.learner is not None else "selfplay.learner"
            raise LeagueConfigError(f"{key}: {name} plays both seats of a symmetric two-player game; "
                                    "a team league (selfplay.sides) cannot train it")
        if config.sides is None and spec.side is not None:
            raise LeagueConfigError(f"{where}.side: only team games (selfplay.sides) have sides")
        if config.sides is not None:
            if spec.side not in config.sides:
                raise LeagueConfigError(f"{where}.side: expected one of {sorted(config.sides)}, got {spec.side!r}")
            if spec.role not in (FICTITIOUS_SELF_PLAY, PRIORITIZED_FICTITIOUS_SELF_PLAY):
                raise LeagueConfigError(
                    f"{where}.role: team games draw opponents from the other side's population; use "
                    f"{FICTITIOUS_SELF_PLAY} or {PRIORITIZED_FICTITIOUS_SELF_PLAY}, not {spec.role!r}"
                )
    if config.sides is not None and len(config.sides) != 2:
        raise LeagueConfigError(f"selfplay.sides: a team league has exactly two sides, got {sorted(config.sides)}")
    if config.anchor is not None:
        _check_anchor(config)
    SnapshotRule(**dataclasses.asdict(config.snapshot)).validate("selfplay.snapshot")
    return config


def _check_anchor(config: SelfPlayConfig) -> None:
    from games import parse_id
    from games.errors import GameError
    from games.tactics import winning_moves

    anchor = config.anchor
    if anchor.policy not in ANCHOR_POLICIES:
        raise LeagueConfigError(f"selfplay.anchor.policy: expected one of {ANCHOR_POLICIES}, got {anchor.policy!r}")
    if not 0.0 < anchor.share < 1.0:
        raise LeagueConfigError(f"selfplay.anchor.share: must lie strictly between 0 and 1, got {anchor.share}")
    if config.sides is not None:
        raise LeagueConfigError("selfplay.anchor: only symmetric two-player leagues (no selfplay.sides) take an anchor")
    if not any(spec.role == "main_agent" for spec in config.learners):
        raise LeagueConfigError("selfplay.anchor: only main agents play the anchor, and selfplay.learners has no main_agent")
    if anchor.policy == "winning_random":
        try:
            winning_moves(parse_id(config.game)[0])
        except GameError as error:
            raise LeagueConfigError(f"selfplay.anchor.policy: winning_random reads immediate wins from the board; {error}") from None


class WinningRandomPolicy:
    """Uniform over the legal moves, or over the immediately winning ones when there are any (`AnchorSpec`)."""

    def __init__(self, num_actions: int, winning: Callable[[np.ndarray], np.ndarray]) -> None:
        self.num_actions, self.winning = int(num_actions), winning

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """`[B, A]`: uniform over the winning legal moves where one exists, else over the legal moves."""
        obs = np.asarray(obs)
        legal = np.ones((len(obs), self.num_actions), bool) if legal_mask is None else np.asarray(legal_mask, bool)
        wins = self.winning(obs) & legal
        chosen = np.where(wins.any(axis=1, keepdims=True), wins, legal)
        return chosen / chosen.sum(axis=1, keepdims=True)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """One action per row, drawn from `action_probabilities`."""
        cumulative = self.action_probabilities(obs, legal_mask).cumsum(axis=1)
        # Scaled by the row's total, the draw lies below the last entry, so the first entry above it
        # always has positive probability (a rounding shortfall of the sum cannot pick column 0).
        draw = rng.random((len(cumulative), 1)) * cumulative[:, -1:]
        return (cumulative > draw).argmax(axis=1)


def dump_config(config: SelfPlayConfig) -> str:
    """The resolved config as YAML text."""
    import yaml

    from marl.schema import to_dict

    data = to_dict(config)
    # Unset per-learner overrides are left out, so a league without them stores its config as before.
    data["learners"] = [{k: v for k, v in spec.items() if not (k in ("learner", "learner_config") and v is None)}
                        for spec in data["learners"]]
    if data.get("anchor") is None:
        data.pop("anchor", None)
    return yaml.safe_dump({"selfplay": data}, sort_keys=False)


def _strategy(role: str, rule: SnapshotRule, anchor_share: float = 0.0) -> Any:
    """The matchmaking strategy of a role with this league's snapshot rule (team games: pool "league");
    main agents give `anchor_share` of their matches to the anchor members."""
    return {
        "main_agent": lambda: MainAgent(snapshot=rule, anchor_share=anchor_share),
        "main_exploiter": lambda: MainExploiter(snapshot=rule),
        "league_exploiter": lambda: LeagueExploiter(snapshot=rule),
        "self_play": lambda: LatestSelfPlay(snapshot=rule),
        FICTITIOUS_SELF_PLAY: lambda: FictitiousSelfPlay(pool="league", snapshot=rule),
        PRIORITIZED_FICTITIOUS_SELF_PLAY: lambda: PrioritizedFictitiousSelfPlay(pool="league", snapshot=rule),
    }[role]()


class SelfPlayLeague:
    """A resumable self-play league of RL learners (see the module docstring)."""

    def __init__(self, config: SelfPlayConfig, out: str | Path | None) -> None:
        import games
        from games.errors import GameError

        self.config = config
        self.out = Path(out) if out is not None else None
        try:
            bare, query = games.parse_id(config.game)
            self.game_id, self.game_options = bare, dict(query)
            probe = games.make(bare, **self.game_options)
        except GameError as error:
            raise LeagueConfigError(f"selfplay.game: {error}") from None
        self.game_kind = games.spec(bare).kind
        self.agents = list(probe.possible_agents)
        self.observation_spaces = {a: probe.observation_space(a) for a in self.agents}
        self.action_spaces = {a: probe.action_space(a) for a in self.agents}
        probe.close()
        if config.sides is None:
            if len(self.agents) != 2:
                raise LeagueConfigError(f"selfplay.game: a symmetric league needs a two-player game; "
                                        f"{config.game} has {len(self.agents)} agents (give selfplay.sides)")
            for spaces in (self.observation_spaces, self.action_spaces):
                if spaces[self.agents[0]] != spaces[self.agents[1]]:
                    raise LeagueConfigError(f"selfplay.game: the two seats of {config.game} have different spaces; "
                                            "give selfplay.sides to train one learner per seat")
            self.side_agents = {"both": list(self.agents)}
        else:
            if config.perspective_swap is not None:
                raise LeagueConfigError("selfplay.perspective_swap: only symmetric two-player leagues (no selfplay.sides) "
                                        "have a seat-1 perspective to swap")
            listed = [a for agents in config.sides.values() for a in agents]
            if sorted(listed) != sorted(self.agents):
                raise LeagueConfigError(f"selfplay.sides: must split the agents {self.agents} into two sides, got {config.sides}")
            self.side_agents = {side: list(agents) for side, agents in config.sides.items()}
        self.sides = list(self.side_agents)
        self._side_spaces: dict[str, tuple[Any, Any, bool]] = {}  # `_side_space`, filled on first use
        if config.perspective_swap is not None:
            _check_perspective_swap(config.perspective_swap, self.observation_spaces[self.agents[0]])
        # Seat s of the payoff table is side s (symmetric: both seats are the one population "both").
        self.seat_population = [0, 0] if config.sides is None else [0, 1]
        self.populations = [Population(i, (i,) if config.sides else (0, 1)) for i in range(len(self.sides))]
        self.payoffs = PayoffTable(2, (0, 0))
        self.rng = np.random.default_rng(config.seed)
        rule = SnapshotRule(**dataclasses.asdict(config.snapshot))
        # Every learner starts from its population's generation-0 member (uniform play), so a role
        # that plays "the latest main agent" has an opponent before the first snapshot.
        specs = [LeagueLearner(s.id, s.role, initial_member=self._initial_member_id(s.side)) for s in config.learners]
        self.matchmaker = Matchmaker(specs, np.random.default_rng([config.seed, 1]),
                                     {s.id: _strategy(s.role, rule, config.anchor.share if config.anchor else 0.0)
                                      for s in config.learners})
        self.learner_side = {s.id: (s.side if s.side is not None else "both") for s in config.learners}
        self.algorithms = {s.id: learner_choice(config, s) for s in config.learners}
        self.learners = {s.id: self._new_learner(s.id, 0) for s in config.learners}
        self.learner_steps = {s.id: 0 for s in config.learners}
        self.resets = {s.id: 0 for s in config.learners}
        self.segments = 0
        self.round = 0
        self.history: list[dict[str, Any]] = []
        self.elapsed_before = 0.0
        self._session_start = time.perf_counter()
        self._policy_cache: dict[str, Any] = {}

    def _initial_member_id(self, side: str | None) -> str:
        population = 0 if side is None else list(self.config.sides or {}).index(side)
        return Population(population, (population,)).next_id()  # the id the generation-0 member gets

    # --- learners and policies ----------------------------------------------------------------------

    def _side_space(self, side: str) -> tuple[Any, Any, bool]:
        """(observation space, action space, append agent id) of a side's shared learner.

        Computed once per side: every batch of transitions asks for it, and comparing the agents'
        Box spaces element-wise each time took 3.4 s of a 22 s connect four round under cProfile.
        """
        if side not in self._side_spaces:
            self._side_spaces[side] = self._compute_side_space(side)
        return self._side_spaces[side]

    def _compute_side_space(self, side: str) -> tuple[Any, Any, bool]:
        from marl.train import _flat_obs_space

        agents = self.side_agents[side]
        first = agents[0]
        for agent in agents[1:]:
            if self.observation_spaces[agent] != self.observation_spaces[first] or self.action_spaces[agent] != self.action_spaces[first]:
                raise LeagueConfigError(f"selfplay.sides.{side}: {agent} and {first} have different spaces")
        append = (self.config.sides is not None or self.config.agent_id) and len(agents) > 1
        space = _flat_obs_space(self.observation_spaces[first], len(agents)) if append else self.observation_spaces[first]
        return space, self.action_spaces[first], append

    def is_search(self, learner_id: str) -> bool:
        """Whether the learner is a search learner (AlphaZero: trains on its own games, plays from states)."""
        return self.algorithms[learner_id][0] in SEARCH_LEARNERS

    def _new_learner(self, learner_id: str, generation: int) -> Any:
        from marl.learners.registry import build_learner

        name, overrides = self.algorithms[learner_id]
        seed = int(np.random.SeedSequence([self.config.seed, 7, len(learner_id), generation,
                                           *map(ord, learner_id)]).generate_state(1)[0])
        if name in SEARCH_LEARNERS:
            return self._new_search_learner(learner_id, name, overrides, seed)
        side = self.learner_side[learner_id]
        obs_space, act_space, _ = self._side_space(side)
        return build_learner(name, overrides, obs_space, act_space, seed, "selfplay")

    def _new_search_learner(self, learner_id: str, name: str, overrides: dict[str, Any], seed: int) -> Any:
        """A joint trainer of marl.ctde.registry (AlphaZero) for the league's game, built as `marl train` builds it."""
        import functools

        from marl.core import GameHandle
        from marl.ctde.registry import build_trainer
        from marl.errors import ConfigError
        from marl.train import make_game

        index = [s.id for s in self.config.learners].index(learner_id)
        where = f"selfplay.learners[{index}].learner"
        handle = GameHandle(self.game_id, dict(self.game_options), functools.partial(make_game, self.game_id, self.game_options),
                            tuple(self.agents), dict(self.observation_spaces), dict(self.action_spaces), self.game_kind)
        try:
            return build_trainer(name, overrides, handle, seed, "selfplay")
        except ConfigError as error:  # e.g. not an OpenSpiel game, not two-player zero-sum
            raise LeagueConfigError(f"{where}: {str(error).removeprefix('train.trainer: ')}") from None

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

        from marl.learners.alphazero import AlphaZeroPolicy, PolicyValueNet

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

    def _side_policies(self, side: str, policy: Any) -> dict[str, Any]:
        """A side's policy for each of its agents (id-appended when the side shares parameters)."""
        from marl.independent import AgentIdPolicy

        agents = self.side_agents[side]
        _, _, append = self._side_space(side)
        if not append:
            return {a: policy for a in agents}
        return {a: AgentIdPolicy(policy, i, len(agents)) for i, a in enumerate(agents)}

    def member_policy(self, member: Member) -> Any:
        """The frozen policy of a member (loaded from its file once, then cached)."""
        from marl.checkpoint import load_checkpoint
        from marl.core import UniformRandomPolicy

        cached = self._policy_cache.get(member.id)
        if cached is not None:
            return cached
        side = self.sides[member.population]
        if member.policy == {"uniform": True} or member.policy == {"anchor": "uniform"}:
            policy = UniformRandomPolicy(self.action_spaces[self.side_agents[side][0]])
        elif member.policy == {"anchor": "winning_random"}:
            from games.tactics import winning_moves

            policy = WinningRandomPolicy(self.action_spaces[self.side_agents[side][0]].n, winning_moves(self.game_id))
        else:
            if self.out is None:
                raise LeagueError(f"member {member.id} has no file: the league has no directory")
            tensors, _ = load_checkpoint(self.out / member.policy["file"])
            owner = str(member.info.get("learner"))
            if owner in self.algorithms and self.is_search(owner):
                policy = self._search_member(owner, tensors["network"])
            else:
                learner = self._new_learner(owner, 0)
                learner.load_state_dict(tensors["learner"])
                policy = learner.policy(explore=False)
        self._policy_cache[member.id] = policy
        return policy

    # --- playing ----------------------------------------------------------------------------------

    def _play_table(self, first: Any, second: Any, swap: bool) -> dict[str, Any]:
        """Agent -> policy with `first` in seat 0 and `second` in seat 1 (swapped when `swap`)."""
        a, b = (second, first) if swap else (first, second)
        if self.config.sides is None:
            return {self.agents[0]: self._seat_policy(a, 0), self.agents[1]: self._seat_policy(b, 1)}
        return {**self._side_policies(self.sides[0], a), **self._side_policies(self.sides[1], b)}

    def _seat_policy(self, policy: Any, seat: int) -> Any:
        """`policy` in seat `seat` of a symmetric game: with `agent_id`, it sees the seat's one-hot id;
        with `perspective_swap`, seat 1 sees its observation swapped (`PerspectivePolicy`).

        Search policies choose from the env's state (or their own head's input) and are left alone.
        """
        if isinstance(policy, SearchPolicy):
            return policy
        if self.config.agent_id:
            from marl.independent import AgentIdPolicy

            policy = AgentIdPolicy(policy, seat, len(self.agents))
        if seat == 1 and self.config.perspective_swap is not None:
            policy = PerspectivePolicy(policy, self.config.perspective_swap)
        return policy

    def _collector(self, seed: int) -> Any:
        import functools

        from marl.collector import VectorCollector
        from marl.train import make_game

        return VectorCollector(functools.partial(make_game, self.game_id, self.game_options), self.config.num_envs, seed)

    def _side_return(self, stats: Any, seat: int, swap: bool) -> np.ndarray:
        """Per episode, the mean return of the agents in payoff seat `seat` (the side, or the agent)."""
        if self.config.sides is None:
            agent = self.agents[seat ^ int(swap)]
            return np.asarray(stats.returns[agent], dtype=np.float64)
        agents = self.side_agents[self.sides[seat]]
        return np.mean([np.asarray(stats.returns[a], dtype=np.float64) for a in agents], axis=0)

    def play(self, first: Any, second: Any, episodes: int, seed: int, swap: bool = False) -> np.ndarray:
        """Returns [episodes, 2] of payoff seats 0 and 1 with `first` in seat 0 (`swap`: agents' seats exchanged)."""
        if isinstance(first, SearchPolicy) or isinstance(second, SearchPolicy):
            return self._play_with_search(first, second, episodes, seed, swap)
        collector = self._collector(seed)
        try:
            collector.collect_episodes(self._play_table(first, second, swap), episodes)
            stats = collector.episode_stats()
        finally:
            collector.close()
        return np.stack([self._side_return(stats, 0, swap), self._side_return(stats, 1, swap)], axis=1)

    def _play_with_search(self, first: Any, second: Any, episodes: int, seed: int, swap: bool) -> np.ndarray:
        """`play` with a search policy on a side: whole games on one registry env, one move at a time.

        A search policy (`SearchPolicy`) chooses with ``act_state`` on the env's pyspiel state, so an
        AlphaZero member plays with its search (A13.217), not with its policy head alone; any other
        policy acts on the observation and action mask the env gives its player
        (`marl.play.split_observation`), the inputs it trained on through the collector. Episode k
        resets the env with ``seed + k``; every action draws from one generator seeded with `seed`.
        Returns are summed from ``env.last()`` as in `marl.play.play_episodes`.
        """
        from marl.play import split_observation
        from marl.train import make_game

        table = self._play_table(first, second, swap)
        env = make_game(self.game_id, self.game_options)
        rng = np.random.default_rng(seed)
        out = np.zeros((episodes, 2), dtype=np.float64)
        try:
            if not hasattr(env, "agent_iter") or not hasattr(env, "state"):
                raise LeagueError(f"{self.config.game}: a search member needs a turn-based OpenSpiel env (its state to search from)")
            for episode in range(episodes):
                env.reset(seed=seed + episode)
                totals = {agent: 0.0 for agent in self.agents}
                for agent in env.agent_iter():
                    observation, reward, termination, truncation, info = env.last()
                    totals[agent] += float(reward)
                    if termination or truncation:
                        env.step(None)
                        continue
                    policy = table[agent]
                    if isinstance(policy, SearchPolicy):
                        action = int(policy.act_state(env.state, rng))
                    else:
                        obs, mask = split_observation(observation, info)
                        batch_mask = None if mask is None else np.asarray(mask)[None]
                        action = int(np.asarray(policy.act(np.asarray(obs)[None], batch_mask, rng=rng))[0])
                    env.step(action)
                out[episode] = [totals[self.agents[int(swap)]], totals[self.agents[1 - int(swap)]]]
        finally:
            env.close()
        return out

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

    def _head_for_player(self, policy: Any, player: int) -> Any:
        """A search member as the collector meets it: its network's policy head for OpenSpiel player `player`.

        The vectorised collector hands policies observations, not states, so a learner training
        against a search member meets its policy head alone (its payoff entries and evaluations
        play its search, `_play_with_search`); the head's input includes the player to move.
        """
        if not isinstance(policy, SearchPolicy) or getattr(policy, "player", player) == player:
            return policy
        from marl.learners.alphazero import AlphaZeroPolicy

        return AlphaZeroPolicy(policy.game, policy.net, player, policy.search_config, explore=policy.explore,
                               temperature=policy.temperature)

    def _train(self, learner_id: str, opponent: Any, total_steps: int, metrics: dict[str, list[float]]) -> None:
        """`total_steps` env steps of the learner against `opponent`, half in each seat (symmetric games).

        A search opponent plays with its policy head here (`_head_for_player`). The update metrics
        are appended to `metrics`.
        """
        learner = self.learners[learner_id]
        side = self.learner_side[learner_id]
        seats = [0, 1] if self.config.sides is None else [self.sides.index(side)]
        for seat in seats:
            steps = total_steps // len(seats)
            collector = self._collector(int(self.rng.integers(2**31 - 1)))
            offset = (self.segments + 1) << _SEGMENT_BITS
            self.segments += 1
            try:
                done = 0
                mine = learner.policy(explore=True)
                against = self._head_for_player(opponent, 1 - seat) if self.config.sides is None else opponent
                while done < steps:
                    if self.config.sides is None:
                        table = {self.agents[seat]: self._seat_policy(mine, seat),
                                 self.agents[1 - seat]: self._seat_policy(against, 1 - seat)}
                        trained = [self.agents[seat]]
                    else:
                        other = self.sides[1 - seat]
                        table = {**self._side_policies(side, mine), **self._side_policies(other, opponent)}
                        trained = self.side_agents[side]
                    before = collector.num_env_steps
                    batch = collector.collect(table, 1)
                    done += collector.num_env_steps - before
                    for agent in trained:
                        transitions = batch[agent]
                        if len(transitions):
                            learner.observe(_renumbered(transitions, offset, self, side, agent))
                    update = learner.update()
                    if update:  # the learner changed: act with its new parameters from now on
                        mine = learner.policy(explore=True)
                    for key, value in update.items():
                        metrics.setdefault(key, []).append(float(value))
                self.learner_steps[learner_id] += done
            finally:
                collector.close()

    # --- the loop ---------------------------------------------------------------------------------

    @property
    def finished(self) -> bool:
        """True once every round has run."""
        return self.round >= self.config.rounds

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
        side = self.learner_side[learner_id]
        if self.config.sides is None:
            return self.populations[0]
        return self.populations[1 - self.sides.index(side)]

    def _add_member(self, population: int, role: str, policy: Any, info: dict[str, Any]) -> Member:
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

    def _initialize(self) -> None:
        for population in range(len(self.populations)):
            self._add_member(population, "initial", {"uniform": True}, {"initial_policy": "uniform"})
        if self.config.anchor is not None:  # symmetric leagues only (config_from_dict): one population
            policy = self.config.anchor.policy
            self._add_member(0, "anchor", {"anchor": policy}, {"anchor": policy})
        self._save()

    def step(self) -> dict[str, Any]:
        """One round: every learner trains against its matched opponent; due snapshots join; state saved."""
        if self.finished:
            raise LeagueError("the self-play league has run all its rounds")
        self.round += 1
        entry: dict[str, Any] = {"round": self.round, "learners": {}}
        for spec in self.config.learners:
            learner_id = spec.id
            candidates = self._candidates(learner_id)
            rates = self._win_rates()
            segments = 1 if self.is_search(learner_id) else self.config.matches_per_round
            matches = [self.matchmaker.next_matches(candidates, rates, [learner_id])[0] for _ in range(segments)]
            match = matches[0]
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
            record = {"opponent": match.opponent, "branch": match.branch, "steps": self.learner_steps[learner_id],
                      "metrics": metrics}
            if segments > 1:
                record["opponents"] = [m.opponent for m in matches]
                record["branches"] = [m.branch for m in matches]
            if self.config.uniform_eval_episodes > 0:
                record.update(self._vs_uniform(learner_id))
            due = self.matchmaker.should_snapshot(learner_id, candidates, self._win_rates(), self.learner_steps)
            if due or self.round == self.config.rounds:
                member = self._snapshot(learner_id)
                record["snapshot"] = member.id
                if self.matchmaker.record_snapshot(learner_id, self.learner_steps[learner_id]):
                    self.resets[learner_id] += 1
                    self.learners[learner_id] = self._new_learner(learner_id, self.resets[learner_id])
                    record["reset"] = True
            entry["learners"][learner_id] = record
        entry["elo"] = self._elo()
        entry["population_sizes"] = [len(p) for p in self.populations]
        entry["wall_time"] = self.wall_time
        self.history.append(entry)
        self._save()
        return entry

    def _vs_uniform(self, learner_id: str) -> dict[str, Any]:
        """The learner's greedy win rate and mean return against uniform play, half the episodes in each seat
        (symmetric games: also the win rate in each seat)."""
        from marl.core import UniformRandomPolicy

        side = self.learner_side[learner_id]
        greedy = self.greedy_policy(learner_id)
        half = max(1, self.config.uniform_eval_episodes // 2)
        wins, returns, by_seat = [], [], []
        if self.config.sides is None:
            uniform = UniformRandomPolicy(self.action_spaces[self.agents[0]])
            for seat in (0, 1):
                table = (greedy, uniform) if seat == 0 else (uniform, greedy)
                played = self.play(*table, half, int(self.rng.integers(2**31 - 1)))
                won = played[:, seat] > played[:, 1 - seat]
                wins.extend(won)
                returns.extend(played[:, seat])
                by_seat.append(float(np.mean(won)))
        else:
            seat = self.sides.index(side)
            other = self.sides[1 - seat]
            uniform = UniformRandomPolicy(self.action_spaces[self.side_agents[other][0]])
            table = (greedy, uniform) if seat == 0 else (uniform, greedy)
            played = self.play(*table, 2 * half, int(self.rng.integers(2**31 - 1)))
            wins.extend(played[:, seat] > played[:, 1 - seat])
            returns.extend(played[:, seat])
        result = {"win_rate_vs_uniform": float(np.mean(wins)), "return_vs_uniform": float(np.mean(returns))}
        if by_seat:
            result["win_rate_vs_uniform_by_seat"] = by_seat  # [as player 0, as player 1]
        return result

    def _snapshot(self, learner_id: str) -> Member:
        from marl.checkpoint import save_checkpoint

        side = self.learner_side[learner_id]
        population = 0 if self.config.sides is None else self.sides.index(side)
        pop = self.populations[population]
        member_id = pop.next_id()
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
        info = {**snapshot_info(LeagueLearner(spec.id, spec.role)), "steps": self.learner_steps[learner_id]}
        if self.out is None:  # in-memory leagues keep the frozen policy object itself
            self._policy_cache[member_id] = self.greedy_policy(learner_id)
        return self._add_member(population, spec.role, {"file": relative}, info)

    def _elo(self) -> dict[str, float] | None:
        from league.elo import member_elo

        elo = member_elo(self.payoffs, self.populations, self.seat_population)
        return None if elo is None else dict(zip(elo["names"], elo["ratings"]))

    def run(self, callback: Callable[["SelfPlayLeague", dict[str, Any]], None] | None = None) -> "SelfPlayLeague":
        """Run the remaining rounds; `callback(league, entry)` after each."""
        while not self.finished:
            entry = self.step()
            if callback is not None:
                callback(self, entry)
        return self

    @property
    def wall_time(self) -> float:
        """Seconds this league has run, over all its sessions."""
        return self.elapsed_before + (time.perf_counter() - self._session_start)

    # --- saving -------------------------------------------------------------------------------------

    def _save(self) -> None:
        if self.out is None:
            return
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
                             "members": [{**m.metadata(), "policy": m.policy} for m in p]} for p in self.populations],
            "history": self.history,
            "elapsed": self.wall_time,
        }
        save_checkpoint(self.out / STATE_FILE, tensors, meta)

    @classmethod
    def create(cls, config: SelfPlayConfig, out: str | Path) -> "SelfPlayLeague":
        """A new league in `out` (which must not hold a league yet), with its generation-0 members."""
        from games.io import atomic_write_text

        out = Path(out)
        if (out / STATE_FILE).exists() or (out / "state.json").exists():
            raise LeagueConfigError(f"{out} already holds a league; resume it with `marl league resume {out}`")
        league = cls(config, out)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / CONFIG_FILE, dump_config(config))
        league._initialize()
        return league

    @classmethod
    def load(cls, out: str | Path) -> "SelfPlayLeague":
        """The league saved in `out` (its last completed round)."""
        from marl.checkpoint import load_checkpoint
        from marl.schema import load_yaml_text
        from marl.errors import CheckpointError

        out = Path(out)
        try:
            tensors, meta = load_checkpoint(out / STATE_FILE)
        except CheckpointError as error:
            raise LeagueStateError(str(error)) from None
        if meta.get("kind") != _KIND:
            raise LeagueStateError(f"{out / STATE_FILE}: not a self-play league state")
        config = config_from_dict(load_yaml_text(meta["config_yaml"], f"{out / STATE_FILE} (config)"))
        league = cls(config, out)
        try:
            league.round = int(meta["round"])
            league.learner_steps = {k: int(v) for k, v in meta["learner_steps"].items()}
            league.resets = {k: int(v) for k, v in meta["resets"].items()}
            for lid, count in league.resets.items():
                if count:
                    league.learners[lid] = league._new_learner(lid, count)
            for lid, state in tensors["learners"].items():
                league.learners[lid].load_state_dict(state)
            league.segments = int(meta["segments"])
            league.rng.bit_generator.state = meta["rng"]
            league.matchmaker.load_state_dict(meta["matchmaker"])
            league.populations = []
            for data in meta["populations"]:
                population = Population(int(data["index"]), tuple(data["seats"]))
                for entry in data["members"]:
                    policy = entry.pop("policy")
                    population.add(Member.from_metadata(entry, policy, str(out / STATE_FILE)))
                league.populations.append(population)
            league.payoffs = PayoffTable.from_arrays(tensors["payoffs"], str(out / STATE_FILE))
            league.history = list(meta["history"])
            league.elapsed_before = float(meta["elapsed"])
        except (KeyError, TypeError, ValueError) as error:
            raise LeagueStateError(f"{out / STATE_FILE}: not a self-play league state ({error})") from None
        return league

    def summary(self) -> dict[str, Any]:
        """JSON-ready: game, rounds, learners' last results, population sizes, Elo."""
        last = self.history[-1] if self.history else {}
        names = list(dict.fromkeys(name for name, _ in self.algorithms.values()))
        return {
            "kind": "selfplay",
            "game": self.config.game,
            "learner": self.config.learner if names == [self.config.learner] else ", ".join(names),
            "algorithms": {lid: name for lid, (name, _) in self.algorithms.items()},
            "roles": {s.id: s.role for s in self.config.learners},
            "round": self.round,
            "rounds": self.config.rounds,
            "status": "finished" if self.finished else "running",
            "learner_steps": dict(self.learner_steps),
            "last": last.get("learners", {}),
            "population_sizes": [len(p) for p in self.populations],
            "elo": last.get("elo"),
            "wall_time": self.wall_time,
            "out": None if self.out is None else str(self.out),
        }


def swap_features(obs: Any, swap: Sequence[int]) -> np.ndarray:
    """A copy of the batch `obs` [batch, ...] with the two ranges of `swap` of its flattened features exchanged."""
    start_a, start_b, length = (int(v) for v in swap)
    obs = np.asarray(obs)
    flat = obs.reshape(len(obs), -1)
    out = flat.copy()
    out[:, start_a:start_a + length] = flat[:, start_b:start_b + length]
    out[:, start_b:start_b + length] = flat[:, start_a:start_a + length]
    return out.reshape(obs.shape)


def _check_perspective_swap(swap: Sequence[int], space: Any) -> None:
    """LeagueConfigError unless `swap` is [start_a, start_b, length]: two disjoint ranges of the observation's features."""
    inner = getattr(space, "spaces", {}).get("observation", space)  # a Dict space: its observation part
    if getattr(inner, "shape", None) is None:
        raise LeagueConfigError(f"selfplay.perspective_swap: needs an array observation, the game's is {space}")
    size = int(np.prod(inner.shape))
    if len(swap) != 3:
        raise LeagueConfigError(f"selfplay.perspective_swap: expected [start_a, start_b, length], got {list(swap)}")
    start_a, start_b, length = swap
    if min(swap) < 0 or length < 1:
        raise LeagueConfigError(f"selfplay.perspective_swap: starts must be >= 0 and the length >= 1, got {list(swap)}")
    if max(start_a, start_b) + length > size:
        raise LeagueConfigError(f"selfplay.perspective_swap: {list(swap)} reaches past the {size} observation features")
    if abs(start_a - start_b) < length:
        raise LeagueConfigError(f"selfplay.perspective_swap: the ranges of {list(swap)} overlap")


class PerspectivePolicy:
    """A policy seen from seat 1 of a symmetric game: swaps the `perspective_swap` feature ranges before acting.

    Outside the agent-id wrapper, so the ranges index the game's own observation features.
    """

    def __init__(self, inner: Any, swap: Sequence[int]) -> None:
        self.inner = inner
        self.swap = tuple(int(v) for v in swap)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """The inner policy's actions on the swapped observations."""
        return self.inner.act(swap_features(obs, self.swap), legal_mask, rng=rng)

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """The inner policy's action probabilities on the swapped observations (discrete inner policies)."""
        probabilities = getattr(self.inner, "action_probabilities", None)
        if probabilities is None:
            raise TypeError(f"{type(self.inner).__name__} gives no action probabilities")
        return probabilities(swap_features(obs, self.swap), legal_mask)


def _renumbered(transitions: Any, offset: int, league: SelfPlayLeague, side: str, agent: str) -> Any:
    """Episode ids made unique across the league's collectors; seat 1's observations swapped under
    `perspective_swap`; agent id appended for a sharing side."""
    from marl.buffers import EPISODE_ID
    from marl.independent import append_agent_ids

    info = dict(transitions.info)
    if EPISODE_ID in info:
        info[EPISODE_ID] = np.asarray(info[EPISODE_ID], dtype=np.int64) + offset
    out = dataclasses.replace(transitions, info=info)
    swap = league.config.perspective_swap
    if swap is not None and agent == league.agents[1]:  # only symmetric leagues accept a swap (__init__)
        out = dataclasses.replace(out, obs=swap_features(out.obs, swap), next_obs=swap_features(out.next_obs, swap))
    _, _, append = league._side_space(side)
    if append:
        agents = league.side_agents[side]
        index = agents.index(agent)
        rows = np.full(len(out), index)
        out = dataclasses.replace(out, obs=append_agent_ids(out.obs, rows, len(agents)),
                                  next_obs=append_agent_ids(out.next_obs, rows, len(agents)))
    return out
