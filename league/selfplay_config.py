"""The config of a self-play league (`league.selfplay`): its dataclasses, their validation, its YAML.

A config file has one root section, ``selfplay:`` (`SelfPlayFile`). `config_from_dict` validates
the loaded data through `marl.schema.from_dict` (unknown keys, wrong types and field bounds, each
error naming its key path) and then checks what field metadata cannot say: the learners' ids and
roles, their algorithms and algorithm configs (`marl.learners.registry`, or AlphaZero's
`AlphaZeroConfig` for a search learner), the team sides and the anchor. Every error is a
one-line `league.errors.LeagueConfigError`. `dump_config` writes the resolved config back as
YAML (a league directory's ``config.yaml`` and the copy inside ``league.pt``).

The checks that need the game itself (its agents and spaces, the perspective swap's feature
ranges: `check_perspective_swap`) run when the league is built (`league.selfplay_play.SelfPlayGame`).
"""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from league.errors import LeagueConfigError
from league.matchmaking import (
    FICTITIOUS_SELF_PLAY,
    LATEST_SELF_PLAY,
    MAIN_AGENT,
    PRIORITIZED_FICTITIOUS_SELF_PLAY,
    WEIGHTINGS,
    Learner,
    SnapshotRule,
)
from marl.config import ExecutorConfig
from marl.errors import ConfigError
from marl.schema import from_dict, to_dict

__all__ = [
    "ANCHOR_POLICIES",
    "SEARCH_LEARNERS",
    "AnchorSpec",
    "LearnerSpec",
    "SelfPlayConfig",
    "SelfPlayFile",
    "SnapshotSpec",
    "check_perspective_swap",
    "config_from_dict",
    "dump_config",
    "learner_choice",
]

# Learners that are joint trainers of marl.ctde.registry playing their own games with search (A13.217).
SEARCH_LEARNERS = ("alphazero",)
ANCHOR_POLICIES = ("winning_random", "uniform")
# Team games draw opponents from the other side's population: only the pool-"league" roles apply.
TEAM_ROLES = (FICTITIOUS_SELF_PLAY, PRIORITIZED_FICTITIOUS_SELF_PLAY)


@dataclass
class LearnerSpec:
    """One learning agent of the league: its id, its role, (team games) the side it plays, its own algorithm.

    `learner` / `learner_config` replace the league's ``selfplay.learner`` / ``selfplay.learner_config``
    for this learner (None: the league's; a learner that names another algorithm than the league's
    but no `learner_config` gets that algorithm's defaults). ``learner: alphazero`` makes it a
    search learner (`league.selfplay`).
    """

    id: str
    role: str = "self_play"
    side: str | None = None
    learner: str | None = None
    learner_config: dict[str, Any] | None = None
    # The PFSP weighting of the roles that draw by win rate (None: the role's default); "thompson"
    # and "ucb" draw opponents as a bandit (league.matchmaking.bandit_weights).
    weighting: str | None = None


@dataclass
class SnapshotSpec:
    """When a learner is frozen into the league (league.matchmaking.SnapshotRule; steps are the learner's env steps)."""

    win_rate_threshold: float = field(default=0.7, metadata={"min": 0.0, "max": 1.0})
    min_steps: int = field(default=0, metadata={"min": 0})
    step_budget: int = field(default=100_000, metadata={"min": 1})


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

    policy: str = field(default="winning_random", metadata={"choices": ANCHOR_POLICIES})
    share: float = field(default=0.25, metadata={"min": 0.0, "max": 1.0, "exclusive_min": True, "exclusive_max": True})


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
    # seat-1 transition (`league.selfplay_play.SelfPlayGame`); None: observations as the game gives them.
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
    # Where the learners train and the matches run: this process, or Ray (`league.selfplay_ray`).
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)


@dataclass
class SelfPlayFile:
    """The root of a self-play league config file."""

    selfplay: SelfPlayConfig


def learner_choice(config: SelfPlayConfig, spec: LearnerSpec) -> tuple[str, dict[str, Any]]:
    """The algorithm and config overrides of one league learner: its own where given, else the league's."""
    name = spec.learner if spec.learner is not None else config.learner
    if spec.learner_config is not None:
        return name, dict(spec.learner_config)
    return name, dict(config.learner_config) if name == config.learner else {}


