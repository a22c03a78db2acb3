"""Matchmaking of a self-play league: who each learner plays next, and when it is snapshotted.

Self-play (seed A13.262, "Self-play in Antagonistic Games"): the policy pi_k is trained against
itself or against a mixture of its past versions pi_1..pi_{k-1}. This module implements the
opponent choices built on that idea and the league roles of AlphaStar (Vinyals et al. 2019,
"Grandmaster level in StarCraft II using multi-agent reinforcement learning", Methods: "League
composition" and "Prioritized fictitious self-play", and its pseudocode ``multiagent.py``):

- `LatestSelfPlay`: the opponent is the latest snapshot of the learner itself.
- `FictitiousSelfPlay`: uniform over all past snapshots (of the learner, or of the whole league).
- `PrioritizedFictitiousSelfPlay` (PFSP): candidate B is drawn with probability
  f(P[A beats B]) / sum_C f(P[A beats C]), with f_hard(x) = (1 - x)^p (AlphaStar's default,
  p = 2: "squared") and f_var(x) = x(1 - x) (opponents of the learner's own level). The
  weightings ``thompson`` and ``ucb`` make the choice a bandit over opponents instead
  (`bandit_weights`): they weigh how sure each win rate is too, so an opponent met rarely is
  tried again before it is written off.
- `MainAgent`: 35% self-play against the main agents' latest snapshots, 50% PFSP (f_hard)
  against all past players, 15% PFSP against forgotten main players and past main exploiters it
  still loses to; when there are none, that 15% goes to self-play, as in the paper.
- `MainExploiter`: plays a main agent (chosen uniformly); when its win rate against the current
  main agent is below 0.1 it plays PFSP (f_var) over that main agent's snapshots instead, a
  curriculum; it is reset to its initial parameters on every snapshot.
- `LeagueExploiter`: PFSP (f_hard) against the whole league; reset with probability 0.25 on
  snapshot.

Two defaults depart from the paper's pseudocode and are configurable: the main agent's 15%
branch uses f_var (the pseudocode uses "squared"), and the league exploiter uses f_hard (the
pseudocode uses "linear_capped", min(0.5, 1 - x)). The
pseudocode's "remove monotonic suffix" filter on forgotten players and its self-play curriculum
(fall back to PFSP when the win rate against a main agent is below 0.3) are left out.

Win rates. Everything is decided from `league.win_rates.WinRates`: P[row beats column] for
league ids, read off the payoff table (an unplayed pair reads 0.5). A learner that is not a row
of the win rates is represented by its latest snapshot (its frozen past self); a learner with no
snapshot yet wins 0.5 against everyone.

Members and learners. Opponents are `Member`s of the given population(s). A snapshot of learner L
is a member whose ``info["learner"] == L`` (`snapshot_info` gives the info to store); other
members (the initial policy) belong to no learner but count as past players. Matches name the
learner and the opponent member; when a branch means "the current main agent", the opponent is
that agent's latest snapshot and `Match.opponent_learner` names the agent, so a loop can use the
live parameters instead.

Everything is pure and seeded: randomness comes only from the `np.random.Generator` passed in
(`Matchmaker` owns one), and `Matchmaker.state_dict()` is plain JSON data.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from games.io import json_safe
from league.errors import LeagueConfigError, LeagueError, LeagueStateError
from league.population import Member, Population
from league.win_rates import UNPLAYED_WIN_RATE, WinRates

MATCHMAKER_FORMAT = "marl.matchmaker/1"

MAIN_AGENT = "main_agent"
MAIN_EXPLOITER = "main_exploiter"
LEAGUE_EXPLOITER = "league_exploiter"
LATEST_SELF_PLAY = "self_play"
FICTITIOUS_SELF_PLAY = "fictitious_self_play"
PRIORITIZED_FICTITIOUS_SELF_PLAY = "prioritized_fictitious_self_play"
ROLES = (MAIN_AGENT, MAIN_EXPLOITER, LEAGUE_EXPLOITER, LATEST_SELF_PLAY, FICTITIOUS_SELF_PLAY,
         PRIORITIZED_FICTITIOUS_SELF_PLAY)
WEIGHTINGS = ("hard", "variance", "linear", "linear_capped", "thompson", "ucb")
_BANDIT_WEIGHTINGS = ("thompson", "ucb")
_GRID = np.linspace(0.0, 1.0, 2001)  # where Thompson's choice probabilities are integrated


# --- PFSP weightings ---------------------------------------------------------------------------


def bandit_weights(win_rates: Any, counts: Any, weighting: str) -> np.ndarray:
    """Which opponent to play next as a bandit over candidates (seed A13.198, A13.200): play where we may lose.

    Each candidate is an arm whose unknown value is the chance θ of losing to it, seen through
    n episodes with win rate x (n x wins, n (1 − x) losses).

    - ``thompson``: θ ~ Beta(n (1 − x) + 1, n x + 1), the posterior from a uniform prior; the
      probability of each candidate is the probability that its draw is the largest
      (∫ p_k(θ) Π_{j≠k} F_j(θ) dθ, integrated on a grid), so drawing from it is Thompson sampling.
    - ``ucb``: UCB1 on the loss rate, index (1 − x) + √(2 ln(Σn + 1) / n) (+∞ for an unplayed
      candidate); the largest index gets probability 1, shared equally on a tie.
    """
    from scipy.stats import beta as beta_distribution

    x = np.asarray(win_rates, dtype=np.float64).reshape(-1)
    n = np.asarray(counts, dtype=np.float64).reshape(-1)
    if n.shape != x.shape or not np.all(np.isfinite(n)) or np.any(n < 0):
        raise LeagueError(f"{weighting} matchmaking needs an episode count >= 0 per candidate, got {n.tolist()}")
    if weighting == "ucb":
        with np.errstate(divide="ignore"):
            index = np.where(n > 0, (1.0 - x) + np.sqrt(2.0 * math.log(n.sum() + 1.0) / np.maximum(n, 1e-300)), np.inf)
        best = index >= index.max()
        return best / best.sum()
    losses, wins = n * (1.0 - x) + 1.0, n * x + 1.0
    pdf = beta_distribution.pdf(_GRID[None, :], losses[:, None], wins[:, None])
    cdf = beta_distribution.cdf(_GRID[None, :], losses[:, None], wins[:, None])
    others = np.array([np.prod(np.delete(cdf, k, axis=0), axis=0) for k in range(x.size)])
    probs = np.trapezoid(np.nan_to_num(pdf * others), _GRID, axis=1)
    return probs / probs.sum()


def pfsp_weights(win_rates: Any, weighting: str = "hard", p: float = 2.0, counts: Any = None) -> np.ndarray:
    """PFSP probabilities f(x) / sum f(x) over candidates with win rates x (uniform when every f(x) is 0).

    ``hard``: f(x) = (1 - x)^p; ``variance``: f(x) = x (1 - x); ``linear``: 1 - x;
    ``linear_capped``: min(0.5, 1 - x). The uniform fallback (all candidates beaten, or all at
    0 or 1 under f_var) is the AlphaStar pseudocode's. ``thompson`` and ``ucb`` weigh by the
    evidence too and need `counts`, the episodes behind each rate (`bandit_weights`).
    """
    x = np.asarray(win_rates, dtype=np.float64).reshape(-1)
    if x.size == 0:
        raise LeagueError("PFSP needs at least one candidate")
    if not np.all(np.isfinite(x)) or x.min() < 0.0 or x.max() > 1.0:
        raise LeagueError(f"PFSP win rates must lie in [0, 1], got {x.tolist()}")
    if weighting in _BANDIT_WEIGHTINGS:
        if counts is None:
            raise LeagueError(f"PFSP weighting {weighting!r} needs the episode count behind each win rate")
        return bandit_weights(x, counts, weighting)
    if weighting == "hard":
        if not (isinstance(p, (int, float)) and math.isfinite(p) and p > 0):
            raise LeagueError(f"PFSP f_hard exponent p must be positive, got {p!r}")
        weights = (1.0 - x) ** float(p)
    elif weighting == "variance":
        weights = x * (1.0 - x)
    elif weighting == "linear":
        weights = 1.0 - x
    elif weighting == "linear_capped":
        weights = np.minimum(0.5, 1.0 - x)
    else:
        raise LeagueError(f"unknown PFSP weighting {weighting!r}; expected one of {WEIGHTINGS}")
    total = float(weights.sum())
    if total < 1e-10:
        return np.full(x.size, 1.0 / x.size)
    return weights / total


# --- the view a strategy decides from --------------------------------------------------------------


@dataclass
class Learner:
    """A learning (not frozen) agent of the league: its id, role and the member it started from."""

    id: str
    role: str
    initial_member: str | None = None

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise LeagueConfigError(f"learner {self.id!r}: unknown role {self.role!r}; expected one of {ROLES}")


def snapshot_info(learner: Learner) -> dict[str, Any]:
    """The `Member.info` a snapshot of `learner` carries, so that matchmaking knows whose it is."""
    return {"learner": learner.id, "learner_role": learner.role}


@dataclass(frozen=True)
class Match:
    """One match: the learner, the opponent member, and the branch of the role that chose it."""

    learner: str
    opponent: str
    branch: str
    opponent_learner: str | None = None


class MatchContext:
    """The league as matchmaking sees it: candidate members (join order), learners and win rates."""

    def __init__(
        self,
        members: Population | Sequence[Population] | Sequence[Member],
        win_rates: WinRates,
        learners: Mapping[str, Learner] | Sequence[Learner],
    ) -> None:
        if isinstance(members, Population):
            members = list(members)
        else:
            members = [m for item in members for m in (item if isinstance(item, Population) else [item])]
        self.members: list[Member] = members
        self.member_ids = [m.id for m in members]
        self.learners = dict(learners) if isinstance(learners, Mapping) else {l.id: l for l in learners}
        self.win_rates = win_rates
        self._owner = {m.id: (m.info or {}).get("learner") for m in members}
        self.anchor_ids = [m.id for m in members if "anchor" in (m.info or {})]

    def anchors(self) -> list[str]:
        """Ids of the league's fixed anchor members (`league.selfplay` ``selfplay.anchor``), in join order."""
        return list(self.anchor_ids)

    def snapshots_of(self, learner_id: str) -> list[str]:
        """Member ids of the learner's snapshots, oldest first."""
        return [m for m in self.member_ids if self._owner[m] == learner_id]

    def owner(self, member_id: str) -> str | None:
        """The learner a member is a snapshot of (None for the initial policy and other members)."""
        return self._owner.get(member_id)

    def latest_of(self, learner_id: str) -> str | None:
        """The learner's latest snapshot, else the member it started from (if in the league), else None."""
        snaps = self.snapshots_of(learner_id)
        if snaps:
            return snaps[-1]
        initial = self.learners[learner_id].initial_member if learner_id in self.learners else None
        return initial if initial in self._owner else None

    def row(self, learner_id: str) -> str | None:
        """The win-rate row standing for a learner: its own if given, else its latest snapshot's."""
        if learner_id in self.win_rates:
            return learner_id
        snaps = self.snapshots_of(learner_id)
        return snaps[-1] if snaps else None

    def win_rate(self, learner_id: str, member_id: str) -> float:
        """P[learner beats member] (0.5 when unknown)."""
        return self.win_rates.rate(self.row(learner_id), member_id)

    def games(self, learner_id: str, member_id: str) -> float:
        """The episodes behind `win_rate` (0 when unknown)."""
        return self.win_rates.games(self.row(learner_id), member_id)

    def win_rate_vs_learner(self, learner_id: str, other_learner: str) -> float:
        """P[learner beats the current `other_learner`]: against its own row if measured, else its latest snapshot."""
        row = self.row(learner_id)
        live = self.win_rates.known(row, other_learner)
        if live is not None:
            return live
        latest = self.latest_of(other_learner)
        return UNPLAYED_WIN_RATE if latest is None else self.win_rates.rate(row, latest)

    def learners_with_role(self, role: str) -> list[str]:
        """Ids of the learners with `role`, in registration order."""
        return [l.id for l in self.learners.values() if l.role == role]

    def require(self, candidates: list[str], what: str) -> list[str]:
        """`candidates`, or a LeagueError when there are none."""
        if not candidates:
            raise LeagueError(f"no opponent for {what}: the league has no candidate members")
        return candidates


