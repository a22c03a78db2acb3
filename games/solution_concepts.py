"""Stackelberg and Pareto solution concepts of normal-form games (seed A13.260).

Seed A13.260 names, beside Nash and correlated equilibrium, "Pareto optimality (for cooperative
teams), Stackelberg equilibrium (leader-follower)", and defines Pareto optimality as "a joint
outcome where no agent can be made better off without making another worse off". This module
computes both on the one-shot Markov game of A13.259 (a `NormalFormGame`):

- `stackelberg`: the strong Stackelberg equilibrium of a two-player game, either player leading,
  by one LP per follower action (Conitzer & Sandholm 2006, "Computing the optimal strategy to
  commit to"), solved by scipy's HiGHS, with the leader's payoffs at the game's Nash equilibria
  beside it for comparison.
- `pareto_optimal_profiles`, `pareto_efficiency`, `pareto_report`: the Pareto-optimal pure
  profiles of an N-player game, and whether given payoff vectors (those of equilibria, say) are
  Pareto efficient against the pure outcomes and against every distribution over joint actions.

The welfare-maximising correlated equilibrium, the third concept A13.260 names, is
`games.nash_lp.correlated_equilibrium`. scipy is imported inside the functions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from games.errors import PayoffError, SolverError
from games.nash import gambit_available, pure_equilibria, solve_nash
from games.nash_base import as_game, clean_distribution, game_label, payoff_scale
from games.nash_lp import is_constant_sum
from games.normal_form import NormalFormGame

# Tolerances are set in units of the payoff range (`payoff_scale`): LP round-off is about 1e-9 of it.
RELATIVE_TOL = 1e-9
# Bimatrix games up to this many joint actions have every extreme Nash equilibrium enumerated
# (Gambit, milliseconds) for the comparison in `stackelberg`; larger ones compare pure equilibria.
NASH_ENUMERATION_CELLS = 100


# --- Stackelberg --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StackelbergResult:
    """A strong Stackelberg equilibrium: the leader's commitment, the follower's reply, and comparisons.

    `commitment` is the leader's mixed strategy, `response` the follower's pure best response to
    it (among its best responses, the one best for the leader: the "strong" tie-break), and
    `follower_best_responses` every follower action within round-off of its best at the
    commitment. `response_values[j]` is the leader's best payoff when the follower is made to
    answer j (None where j is never a best response): the Conitzer-Sandholm LPs, one per j.
    `pure_*` is the best commitment to a pure action. `nash_leader_payoffs` are the leader's
    payoffs at the Nash equilibria found by `nash_method` ("lp": the value of a constant-sum
    game; "enumerate": every extreme equilibrium, which includes the leader's best one; "pure":
    pure equilibria only; "none": not compared).
    """

    leader: int
    follower: int
    players: list[str]
    actions: list[list[str]]
    commitment: np.ndarray
    response: int
    leader_payoff: float
    follower_payoff: float
    follower_best_responses: list[int]
    response_values: list[float | None]
    pure_commitment: int
    pure_response: int
    pure_leader_payoff: float
    nash_method: str
    nash_leader_payoffs: list[float]

    @property
    def commitment_gain(self) -> float | None:
        """Leader's Stackelberg payoff minus its best payoff at a Nash equilibrium found (None if none was)."""
        if not self.nash_leader_payoffs:
            return None
        return self.leader_payoff - max(self.nash_leader_payoffs)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form, as printed by `marl eval stackelberg --json`."""
        leader_actions, follower_actions = self.actions[self.leader], self.actions[self.follower]
        gain = self.commitment_gain
        return {
            "leader": self.leader,
            "follower": self.follower,
            "leader_name": self.players[self.leader],
            "follower_name": self.players[self.follower],
            "commitment": [float(p) for p in self.commitment],
            "commitment_actions": {a: float(p) for a, p in zip(leader_actions, self.commitment) if p > 0},
            "response": self.response,
            "response_action": follower_actions[self.response],
            "leader_payoff": self.leader_payoff,
            "follower_payoff": self.follower_payoff,
            "follower_best_responses": [follower_actions[j] for j in self.follower_best_responses],
            "response_values": {a: v for a, v in zip(follower_actions, self.response_values)},
            "pure_commitment": {
                "action": leader_actions[self.pure_commitment],
                "response": follower_actions[self.pure_response],
                "leader_payoff": self.pure_leader_payoff,
            },
            "nash": {"method": self.nash_method, "leader_payoffs": list(self.nash_leader_payoffs)},
            "commitment_gain": gain,
        }


def _two_player(game: NormalFormGame, what: str) -> None:
    if game.num_players != 2:
        raise SolverError(f"{what} needs a two-player game; game {game_label(game)} has {game.num_players} players")


def _leader_index(leader: Any) -> int:
    if isinstance(leader, bool) or leader not in (0, 1):
        raise SolverError(f"the leader must be player 0 or 1, got {leader!r}")
    return int(leader)


def _commitment_lp(leader_matrix: np.ndarray, follower_matrix: np.ndarray, reply: int) -> tuple[float, np.ndarray] | None:
    """Conitzer & Sandholm's LP for one follower action: max_x x.A[:, j] s.t. j is a best reply to x.

    Rows of both matrices are the leader's actions, columns the follower's. Returns (value, x),
    or None when no leader strategy makes `reply` a best response (the LP is infeasible).
    """
    from scipy.optimize import linprog

    rows, cols = leader_matrix.shape
    others = [k for k in range(cols) if k != reply]
    # x.(B[:, k] - B[:, j]) <= 0 for every other follower action k.
    a_ub = (follower_matrix[:, others] - follower_matrix[:, [reply]]).T if others else None
    b_ub = np.zeros(len(others)) if others else None
    result = linprog(
        -leader_matrix[:, reply],
        A_ub=a_ub,
        b_ub=b_ub,
        A_eq=np.ones((1, rows)),
        b_eq=[1.0],
        bounds=[(0.0, None)] * rows,
        method="highs",
    )
    if result.status == 2:
        return None
    if result.status != 0:
        raise SolverError(f"the Stackelberg LP for follower action {reply} failed: {result.message}")
    x = clean_distribution(result.x)
    return float(x @ leader_matrix[:, reply]), x


def _nash_leader_payoffs(game: NormalFormGame, leader: int, compare_nash: bool) -> tuple[str, list[float]]:
    """The leader's payoffs at the game's Nash equilibria, by the cheapest complete-enough method."""
    if not compare_nash:
        return "none", []
    if is_constant_sum(game):
        return "lp", [float(solve_nash(game, "lp").equilibria[0].payoffs[leader])]
    if gambit_available() and int(np.prod(game.num_actions)) <= NASH_ENUMERATION_CELLS:
        return "enumerate", [float(e.payoffs[leader]) for e in solve_nash(game, "enumerate").equilibria]
    return "pure", [float(game.payoffs[(leader, *joint)]) for joint in pure_equilibria(game)]


def stackelberg(game: Any, leader: int = 0, compare_nash: bool = True) -> StackelbergResult:
    """The strong Stackelberg equilibrium of a two-player game with `leader` (0 or 1) committing first.

    The leader commits to a mixed strategy x, the follower sees x and plays a pure best response,
    breaking ties in the leader's favour (strong SSE). Following Conitzer & Sandholm (2006), for
    each follower action j one LP maximises the leader's payoff x.A[:, j] over the x against which
    j is a best response; the best of these LPs is the equilibrium (ties between follower actions
    go to the lowest index). The leader's payoff is never below its payoff at any Nash
    equilibrium (it can commit to its equilibrium strategy), and in a zero-sum game it is the
    minimax value. A non-two-player game raises SolverError.
    """
    game = as_game(game)
    _two_player(game, "a Stackelberg equilibrium")
    leader = _leader_index(leader)
    follower = 1 - leader
    # Orient both matrices as [leader action, follower action].
    leader_matrix = game.payoffs[leader] if leader == 0 else game.payoffs[leader].T
    follower_matrix = game.payoffs[follower] if leader == 0 else game.payoffs[follower].T
    tol = RELATIVE_TOL * payoff_scale(game)

    solutions = [_commitment_lp(leader_matrix, follower_matrix, j) for j in range(leader_matrix.shape[1])]
    values = [None if s is None else s[0] + 0.0 for s in solutions]
    feasible = [v for v in values if v is not None]
    if not feasible:  # some follower action is always a best response, so this cannot happen
        raise SolverError(f"no Stackelberg LP of game {game_label(game)} was feasible")
    best = max(feasible)
    response = next(j for j, v in enumerate(values) if v is not None and v >= best - tol)
    solution = solutions[response]
    assert solution is not None
    commitment = solution[1]
    follower_values = commitment @ follower_matrix
    best_responses = [int(j) for j in np.flatnonzero(follower_values >= follower_values.max() - tol)]

    # Committing to a pure action: the follower's exact best replies, ties to the leader.
    pure_values = []
    for i in range(leader_matrix.shape[0]):
        replies = np.flatnonzero(follower_matrix[i] == follower_matrix[i].max())
        j = int(replies[np.argmax(leader_matrix[i, replies])])
        pure_values.append((float(leader_matrix[i, j]), i, j))
    pure_value, pure_action, pure_reply = max(pure_values, key=lambda t: (t[0], -t[1]))

    method, nash_payoffs = _nash_leader_payoffs(game, leader, compare_nash)
    return StackelbergResult(
        leader=leader,
        follower=follower,
        players=list(game.players),
        actions=[list(a) for a in game.actions],
        commitment=commitment,
        response=response,
        leader_payoff=float(commitment @ leader_matrix[:, response]) + 0.0,
        follower_payoff=float(follower_values[response]) + 0.0,
        follower_best_responses=best_responses,
        response_values=values,
        pure_commitment=pure_action,
        pure_response=pure_reply,
        pure_leader_payoff=pure_value,
        nash_method=method,
        nash_leader_payoffs=nash_payoffs,
    )


# --- Pareto -------------------------------------------------------------------------------------------------


def _outcomes(game: NormalFormGame) -> np.ndarray:
    """Every pure profile's payoff vector, [K, N] in the row-major order of the joint actions."""
    return game.payoffs.reshape(game.num_players, -1).T