def _check_learner(name: str, overrides: dict[str, Any], key_path: str) -> None:
    """Validate an algorithm name and its overrides (per-agent learner or search learner); ConfigError names the key."""
    from marl.learners.registry import learner_config, learner_names

    if name in SEARCH_LEARNERS:
        from marl.planning.alphazero import AlphaZeroConfig

        from_dict(AlphaZeroConfig, overrides, f"{key_path}.learner_config")
        return
    choices = [*learner_names(), *SEARCH_LEARNERS]
    if name not in choices:
        close = difflib.get_close_matches(name, choices, n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"{key_path}.learner: unknown learner {name!r} (choose from {', '.join(choices)}){hint}")
    learner_config(name, overrides, key_path)


def config_from_dict(data: Any) -> SelfPlayConfig:
    """A validated SelfPlayConfig from a config file's data (``{"selfplay": {...}}``; errors name the key path)."""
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
        Learner(spec.id, spec.role)  # checks the role
        _check_learner_layout(config, spec, f"selfplay.learners[{index}]")
        _check_weighting(spec, f"selfplay.learners[{index}]")
    if config.sides is not None and len(config.sides) != 2:
        raise LeagueConfigError(f"selfplay.sides: a team league has exactly two sides, got {sorted(config.sides)}")
    if config.anchor is not None:
        _check_anchor(config)
    SnapshotRule(**dataclasses.asdict(config.snapshot)).validate("selfplay.snapshot")
    return config


def _check_weighting(spec: LearnerSpec, where: str) -> None:
    """A weighting is one of PFSP's, on a role that draws opponents by win rate."""
    if spec.weighting is None:
        return
    if spec.weighting not in WEIGHTINGS:
        raise LeagueConfigError(f"{where}.weighting: expected one of {', '.join(WEIGHTINGS)}, got {spec.weighting!r}")
    if spec.role in (LATEST_SELF_PLAY, FICTITIOUS_SELF_PLAY):
        raise LeagueConfigError(f"{where}.weighting: role {spec.role!r} does not draw opponents by win rate")


def _check_learner_layout(config: SelfPlayConfig, spec: LearnerSpec, where: str) -> None:
    """A learner's side and role fit the league's layout (symmetric, or two team sides)."""
    name, _ = learner_choice(config, spec)
    if name in SEARCH_LEARNERS and config.sides is not None:
        key = f"{where}.learner" if spec.learner is not None else "selfplay.learner"
        raise LeagueConfigError(f"{key}: {name} plays both seats of a symmetric two-player game; "
                                "a team league (selfplay.sides) cannot train it")
    if config.sides is None:
        if spec.side is not None:
            raise LeagueConfigError(f"{where}.side: only team games (selfplay.sides) have sides")
        return
    if spec.side not in config.sides:
        raise LeagueConfigError(f"{where}.side: expected one of {sorted(config.sides)}, got {spec.side!r}")
    if spec.role not in TEAM_ROLES:
        raise LeagueConfigError(
            f"{where}.role: team games draw opponents from the other side's population; use "
            f"{FICTITIOUS_SELF_PLAY} or {PRIORITIZED_FICTITIOUS_SELF_PLAY}, not {spec.role!r}"
        )


def _check_anchor(config: SelfPlayConfig) -> None:
    """The anchor fits the league: symmetric, with a main agent, and a game whose immediate wins it can read."""
    from games import parse_id
    from games.errors import GameError
    from games.tactics import winning_moves

    if config.sides is not None:
        raise LeagueConfigError("selfplay.anchor: only symmetric two-player leagues (no selfplay.sides) take an anchor")
    if not any(spec.role == MAIN_AGENT for spec in config.learners):
        raise LeagueConfigError("selfplay.anchor: only main agents play the anchor, and selfplay.learners has no main_agent")
    if config.anchor.policy == "winning_random":
        try:
            winning_moves(parse_id(config.game)[0])
        except GameError as error:
            raise LeagueConfigError(f"selfplay.anchor.policy: winning_random reads immediate wins from the board; {error}") from None


def check_perspective_swap(swap: Sequence[int], space: Any) -> None:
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


def dump_config(config: SelfPlayConfig) -> str:
    """The resolved config as YAML text (``{"selfplay": ...}``; unset per-learner overrides and anchor left out)."""
    import yaml

    data = to_dict(config)
    data["learners"] = [{k: v for k, v in spec.items() if not (k in ("learner", "learner_config") and v is None)}
                        for spec in data["learners"]]
    if data.get("anchor") is None:
        data.pop("anchor", None)
    if config.executor == ExecutorConfig():
        data.pop("executor", None)
    return yaml.safe_dump({"selfplay": data}, sort_keys=False)