def _draw(distribution: Mapping[str, float], rng: np.random.Generator) -> str:
    keys = list(distribution)
    probs = np.array([distribution[k] for k in keys], dtype=np.float64)
    return keys[int(rng.choice(len(keys), p=probs / probs.sum()))]


def _uniform(ids: Sequence[str]) -> dict[str, float]:
    return {i: 1.0 / len(ids) for i in ids}


def _mix(parts: Sequence[tuple[float, Mapping[str, float]]]) -> dict[str, float]:
    mixed: dict[str, float] = {}
    for weight, distribution in parts:
        for key, prob in distribution.items():
            mixed[key] = mixed.get(key, 0.0) + weight * prob
    return mixed


# --- snapshot rule --------------------------------------------------------------------------------


@dataclass
class SnapshotRule:
    """Snapshot when the learner beats all its opponents at >= `win_rate_threshold`, or after a step budget.

    Steps count from the learner's last snapshot; none is taken before `min_steps` (the paper's
    2e9 frames before the win-rate check, 4e9 as the budget; ours are per-learner env steps).
    """

    win_rate_threshold: float = 0.7
    min_steps: int = 0
    step_budget: int = 1_000_000

    def validate(self, where: str) -> None:
        """LeagueConfigError naming `where` on an out-of-range value."""
        if not 0.0 <= self.win_rate_threshold <= 1.0:
            raise LeagueConfigError(f"{where}.win_rate_threshold: must lie in [0, 1], got {self.win_rate_threshold}")
        if self.min_steps < 0 or self.step_budget < 1 or self.step_budget < self.min_steps:
            raise LeagueConfigError(f"{where}: need 0 <= min_steps <= step_budget and step_budget >= 1, "
                                    f"got {self.min_steps}, {self.step_budget}")

    def decide(self, opponent_win_rates: np.ndarray, steps_since_snapshot: int) -> bool:
        """The rule applied to the win rates against the learner's opponent set."""
        if steps_since_snapshot < self.min_steps:
            return False
        if steps_since_snapshot >= self.step_budget:
            return True
        return bool(len(opponent_win_rates)) and float(np.min(opponent_win_rates)) >= self.win_rate_threshold