def _pareto_mask_two(points: np.ndarray) -> np.ndarray:
    """Undominated rows of a [K, 2] array, in O(K log K): by the first payoff, then a running maximum."""
    u0, u1 = points[:, 0], points[:, 1]
    levels, group = np.unique(u0, return_inverse=True)  # levels ascending
    group_max = np.full(len(levels), -np.inf)
    np.maximum.at(group_max, group, u1)
    # above[g] = max u1 over the strictly higher levels g' > g.
    above = np.concatenate([np.maximum.accumulate(group_max[::-1])[::-1][1:], [-np.inf]])
    return (u1 == group_max[group]) & (u1 > above[group])


def _pareto_mask(points: np.ndarray) -> np.ndarray:
    """Undominated rows of a [K, N] array: no other row is >= in every column and > in one (exact)."""
    if points.shape[1] == 2:
        return _pareto_mask_two(points)
    # A dominating row is lexicographically larger, so in descending lexicographic order every
    # row's dominators come before it; by transitivity one on the front suffices.
    order = np.lexsort(points.T[::-1])[::-1]
    front: list[int] = []
    for i in order:
        if front:
            candidates = points[front]
            if np.any(np.all(candidates >= points[i], axis=1) & np.any(candidates > points[i], axis=1)):
                continue
        front.append(int(i))
    mask = np.zeros(len(points), dtype=bool)
    mask[front] = True
    return mask