# --- simple self-play strategies ------------------------------------------------------------------


class _Strategy:
    """Shared interface: a distribution over opponents, a seeded draw, a snapshot rule and a reset rule."""

    name = "strategy"

    def __init__(self, snapshot: SnapshotRule | None = None) -> None:
        self.snapshot = snapshot or SnapshotRule()
        self.snapshot.validate(self.name)

    def branches(self, learner_id: str, context: MatchContext) -> list[tuple[float, str, dict[str, float], str | None]]:
        """(probability, branch name, opponent distribution, opponent learner) for each branch."""
        raise NotImplementedError

    def opponent_distribution(self, learner_id: str, context: MatchContext) -> dict[str, float]:
        """{member_id: probability} of the learner's next opponent (branches mixed by their weights)."""
        return _mix([(w, d) for w, _, d, _ in self.branches(learner_id, context)])

    def sample_match(self, learner_id: str, context: MatchContext, rng: np.random.Generator) -> Match:
        """Draw a branch, then an opponent from it (one or two draws from `rng`)."""
        branches = self.branches(learner_id, context)
        if len(branches) == 1:
            _, name, distribution, owner = branches[0]
        else:
            weights = np.array([b[0] for b in branches])
            _, name, distribution, owner = branches[int(rng.choice(len(branches), p=weights / weights.sum()))]
        return Match(learner_id, _draw(distribution, rng), name, owner)

    def sample(self, learner_id: str, context: MatchContext, rng: np.random.Generator) -> str:
        """The id of the learner's next opponent member."""
        return self.sample_match(learner_id, context, rng).opponent

    def snapshot_opponents(self, learner_id: str, context: MatchContext) -> list[str]:
        """The members whose win rates the snapshot rule checks (default: all candidates)."""
        return list(self.opponent_distribution(learner_id, context))

    def should_snapshot(self, learner_id: str, context: MatchContext, steps_since_snapshot: int) -> bool:
        """True when the learner should be frozen into the league now."""
        opponents = self.snapshot_opponents(learner_id, context)
        return self.snapshot.decide(context.win_rates.rates(context.row(learner_id), opponents)
                                    if opponents else np.zeros(0), steps_since_snapshot)

    def reset_after_snapshot(self, rng: np.random.Generator) -> bool:
        """Whether the learner goes back to its initial parameters after a snapshot (default: never)."""
        return False


class LatestSelfPlay(_Strategy):
    """Self-play: the opponent is the learner's own latest snapshot (its initial member before the first)."""

    name = LATEST_SELF_PLAY

    def branches(self, learner_id, context):
        latest = context.latest_of(learner_id)
        context.require([latest] if latest else [], f"self-play of {learner_id!r}")
        return [(1.0, "self_play", {latest: 1.0}, learner_id)]


def _pool(learner_id: str, context: MatchContext, pool: str) -> list[str]:
    if pool == "league":
        return list(context.member_ids)
    own = context.snapshots_of(learner_id)
    initial = context.learners[learner_id].initial_member if learner_id in context.learners else None
    if initial in context.member_ids and initial not in own:
        own = [initial] + own
    return own


class FictitiousSelfPlay(_Strategy):
    """Fictitious self-play: uniform over past snapshots (``pool="self"``: its own and its initial member; ``"league"``: all)."""

    name = FICTITIOUS_SELF_PLAY

    def __init__(self, pool: str = "self", snapshot: SnapshotRule | None = None) -> None:
        super().__init__(snapshot)
        if pool not in ("self", "league"):
            raise LeagueConfigError(f"{self.name}.pool: expected 'self' or 'league', got {pool!r}")
        self.pool = pool

    def branches(self, learner_id, context):
        candidates = context.require(_pool(learner_id, context, self.pool), f"FSP of {learner_id!r}")
        return [(1.0, "fsp", _uniform(candidates), None)]