def pareto_optimal_profiles(game: Any) -> list[tuple[int, ...]]:
    """Every Pareto-optimal pure profile, in lexicographic order (A13.260).

    A pure profile is Pareto optimal when no other pure profile pays every player at least as
    much and some player strictly more. Payoffs are compared exactly: they are read, not computed.
    Profiles with the same payoff vector are all optimal or all not.
    """
    game = as_game(game)
    mask = _pareto_mask(_outcomes(game)).reshape(game.num_actions)
    return [tuple(int(i) for i in index) for index in np.argwhere(mask)]


@dataclass(frozen=True)
class ParetoVerdict:
    """Whether one payoff vector is Pareto efficient, against pure outcomes and against all outcomes.

    `efficient_among_pure`: no pure profile pays every player at least as much and one more.
    `efficient_among_mixed`: no probability distribution over joint actions does, that is no
    point of the convex hull of the pure outcomes, which holds every product of mixed strategies'
    payoff vector and every correlated one's. `dominated_by` is a Pareto-optimal pure profile
    that dominates the vector (the one of highest total payoff), `improvement` the payoff vector
    of a dominating distribution; both None when there is none.
    """

    payoffs: list[float]
    efficient_among_pure: bool
    efficient_among_mixed: bool
    dominated_by: tuple[int, ...] | None
    improvement: list[float] | None

    def to_dict(self, game: NormalFormGame | None = None) -> dict[str, Any]:
        """JSON-ready form; with `game`, the dominating profile by action names and with its payoffs."""
        dominated_by: Any = None
        if self.dominated_by is not None:
            dominated_by = {"profile": list(self.dominated_by)}
            if game is not None:
                dominated_by["actions"] = [game.actions[p][a] for p, a in enumerate(self.dominated_by)]
                dominated_by["payoffs"] = [float(v) for v in game.payoffs[(slice(None), *self.dominated_by)]]
        return {
            "payoffs": [float(v) for v in self.payoffs],
            "efficient_among_pure": self.efficient_among_pure,
            "efficient_among_mixed": self.efficient_among_mixed,
            "dominated_by": dominated_by,
            "improvement": self.improvement,
        }