class PrioritizedFictitiousSelfPlay(_Strategy):
    """PFSP: past players weighted by f(win rate), f_hard = (1 - x)^p or f_var = x (1 - x)."""

    name = PRIORITIZED_FICTITIOUS_SELF_PLAY

    def __init__(self, weighting: str = "hard", p: float = 2.0, pool: str = "league",
                 snapshot: SnapshotRule | None = None) -> None:
        super().__init__(snapshot)
        if weighting not in WEIGHTINGS:
            raise LeagueConfigError(f"{self.name}.weighting: expected one of {WEIGHTINGS}, got {weighting!r}")
        if pool not in ("self", "league"):
            raise LeagueConfigError(f"{self.name}.pool: expected 'self' or 'league', got {pool!r}")
        self.weighting, self.p, self.pool = weighting, float(p), pool

    def pfsp(self, learner_id: str, context: MatchContext, candidates: Sequence[str],
             weighting: str | None = None) -> dict[str, float]:
        """PFSP distribution of the learner over `candidates`."""
        rates = np.array([context.win_rate(learner_id, c) for c in candidates])
        counts = np.array([context.games(learner_id, c) for c in candidates])
        probs = pfsp_weights(rates, weighting or self.weighting, self.p, counts)
        return {c: float(q) for c, q in zip(candidates, probs)}

    def branches(self, learner_id, context):
        candidates = context.require(_pool(learner_id, context, self.pool), f"PFSP of {learner_id!r}")
        return [(1.0, "pfsp", self.pfsp(learner_id, context, candidates), None)]


# --- AlphaStar roles -------------------------------------------------------------------------------


class MainAgent(PrioritizedFictitiousSelfPlay):
    """AlphaStar main agent: 35% self-play, 50% PFSP vs all past players, 15% PFSP vs forgotten players/exploiters.

    ``anchor_share`` > 0 (not AlphaStar's; `league.selfplay` ``selfplay.anchor``): that share of its
    matches goes to the league's fixed anchor members (uniform over them) and the three branches
    above keep their proportions in the rest. Without anchor members the share falls back to them.
    """

    name = MAIN_AGENT

    def __init__(
        self,
        self_play: float = 0.35,
        pfsp: float = 0.5,
        verification: float = 0.15,
        weighting: str = "hard",
        verification_weighting: str = "variance",
        p: float = 2.0,
        exploiter_win_rate_below: float = 0.3,
        forgotten_win_rate_below: float = 0.7,
        snapshot: SnapshotRule | None = None,
        anchor_share: float = 0.0,
    ) -> None:
        super().__init__(weighting=weighting, p=p, pool="league", snapshot=snapshot)
        if not 0.0 <= anchor_share < 1.0:
            raise LeagueConfigError(f"{self.name}.anchor_share: must lie in [0, 1), got {anchor_share}")
        self.anchor_share = float(anchor_share)
        shares = (self_play, pfsp, verification)
        if min(shares) < 0 or not math.isclose(sum(shares), 1.0, abs_tol=1e-9):
            raise LeagueConfigError(f"{self.name}: self_play + pfsp + verification must be 1 with no negative "
                                    f"share, got {shares}")
        if verification_weighting not in WEIGHTINGS:
            raise LeagueConfigError(f"{self.name}.verification_weighting: expected one of {WEIGHTINGS}, "
                                    f"got {verification_weighting!r}")
        for key, value in (("exploiter_win_rate_below", exploiter_win_rate_below),
                           ("forgotten_win_rate_below", forgotten_win_rate_below)):
            if not 0.0 <= value <= 1.0:
                raise LeagueConfigError(f"{self.name}.{key}: must lie in [0, 1], got {value}")
        self.self_play_share, self.pfsp_share, self.verification_share = shares
        self.verification_weighting = verification_weighting
        self.exploiter_win_rate_below = exploiter_win_rate_below
        self.forgotten_win_rate_below = forgotten_win_rate_below

    def verification_candidates(self, learner_id: str, context: MatchContext) -> list[str]:
        """Past main exploiters it still loses to and main-agent snapshots (not the latest) it no longer beats."""
        exploiters = set(context.learners_with_role(MAIN_EXPLOITER))
        mains = set(context.learners_with_role(MAIN_AGENT))
        latest = {context.latest_of(m) for m in mains}
        chosen = []
        for member_id in context.member_ids:
            owner, rate = context.owner(member_id), context.win_rate(learner_id, member_id)
            if owner in exploiters and rate < self.exploiter_win_rate_below:
                chosen.append(member_id)
            elif owner in mains and member_id not in latest and rate < self.forgotten_win_rate_below:
                chosen.append(member_id)
        return chosen

    def branches(self, learner_id, context):
        mains = context.learners_with_role(MAIN_AGENT) or [learner_id]
        self_play: dict[str, float] = {}
        for main in mains:
            latest = context.latest_of(main)
            if latest is not None:
                self_play[latest] = self_play.get(latest, 0.0) + 1.0
        total = sum(self_play.values())
        self_play = {k: v / total for k, v in self_play.items()}
        everyone = context.require(list(context.member_ids), f"main agent {learner_id!r}")
        if not self_play:
            # No main agent has a snapshot or initial member: self-play falls back to the league.
            self_play = _uniform(everyone)
        verification = self.verification_candidates(learner_id, context)
        result = [
            (self.self_play_share, "self_play", self_play, None),
            (self.pfsp_share, "pfsp", self.pfsp(learner_id, context, everyone), None),
        ]
        if verification:
            result.append((self.verification_share, "verification",
                           self.pfsp(learner_id, context, verification, self.verification_weighting), None))
        else:
            result[0] = (self.self_play_share + self.verification_share, "self_play", self_play, None)
        anchors = context.anchors()
        if self.anchor_share > 0 and anchors:
            rest = 1.0 - self.anchor_share
            result = [(w * rest, *others) for w, *others in result] + [(self.anchor_share, "anchor", _uniform(anchors), None)]
        return [b for b in result if b[0] > 0]

    def snapshot_opponents(self, learner_id, context):
        return list(context.member_ids)