def _hull_improvement(points: np.ndarray, payoffs: np.ndarray, tol: float) -> np.ndarray | None:
    """A distribution's payoff vector >= `payoffs` everywhere and > `payoffs` + tol somewhere, or None.

    One LP per player p over distributions lambda on the pure outcomes: maximise player p's
    payoff subject to every player getting at least its payoff in `payoffs`. The constraints
    are exact: a slack there would let the LP trade a round-off loss for one player into a gain
    for another along the frontier, and call a frontier point dominated.
    """
    from scipy.optimize import linprog

    count, players = points.shape
    for p in range(players):
        result = linprog(
            -points[:, p],
            A_ub=-points.T,
            b_ub=-payoffs,
            A_eq=np.ones((1, count)),
            b_eq=[1.0],
            bounds=[(0.0, None)] * count,
            method="highs",
        )
        if result.status == 2:  # the vector lies above the hull: nothing reaches it
            return None
        if result.status != 0:
            raise SolverError(f"the Pareto-efficiency LP failed: {result.message}")
        reached = clean_distribution(result.x) @ points
        if reached[p] > payoffs[p] + tol:
            return reached
    return None


def pareto_efficiency(game: Any, payoffs: Sequence[Sequence[float]]) -> list[ParetoVerdict]:
    """For each payoff vector (one float per player), whether it is Pareto efficient (see ParetoVerdict).

    "Dominates" allows round-off, tol = 1e-9 of the payoff range: a pure profile dominates v when
    it pays every player at least v_p - tol and some player more than v_p + tol; a distribution
    over joint actions when it pays every player at least v_p and some player more than v_p + tol
    (a vector that a pure profile dominates counts as dominated among mixed outcomes too).
    Efficiency among mixed outcomes implies efficiency among pure ones; the converse fails (in
    the game with outcomes (1, 1), (3, 0), (0, 3), the half-half mixture of the last two
    dominates (1, 1)).
    """
    game = as_game(game)
    points = _outcomes(game)
    tol = RELATIVE_TOL * payoff_scale(game)
    welfare = points.sum(axis=1)
    verdicts = []
    for k, vector in enumerate(payoffs):
        try:
            v = np.asarray(vector, dtype=np.float64)
        except (TypeError, ValueError):
            raise PayoffError(f"payoff vector {k} is not a list of numbers") from None
        if v.shape != (game.num_players,) or not np.all(np.isfinite(v)):
            raise PayoffError(f"payoff vector {k} must be {game.num_players} finite numbers, got {vector!r}")
        dominating = np.all(points >= v - tol, axis=1) & np.any(points > v + tol, axis=1)
        dominated_by = None
        if dominating.any():
            # The dominator of highest welfare is undominated itself, so it is Pareto optimal.
            flat = int(np.flatnonzero(dominating)[np.argmax(welfare[dominating])])
            dominated_by = tuple(int(i) for i in np.unravel_index(flat, game.num_actions))
        improvement = None if dominated_by is None else points[flat]
        # A dominating distribution has a total payoff above sum(v) + tol, and no distribution's
        # total exceeds the best pure one's (in constant-sum games that settles it without an LP).
        if improvement is None and float(welfare.max()) > float(v.sum()) + tol:
            improvement = _hull_improvement(points, v, tol)
        verdicts.append(
            ParetoVerdict(
                payoffs=[float(x) for x in v],
                efficient_among_pure=dominated_by is None,
                efficient_among_mixed=improvement is None,
                dominated_by=dominated_by,
                improvement=None if improvement is None else [float(x) + 0.0 for x in improvement],
            )
        )
    return verdicts


@dataclass(frozen=True)
class ParetoReport:
    """The Pareto-optimal pure profiles of a game and the efficiency of some payoff vectors (its equilibria)."""

    game: NormalFormGame
    optimal_profiles: list[tuple[int, ...]]
    verdicts: list[ParetoVerdict]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: the `pareto` section of `marl eval nash --json`."""
        game = self.game
        return {
            "optimal_profiles": [
                {
                    "profile": list(joint),
                    "actions": [game.actions[p][a] for p, a in enumerate(joint)],
                    "payoffs": [float(v) for v in game.payoffs[(slice(None), *joint)]],
                }
                for joint in self.optimal_profiles
            ],
            "equilibria": [v.to_dict(game) for v in self.verdicts],
            "definition": (
                "a payoff vector is efficient among pure outcomes when no pure profile pays every player at least "
                "as much and one player more, and efficient among mixed outcomes when no distribution over joint "
                "actions does (round-off of 1e-9 of the payoff range allowed)"
            ),
        }


def pareto_report(game: Any, payoffs: Sequence[Sequence[float]] = ()) -> ParetoReport:
    """`pareto_optimal_profiles` of the game and `pareto_efficiency` of the given payoff vectors."""
    game = as_game(game)
    return ParetoReport(game, pareto_optimal_profiles(game), pareto_efficiency(game, payoffs))