class MainExploiter(PrioritizedFictitiousSelfPlay):
    """AlphaStar main exploiter: the current main agents, or PFSP (f_var) over their snapshots while it loses badly."""

    name = MAIN_EXPLOITER

    def __init__(self, curriculum_below: float = 0.1, weighting: str = "variance", p: float = 2.0,
                 snapshot: SnapshotRule | None = None) -> None:
        super().__init__(weighting=weighting, p=p, pool="league", snapshot=snapshot)
        if not 0.0 <= curriculum_below <= 1.0:
            raise LeagueConfigError(f"{self.name}.curriculum_below: must lie in [0, 1], got {curriculum_below}")
        self.curriculum_below = curriculum_below

    def branches(self, learner_id, context):
        mains = context.learners_with_role(MAIN_AGENT)
        if not mains:
            raise LeagueError(f"main exploiter {learner_id!r} needs at least one main agent")
        result = []
        for main in mains:
            latest = context.latest_of(main)
            context.require([latest] if latest else [], f"main exploiter {learner_id!r} vs {main!r}")
            if context.win_rate_vs_learner(learner_id, main) >= self.curriculum_below:
                result.append((1.0 / len(mains), "main_agent", {latest: 1.0}, main))
            else:
                snaps = context.snapshots_of(main) or [latest]
                result.append((1.0 / len(mains), "main_agent_snapshots", self.pfsp(learner_id, context, snaps), None))
        return result

    def snapshot_opponents(self, learner_id, context):
        return [m for m in (context.latest_of(x) for x in context.learners_with_role(MAIN_AGENT)) if m]

    def reset_after_snapshot(self, rng: np.random.Generator) -> bool:
        """Always: a main exploiter restarts from the initial (supervised) parameters."""
        return True


class LeagueExploiter(PrioritizedFictitiousSelfPlay):
    """AlphaStar league exploiter: PFSP (f_hard) against the whole league; reset with probability 0.25 on snapshot."""

    name = LEAGUE_EXPLOITER

    def __init__(self, reset_probability: float = 0.25, weighting: str = "hard", p: float = 2.0,
                 snapshot: SnapshotRule | None = None) -> None:
        super().__init__(weighting=weighting, p=p, pool="league", snapshot=snapshot)
        if not 0.0 <= reset_probability <= 1.0:
            raise LeagueConfigError(f"{self.name}.reset_probability: must lie in [0, 1], got {reset_probability}")
        self.reset_probability = reset_probability

    def reset_after_snapshot(self, rng: np.random.Generator) -> bool:
        """With probability `reset_probability` (one uniform draw from `rng`)."""
        return bool(rng.random() < self.reset_probability)


def default_strategy(role: str) -> _Strategy:
    """The strategy with the paper's (and this module's) defaults for a role."""
    return {
        MAIN_AGENT: MainAgent,
        MAIN_EXPLOITER: MainExploiter,
        LEAGUE_EXPLOITER: LeagueExploiter,
        LATEST_SELF_PLAY: LatestSelfPlay,
        FICTITIOUS_SELF_PLAY: FictitiousSelfPlay,
        PRIORITIZED_FICTITIOUS_SELF_PLAY: PrioritizedFictitiousSelfPlay,
    }[role]()


# --- the matchmaker ---------------------------------------------------------------------------------


class Matchmaker:
    """The league's role schedule: next matches per learner, snapshot decisions and resets, all seeded.

    Its state (RNG, each learner's step at its last snapshot and snapshot count) is plain JSON
    data via `state_dict()`; the learners and strategies are configuration, rebuilt by the caller.
    """

    def __init__(
        self,
        learners: Sequence[Learner],
        rng: np.random.Generator | int,
        strategies: Mapping[str, _Strategy] | None = None,
    ) -> None:
        if not learners:
            raise LeagueConfigError("matchmaker: at least one learner is needed")
        self.learners = {}
        for learner in learners:
            if learner.id in self.learners:
                raise LeagueConfigError(f"matchmaker: duplicate learner id {learner.id!r}")
            self.learners[learner.id] = learner
        strategies = dict(strategies or {})
        unknown = set(strategies) - set(self.learners)
        if unknown:
            raise LeagueConfigError(f"matchmaker: strategies for unknown learners {sorted(unknown)}")
        self.strategies = {lid: strategies.get(lid) or default_strategy(l.role) for lid, l in self.learners.items()}
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.last_snapshot_step = {lid: 0 for lid in self.learners}
        self.snapshots = {lid: 0 for lid in self.learners}

    def context(self, population: Any, win_rates: WinRates) -> MatchContext:
        """A MatchContext over `population` (a Population, populations or members) with these learners."""
        return MatchContext(population, win_rates, self.learners)

    def _learner(self, learner_id: str) -> _Strategy:
        if learner_id not in self.strategies:
            raise LeagueError(f"unknown learner {learner_id!r}")
        return self.strategies[learner_id]

    def opponent_distribution(self, learner_id: str, population: Any, win_rates: WinRates) -> dict[str, float]:
        """The learner's current {member_id: probability}."""
        return self._learner(learner_id).opponent_distribution(learner_id, self.context(population, win_rates))

    def next_matches(self, population: Any, win_rates: WinRates, learner_ids: Sequence[str] | None = None,
                     matches_per_learner: int = 1) -> list[Match]:
        """Matches for each learner (registration order unless `learner_ids`), drawn from the matchmaker's RNG."""
        if matches_per_learner < 1:
            raise LeagueError(f"matches_per_learner must be >= 1, got {matches_per_learner}")
        context = self.context(population, win_rates)
        matches = []
        for learner_id in learner_ids if learner_ids is not None else list(self.learners):
            strategy = self._learner(learner_id)
            matches.extend(strategy.sample_match(learner_id, context, self.rng) for _ in range(matches_per_learner))
        return matches

    def should_snapshot(self, learner_id: str, population: Any, win_rates: WinRates, steps: Mapping[str, int]) -> bool:
        """Whether the learner (at total step ``steps[learner_id]``) should be snapshotted now."""
        since = int(steps[learner_id]) - self.last_snapshot_step[learner_id]
        return self._learner(learner_id).should_snapshot(learner_id, self.context(population, win_rates), since)

    def record_snapshot(self, learner_id: str, step: int) -> bool:
        """Note that the learner was snapshotted at `step`; returns whether to reset it (may draw from the RNG)."""
        strategy = self._learner(learner_id)
        self.last_snapshot_step[learner_id] = int(step)
        self.snapshots[learner_id] += 1
        return strategy.reset_after_snapshot(self.rng)

    def state_dict(self) -> dict[str, Any]:
        """JSON-ready state: format, RNG state, learners (for checking), last snapshot steps, snapshot counts."""
        return {
            "format": MATCHMAKER_FORMAT,
            "rng_state": json_safe(self.rng.bit_generator.state),
            "learners": [asdict(l) for l in self.learners.values()],
            "last_snapshot_step": dict(self.last_snapshot_step),
            "snapshots": dict(self.snapshots),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore `state_dict()` output (LeagueStateError if it is malformed or for other learners)."""
        if not isinstance(state, Mapping) or state.get("format") != MATCHMAKER_FORMAT:
            raise LeagueStateError(f"matchmaker state: expected format {MATCHMAKER_FORMAT!r}")
        if state.get("learners") != [asdict(l) for l in self.learners.values()]:
            raise LeagueStateError("matchmaker state: its learners differ from this matchmaker's")
        for key in ("last_snapshot_step", "snapshots"):
            table = state.get(key)
            if (not isinstance(table, Mapping) or set(table) != set(self.learners)
                    or any(not isinstance(v, int) or isinstance(v, bool) or v < 0 for v in table.values())):
                raise LeagueStateError(f"matchmaker state: {key!r} is malformed")
        try:
            rng = np.random.Generator(getattr(np.random, state["rng_state"]["bit_generator"])())
            rng.bit_generator.state = state["rng_state"]
        except (TypeError, ValueError, KeyError, AttributeError) as error:
            raise LeagueStateError(f"matchmaker state: the RNG state is malformed ({error})") from None
        self.rng = rng
        self.last_snapshot_step = dict(state["last_snapshot_step"])
        self.snapshots = dict(state["snapshots"])

