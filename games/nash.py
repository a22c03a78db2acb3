"""Nash equilibria, (coarse) correlated equilibria and NashConv of normal-form games.

The solution concepts are those of seed A13.260 (Nash equilibrium: no player gains by a
unilateral deviation; correlated equilibrium) on the one-shot case of the Markov game of
A13.259. Self-play in two-player zero-sum games (A13.262) targets the minimax solution that
`zero_sum_lp` computes.

We use the field's libraries for everything that has one: the zero-sum LP and the (C)CE LP are
solved by scipy's HiGHS, and equilibrium enumeration, Lemke-Howson, simplicial subdivision, the
global Newton method and the logit QRE path are Gambit's (pygambit). Written here are only the
pieces no library offers in a usable form: pure-equilibrium enumeration (a few vectorised numpy
lines), the learning dynamics (regret matching, fictitious play, projected replicator dynamics)
and NashConv.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Sequence

import numpy as np

from games.errors import PayoffError, PolicyError, SolverError
from games.normal_form import NormalFormGame
from games.types import ExploitabilityResult

METHODS: tuple[str, ...] = (
    "auto",
    "lp",
    "enumerate",
    "lemke-howson",
    "simplicial",
    "gnm",
    "logit",
    "pure",
    "regret-matching",
    "fictitious-play",
    "replicator",
)
ITERATIVE_METHODS: tuple[str, ...] = ("regret-matching", "fictitious-play", "replicator")
DEFAULT_ITERATIONS: dict[str, int] = {"regret-matching": 20000, "fictitious-play": 20000, "replicator": 20000}

# `auto` enumerates bimatrix games up to this many joint actions (enummixed is exponential in
# the worst case; 10x10 random games take milliseconds), above it Lemke-Howson finds one.
_AUTO_ENUMERATE_CELLS = 100
# Gambit's exact rational arithmetic is used where it is cheap: integer payoffs in games up to
# 8x8, any payoffs up to 4x4. Rationals make degenerate games come out exactly (no near-duplicate
# vertices); floats are 10-300x faster on larger games.
_RATIONAL_INTEGER_CELLS = 64
_RATIONAL_ANY_CELLS = 16
# Gambit's approximate methods (simpdiv, gnm, logit) stop at a relative regret of 1e-7..1e-8;
# a returned point whose NashConv exceeds this fraction of the payoff range is not accepted.
APPROXIMATE_TOL = 1e-6
_GNM_RETRIES = 3


# --- results -----------------------------------------------------------------------------------


@dataclass
class Equilibrium:
    """One equilibrium: a mixed strategy per player and the expected payoff of each player."""

    strategies: list[np.ndarray]
    payoffs: list[float]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: {"strategies": [[...], ...], "payoffs": [...]}."""
        return {
            "strategies": [[float(x) for x in s] for s in self.strategies],
            "payoffs": [float(v) for v in self.payoffs],
        }


@dataclass
class NashResult:
    """What a Nash solver found; `complete` says whether the list is every equilibrium it targets."""

    method: str
    complete: bool
    equilibria: list[Equilibrium]
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form, as printed by `marl eval nash --json`."""
        return {
            "method": self.method,
            "complete": self.complete,
            "equilibria": [e.to_dict() for e in self.equilibria],
            "note": self.note,
        }


@dataclass
class DynamicsResult:
    """Outcome of a learning dynamic: time-averaged and last strategies (and the average joint play)."""

    strategies: list[np.ndarray]
    last_strategies: list[np.ndarray]
    iterations: int
    joint: np.ndarray | None = field(default=None)


# --- input handling ------------------------------------------------------------------------------


def as_game(game: Any) -> NormalFormGame:
    """A NormalFormGame from a game or from a payoff array [N, A_0, ..., A_{N-1}] (PayoffError if invalid)."""
    if isinstance(game, NormalFormGame):
        return game
    return NormalFormGame(game)


def _game_label(game: NormalFormGame) -> str:
    return repr(game.name) if game.name else "(unnamed)"


def _payoff_scale(game: NormalFormGame) -> float:
    """The payoff range (max - min), 1 for a constant game: the unit in which tolerances are set."""
    span = float(game.payoffs.max() - game.payoffs.min())
    return span if span > 0 else 1.0


def _clean_distribution(vector: np.ndarray) -> np.ndarray:
    """Clip the round-off negatives (-1e-16) LP solvers return and renormalise to sum 1."""
    vector = np.clip(np.asarray(vector, dtype=np.float64), 0.0, None)
    total = vector.sum()
    if total <= 0:
        raise SolverError("the solver returned a probability vector with no positive entry")
    return vector / total


def _deviation_values(payoffs: np.ndarray, strategies: Sequence[np.ndarray], player: int) -> np.ndarray:
    """Payoff of each pure action of `player` against the others' mixed strategies."""
    if len(strategies) == 2:  # the common case, 5x faster than the general contraction
        return payoffs[0] @ strategies[1] if player == 0 else strategies[0] @ payoffs[1]
    values = payoffs[player]
    # Contract from the last axis so that the remaining axis numbers stay valid.
    for q in reversed(range(len(strategies))):
        if q != player:
            values = np.tensordot(values, strategies[q], axes=([q], [0]))
    return values


def _expected_values(payoffs: np.ndarray, strategies: Sequence[np.ndarray]) -> np.ndarray:
    """Expected payoff of every player under a product of mixed strategies -> [N]."""
    if len(strategies) == 2:
        x, y = strategies
        return np.array([x @ payoffs[0] @ y, x @ payoffs[1] @ y])
    values = payoffs
    for p in reversed(range(len(strategies))):
        values = np.tensordot(values, strategies[p], axes=([p + 1], [0]))
    return np.asarray(values, dtype=np.float64)


def _rational_expected_values(payoffs: np.ndarray, strategies: Sequence[Sequence[Fraction]]) -> list[float]:
    """Every player's expected payoff in exact rationals (payoff floats converted exactly), as floats.

    A sum over the profile's support; used for gambit's rational profiles, whose games are small.
    """
    support = [[(a, x) for a, x in enumerate(row) if x != 0] for row in strategies]
    totals = [Fraction(0)] * len(strategies)
    for joint in itertools.product(*support):
        actions = tuple(a for a, _ in joint)
        weight = Fraction(1)
        for _, x in joint:
            weight *= x
        for p in range(len(totals)):
            totals[p] += weight * Fraction(float(payoffs[(p, *actions)]))
    return [float(v) + 0.0 for v in totals]


def _uniform(game: NormalFormGame) -> list[np.ndarray]:
    return [np.full(n, 1.0 / n) for n in game.num_actions]


# --- the zero-sum LP -------------------------------------------------------------------------------


def zero_sum_lp(matrix: Any) -> tuple[float, np.ndarray, np.ndarray]:
    """Value and maximin/minimax strategies of the zero-sum matrix game `matrix` (row payoffs), by HiGHS.

    The row player solves  max v  s.t.  x^T A >= v (every column),  sum x = 1,  x >= 0.
    The column player's minimax strategy is the dual solution of the same LP (the marginals of
    the column constraints), so one LP gives both; if HiGHS's duals are ever not a distribution
    (they always are for an optimal basis) the column player's own LP is solved instead.
    """
    from scipy.optimize import linprog

    try:
        a = np.asarray(matrix, dtype=np.float64)
    except (TypeError, ValueError):
        raise PayoffError("the payoff matrix must be a 2-D array of numbers") from None
    if a.ndim != 2 or a.size == 0:
        raise PayoffError(f"the payoff matrix must be a non-empty 2-D array, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise PayoffError("the payoff matrix contains a non-finite entry")
    rows, cols = a.shape
    # Variables (x_1..x_rows, v); linprog minimises, so the objective is -v.
    objective = np.zeros(rows + 1)
    objective[-1] = -1.0
    a_ub = np.hstack([-a.T, np.ones((cols, 1))])  # v - (x^T A)_j <= 0
    a_eq = np.hstack([np.ones((1, rows)), np.zeros((1, 1))])
    bounds = [(0.0, None)] * rows + [(None, None)]
    result = linprog(objective, A_ub=a_ub, b_ub=np.zeros(cols), A_eq=a_eq, b_eq=[1.0], bounds=bounds, method="highs")
    if result.status != 0:
        raise SolverError(f"the zero-sum LP failed: {result.message}")
    value = float(result.x[-1])
    row = _clean_distribution(result.x[:rows])
    column = -np.asarray(result.ineqlin.marginals, dtype=np.float64)
    if column.min() < -1e-9 or abs(column.sum() - 1.0) > 1e-7 or float((a @ column).max()) > value + 1e-7 * max(
        1.0, float(np.abs(a).max())
    ):
        column = _column_lp(a)
    else:
        column = _clean_distribution(column)
    return value, row, column


def _column_lp(a: np.ndarray) -> np.ndarray:
    """The column player's minimax strategy: min w s.t. A y <= w, sum y = 1, y >= 0."""
    from scipy.optimize import linprog

    rows, cols = a.shape
    objective = np.zeros(cols + 1)
    objective[-1] = 1.0
    a_ub = np.hstack([a, -np.ones((rows, 1))])
    a_eq = np.hstack([np.ones((1, cols)), np.zeros((1, 1))])
    bounds = [(0.0, None)] * cols + [(None, None)]
    result = linprog(objective, A_ub=a_ub, b_ub=np.zeros(rows), A_eq=a_eq, b_eq=[1.0], bounds=bounds, method="highs")
    if result.status != 0:
        raise SolverError(f"the column player's zero-sum LP failed: {result.message}")
    return _clean_distribution(result.x[:cols])


# --- NashConv ----------------------------------------------------------------------------------------


def nash_conv(game: Any, profile: Any) -> ExploitabilityResult:
    """NashConv of a mixed profile: sum over players of (best-response value - value), see games.types.

    The profile is one probability vector per player (or a {player name: vector} mapping); a
    profile that does not fit the game raises PolicyError naming the player and the problem.
    """
    game = as_game(game)
    values = game.expected_payoffs(profile)  # validates the profile (PolicyError)
    best = [float(game.deviation_payoffs(profile, p).max()) for p in range(game.num_players)]
    return ExploitabilityResult.from_values([float(v) for v in values], best)


def _profile_nash_conv(game: NormalFormGame, strategies: Sequence[np.ndarray]) -> float:
    """NashConv without validation, for profiles the solvers built themselves."""
    values = _expected_values(game.payoffs, strategies)
    return float(
        sum(_deviation_values(game.payoffs, strategies, p).max() - values[p] for p in range(game.num_players))
    )


def _equilibrium(game: NormalFormGame, strategies: Sequence[np.ndarray]) -> Equilibrium:
    strategies = [_clean_distribution(s) for s in strategies]
    # "+ 0.0" turns the -0.0 of round-off into 0.0, which reads better in tables and JSON.
    return Equilibrium(strategies, [float(v) + 0.0 for v in _expected_values(game.payoffs, strategies)])


# --- pure equilibria (vectorised) ---------------------------------------------------------------------


def pure_equilibria(game: Any, tol: float = 0.0) -> list[tuple[int, ...]]:
    """Every pure-strategy Nash equilibrium (joint action) of the game, in lexicographic order.

    The comparison is exact by default: payoffs are read, never computed, so there is no
    round-off to forgive. `tol` > 0 also accepts deviations that gain at most `tol`.
    """
    game = as_game(game)
    stable = np.ones(game.num_actions, dtype=bool)
    for p in range(game.num_players):
        # A joint action is stable for p when p's payoff there is the best along p's own axis.
        best = game.payoffs[p].max(axis=p, keepdims=True)
        stable &= game.payoffs[p] >= best - tol
    return [tuple(int(i) for i in index) for index in np.argwhere(stable)]


def _pure_result(game: NormalFormGame) -> NashResult:
    equilibria = []
    for joint in pure_equilibria(game):
        strategies = [np.eye(n)[a] for n, a in zip(game.num_actions, joint)]
        equilibria.append(Equilibrium(strategies, [float(v) for v in game.payoffs[(slice(None),) + joint]]))
    note = f"{len(equilibria)} pure-strategy equilibri{'um' if len(equilibria) == 1 else 'a'}; mixed equilibria are not searched"
    return NashResult("pure", True, equilibria, note)


# --- Gambit ----------------------------------------------------------------------------------------------


def _gambit_game(game: NormalFormGame):
    import pygambit

    return pygambit.Game.from_arrays(*[game.payoffs[p] for p in range(game.num_players)], title=game.name or "marl")


def _use_rational(game: NormalFormGame) -> bool:
    cells = int(np.prod(game.num_actions))
    integral = bool(np.all(game.payoffs == np.round(game.payoffs))) and float(np.abs(game.payoffs).max()) < 1e9
    return cells <= _RATIONAL_ANY_CELLS or (integral and cells <= _RATIONAL_INTEGER_CELLS)


def _from_gambit(game: NormalFormGame, gambit_game: Any, profiles: Sequence[Any]) -> list[Equilibrium]:
    """Gambit profiles -> Equilibrium list, duplicates (float round-off) removed, order kept."""
    players = list(gambit_game.players)
    out: list[Equilibrium] = []
    seen: set[tuple[float, ...]] = set()
    for profile in profiles:
        exact = [[profile[s] for s in player.strategies] for player in players]
        strategies = [np.array([float(x) for x in row]) for row in exact]
        equilibrium = _equilibrium(game, strategies)
        if all(isinstance(x, Fraction) for row in exact for x in row):
            # A rational profile's payoffs are computed in rationals too, so an exact equilibrium
            # reports exact values (battle of the sexes: 6/5 -> 1.2, not float round-off's 1.2000000000000002).
            equilibrium.payoffs = _rational_expected_values(game.payoffs, exact)
        key = tuple(np.round(np.concatenate(equilibrium.strategies), 9))
        if key not in seen:
            seen.add(key)
            out.append(equilibrium)
    return out


def _run_gambit(method: str, game: NormalFormGame, call: Any) -> Any:
    """Run a pygambit solver, turning its exceptions into SolverError."""
    try:
        return call()
    except (RuntimeError, ValueError, ArithmeticError) as error:
        raise SolverError(f"gambit's {method} failed on game {_game_label(game)}: {error}") from None


def _degenerate_at(game: NormalFormGame, equilibria: Sequence[Equilibrium]) -> bool:
    """True when some listed equilibrium shows the bimatrix game is degenerate.

    A bimatrix game is nondegenerate when no mixed strategy with support size k has more than k
    pure best responses; an equilibrium where a player has more pure best responses than the
    opponent's support size is a witness of degeneracy.
    """
    tol = 1e-9 * _payoff_scale(game)
    for e in equilibria:
        for p in range(2):
            values = _deviation_values(game.payoffs, e.strategies, p)
            best_responses = int(np.sum(values >= values.max() - tol))
            if best_responses > int(np.sum(e.strategies[1 - p] > 1e-12)):
                return True
    return False


def _enumerate(game: NormalFormGame, rational: bool | None) -> NashResult:
    import pygambit

    g = _gambit_game(game)
    if game.num_players == 2:
        exact = _use_rational(game) if rational is None else rational
        found = _run_gambit("enummixed", game, lambda: pygambit.nash.enummixed_solve(g, rational=exact))
        equilibria = _from_gambit(game, g, found.equilibria)
        arithmetic = "exact rational" if exact else "floating-point"
        if _degenerate_at(game, equilibria):
            note = (
                f"the game is degenerate: the {len(equilibria)} listed equilibria are the extreme points of the "
                "equilibrium components (every convex combination of extreme equilibria that share a "
                f"component is also an equilibrium); gambit enummixed, {arithmetic} arithmetic"
            )
        else:
            note = f"all {len(equilibria)} equilibria (gambit enummixed, {arithmetic} arithmetic)"
        return NashResult("enumerate", True, equilibria, note)
    found = _run_gambit(
        "enumpoly", game, lambda: pygambit.nash.enumpoly_solve(g, use_strategic=True, maxregret=1e-8)
    )
    equilibria = _from_gambit(game, g, found.equilibria)
    note = (
        f"{len(equilibria)} equilibria from gambit enumpoly (every support profile, isolated equilibria "
        "on each); in degenerate games a component that is not isolated may be represented by some of "
        "its points only"
    )
    return NashResult("enumerate", True, equilibria, note)


def _lemke_howson(game: NormalFormGame, all_equilibria: bool, rational: bool | None) -> NashResult:
    import pygambit

    if game.num_players != 2:
        raise SolverError(f"lemke-howson applies to two-player games; game {_game_label(game)} has {game.num_players} players")
    g = _gambit_game(game)
    exact = _use_rational(game) if rational is None else rational
    stop_after = None if all_equilibria else 1
    found = _run_gambit(
        "lcp", game, lambda: pygambit.nash.lcp_solve(g, rational=exact, use_strategic=True, stop_after=stop_after)
    )
    equilibria = _from_gambit(game, g, found.equilibria)
    if all_equilibria:
        note = f"{len(equilibria)} equilibria reachable by Lemke-Howson paths from every starting label (gambit lcp)"
    else:
        note = "one equilibrium by Lemke-Howson (gambit lcp)"
    return NashResult("lemke-howson", False, equilibria, note)


def _verified(game: NormalFormGame, equilibria: list[Equilibrium]) -> tuple[list[Equilibrium], int]:
    """Keep the profiles whose NashConv is within the approximate methods' accuracy; count the rest.

    Gambit's path-following methods stop at a regret tolerance and can, on degenerate games,
    return a point that is not an equilibrium (gnm does on rock-paper-scissors with its default
    perturbation), so their output is checked rather than trusted.
    """
    tol = APPROXIMATE_TOL * _payoff_scale(game)
    kept = [e for e in equilibria if _profile_nash_conv(game, e.strategies) <= tol]
    return kept, len(equilibria) - len(kept)


def _dropped_note(dropped: int) -> str:
    return f"; {dropped} point(s) that failed the NashConv check were dropped" if dropped else ""


def _simplicial(game: NormalFormGame) -> NashResult:
    import pygambit

    g = _gambit_game(game)
    start = g.mixed_strategy_profile(rational=True)  # uniform
    found = _run_gambit("simpdiv", game, lambda: pygambit.nash.simpdiv_solve(start))
    equilibria, dropped = _verified(game, _from_gambit(game, g, found.equilibria))
    note = "one approximate equilibrium by simplicial subdivision from the uniform profile (gambit simpdiv)"
    return NashResult("simplicial", False, equilibria, note + _dropped_note(dropped))


def _gnm(game: NormalFormGame) -> NashResult:
    import pygambit

    g = _gambit_game(game)
    rng = np.random.default_rng(0)  # fixed: the same game always gives the same answer
    dropped = 0
    for attempt in range(1 + _GNM_RETRIES):
        if attempt == 0:
            perturbation: Any = g  # gambit's default: 1 on each player's first strategy
        else:
            # A random perturbation has a unique maximiser per player (almost surely) and
            # starts the path elsewhere, which gets round degenerate first strategies.
            perturbation = g.mixed_strategy_profile(rational=False)
            for strategy in g.strategies:
                perturbation[strategy] = float(rng.random())
        found = _run_gambit("gnm", game, lambda: pygambit.nash.gnm_solve(perturbation))
        equilibria, bad = _verified(game, _from_gambit(game, g, found.equilibria))
        dropped += bad
        if equilibria:
            which = "the default perturbation" if attempt == 0 else f"random perturbation {attempt} (seed 0)"
            note = f"{len(equilibria)} equilibria on the global Newton path of {which} (gambit gnm)"
            return NashResult("gnm", False, equilibria, note + _dropped_note(dropped))
    raise SolverError(
        f"gambit's gnm found no equilibrium of game {_game_label(game)} from {1 + _GNM_RETRIES} perturbations; "
        "try --method logit or simplicial"
    )


def _logit(game: NormalFormGame) -> NashResult:
    import pygambit

    g = _gambit_game(game)
    found = _run_gambit("logit", game, lambda: pygambit.nash.logit_solve(g, use_strategic=True))
    equilibria, dropped = _verified(game, _from_gambit(game, g, found.equilibria))
    note = "the limit of the principal branch of the logit quantal response correspondence (gambit logit)"
    return NashResult("logit", False, equilibria, note + _dropped_note(dropped))


def _is_constant_sum(game: NormalFormGame) -> bool:
    return game.num_players == 2 and game.is_constant_sum(1e-9 * _payoff_scale(game))


def _lp(game: NormalFormGame) -> NashResult:
    # Constant-sum games (u_0 + u_1 = c) are zero-sum games shifted by c: the same LP solves them.
    if not _is_constant_sum(game):
        kind = f"a {game.num_players}-player game" if game.num_players != 2 else "general-sum"
        raise SolverError(f"lp applies to two-player zero-sum games; game {_game_label(game)} is {kind}")
    total = float(np.mean(game.payoffs.sum(axis=0)))
    value, row, column = zero_sum_lp(game.payoffs[0])
    value += 0.0  # no -0.0
    note = (
        f"game value {value:.10g} for the row player (scipy HiGHS LP); the value is unique and every "
        "equilibrium pairs a maximin with a minimax strategy, so one such pair is listed"
    )
    return NashResult("lp", False, [Equilibrium([row, column], [value, total - value + 0.0])], note)


# --- the front door ----------------------------------------------------------------------------------------


def solve_nash(
    game: Any,
    method: str = "auto",
    all_equilibria: bool = False,
    iterations: int | None = None,
    rational: bool | None = None,
) -> NashResult:
    """Nash equilibria of a normal-form game by `method` (one of METHODS).

    - "lp": two-player zero-sum (or constant-sum) games only (scipy HiGHS); one maximin/minimax pair.
    - "enumerate": every extreme equilibrium (gambit enummixed; enumpoly for N > 2); complete.
    - "lemke-howson" (gambit lcp; all reachable with `all_equilibria`), "simplicial" (simpdiv),
      "gnm" (global Newton), "logit" (QRE path limit): one or a few equilibria.
    - "pure": every pure equilibrium (complete for pure equilibria).
    - "regret-matching", "fictitious-play", "replicator": the time-averaged profile after
      `iterations` steps; approximate, NashConv reported in the note.
    - "auto": lp for two-player zero/constant-sum games (enumerate when `all_equilibria`), enumerate for
      bimatrix games up to 100 joint actions (only the first equilibrium unless
      `all_equilibria`), Lemke-Howson for larger ones, gnm (then logit) for N players
      (enumpoly when `all_equilibria` and the game is small).

    `rational` forces gambit's exact (True) or floating-point (False) arithmetic; by default
    exact arithmetic is used for small games.
    """
    game = as_game(game)
    if method not in METHODS:
        raise SolverError(f"unknown Nash method {method!r}; the methods are {', '.join(METHODS)}")
    if iterations is not None and (isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1):
        raise SolverError(f"iterations must be a positive integer, got {iterations!r}")
    if method == "auto":
        return _auto(game, all_equilibria, rational)
    if method == "lp":
        return _lp(game)
    if method == "enumerate":
        return _enumerate(game, rational)
    if method == "lemke-howson":
        return _lemke_howson(game, all_equilibria, rational)
    if method == "simplicial":
        return _simplicial(game)
    if method == "gnm":
        return _gnm(game)
    if method == "logit":
        return _logit(game)
    if method == "pure":
        return _pure_result(game)
    steps = int(iterations) if iterations is not None else DEFAULT_ITERATIONS[method]
    if method == "regret-matching":
        dynamics = regret_matching(game, steps)
    elif method == "fictitious-play":
        dynamics = fictitious_play(game, steps)
    else:
        dynamics = replicator_dynamics(game, steps)
    # The time average is what converges for regret matching and fictitious play (and for the
    # replicator orbits of zero-sum games); the last iterate is what converges when the dynamics
    # settle on a strict equilibrium. Report whichever is closer to equilibrium, and say which.
    average = _equilibrium(game, dynamics.strategies)
    last = _equilibrium(game, dynamics.last_strategies)
    average_gap = _profile_nash_conv(game, average.strategies)
    last_gap = _profile_nash_conv(game, last.strategies)
    if last_gap < average_gap:
        chosen, gap, which = last, last_gap, "last iterate"
    else:
        chosen, gap, which = average, average_gap, "time-averaged profile"
    note = f"{which} after {steps} iterations of {method}; NashConv {gap:.3g} (approximate)"
    return NashResult(method, False, [chosen], note)


def _auto(game: NormalFormGame, all_equilibria: bool, rational: bool | None) -> NashResult:
    cells = int(np.prod(game.num_actions))
    if game.num_players == 2:
        if _is_constant_sum(game) and not all_equilibria:
            result = _lp(game)
        elif cells <= _AUTO_ENUMERATE_CELLS:
            result = _enumerate(game, rational)
            if not all_equilibria and len(result.equilibria) > 1:
                result = NashResult(
                    "enumerate",
                    False,
                    result.equilibria[:1],
                    f"the first of {len(result.equilibria)} equilibria found by enumeration (ask for all to list them)",
                )
        else:
            result = _lemke_howson(game, all_equilibria, rational)
    elif all_equilibria and cells <= 64:
        result = _enumerate(game, rational)
    else:
        try:
            result = _gnm(game)
        except SolverError:
            result = _logit(game)
        if not result.equilibria:
            result = _logit(game)
    return NashResult(result.method, result.complete, result.equilibria, f"auto: {result.note}")


# --- learning dynamics ------------------------------------------------------------------------------------


def regret_matching(game: Any, iterations: int, rng: np.random.Generator | None = None) -> DynamicsResult:
    """Regret matching (Hart & Mas-Colell 2000) in self-play: each player plays its positive regrets.

    Without `rng` every player updates its regrets with the expected payoffs of all its actions
    against the others' current mixed strategies (deterministic); with `rng` the players sample
    actions and update with realised payoffs (the original procedure). The average joint play
    (`joint`) converges to the set of coarse correlated equilibria; in two-player zero-sum games
    the average strategies (`strategies`) converge to a Nash equilibrium.
    """
    game = as_game(game)
    _check_iterations(iterations)
    n = game.num_players
    regrets = [np.zeros(a) for a in game.num_actions]
    strategy_sums = [np.zeros(a) for a in game.num_actions]
    joint_sum = np.zeros(game.num_actions)
    strategies = _uniform(game)
    for _ in range(iterations):
        strategies = [_regret_matching_strategy(r) for r in regrets]
        if rng is None:
            values = _expected_values(game.payoffs, strategies)
            for p in range(n):
                regrets[p] += _deviation_values(game.payoffs, strategies, p) - values[p]
            joint_sum += _outer(strategies)
        else:
            joint = tuple(int(rng.choice(len(s), p=s)) for s in strategies)
            for p in range(n):
                # Payoff of every action of p against the others' realised actions.
                index = joint[:p] + (slice(None),) + joint[p + 1 :]
                regrets[p] += game.payoffs[p][index] - game.payoffs[p][joint]
            joint_sum[joint] += 1.0
        for p in range(n):
            strategy_sums[p] += strategies[p]
    return DynamicsResult(
        strategies=[s / iterations for s in strategy_sums],
        last_strategies=strategies,
        iterations=iterations,
        joint=joint_sum / iterations,
    )


def _regret_matching_strategy(regret: np.ndarray) -> np.ndarray:
    positive = np.clip(regret, 0.0, None)
    total = positive.sum()
    return positive / total if total > 0 else np.full(len(regret), 1.0 / len(regret))


def _outer(strategies: Sequence[np.ndarray]) -> np.ndarray:
    joint = strategies[0]
    for s in strategies[1:]:
        joint = np.multiply.outer(joint, s)
    return joint


def fictitious_play(game: Any, iterations: int) -> DynamicsResult:
    """Simultaneous fictitious play (Brown 1951): everyone best-responds to the others' empirical mixture.

    The empirical mixtures start at uniform (one virtual round of uniform play), ties are
    broken towards the lowest action index, so the run is deterministic. It converges to a Nash
    equilibrium in two-player zero-sum and potential games; it cycles in Shapley's game.
    """
    game = as_game(game)
    _check_iterations(iterations)
    averages = _uniform(game)
    last = averages
    for t in range(1, iterations + 1):
        last = [np.eye(game.num_actions[p])[int(np.argmax(_deviation_values(game.payoffs, averages, p)))] for p in range(game.num_players)]
        averages = [avg + (br - avg) / (t + 1) for avg, br in zip(averages, last)]
    return DynamicsResult(strategies=averages, last_strategies=last, iterations=iterations)


def replicator_dynamics(
    game: Any,
    iterations: int,
    step: float = 0.01,
    projected: bool = True,
    gamma: float = 1e-6,
    initial: Sequence[Any] | None = None,
) -> DynamicsResult:
    """Discrete-time (projected) replicator dynamics, the PSRO meta-solver of Lanctot et al. (2017).

    x_p <- x_p + step * x_p * (u_p - x_p . u_p), where u_p are p's deviation payoffs. Payoffs are
    divided by the game's payoff range first, so `step` is scale-free (a change of time unit:
    the orbits are the same). With `projected` the iterate is projected (Euclidean) onto the
    floored simplex {x : x_i >= gamma / |A_p|, sum x = 1} (Lanctot et al.'s Delta^gamma), which
    keeps every strategy alive; otherwise negatives from a too-large step are clipped. The
    result's `strategies` is the time average of the iterates (the replicator orbits around an
    interior equilibrium of a zero-sum game, and the average converges to it).
    """
    game = as_game(game)
    _check_iterations(iterations)
    if not (np.isfinite(step) and step > 0):
        raise SolverError(f"step must be a positive number, got {step!r}")
    if not (np.isfinite(gamma) and 0 <= gamma < 1):
        raise SolverError(f"gamma must be in [0, 1), got {gamma!r}")
    payoffs = game.payoffs / _payoff_scale(game)
    if initial is None:
        strategies = _uniform(game)
    else:
        game.expected_payoffs(initial)  # validates the profile (PolicyError naming the player)
        strategies = [_clean_distribution(np.asarray(s, dtype=np.float64)) for s in initial]
    floors = [gamma / n if projected else 0.0 for n in game.num_actions]
    sums = [np.zeros(n) for n in game.num_actions]
    for _ in range(iterations):
        updated = []
        for p in range(game.num_players):
            u = _deviation_values(payoffs, strategies, p)
            x = strategies[p] + step * strategies[p] * (u - strategies[p] @ u)
            updated.append(_project_floored_simplex(x, floors[p]) if projected else _clean_distribution(x))
        strategies = updated
        for p in range(game.num_players):
            sums[p] += strategies[p]
    return DynamicsResult(
        strategies=[s / iterations for s in sums], last_strategies=strategies, iterations=iterations
    )


def _project_floored_simplex(x: np.ndarray, floor: float) -> np.ndarray:
    """Euclidean projection onto {y : y_i >= floor, sum y = 1} (sort-based simplex projection, shifted)."""
    n = len(x)
    mass = 1.0 - n * floor  # what is left above the floors
    z = x - floor
    # Projection of z onto the simplex of total `mass` (Held, Wolfe & Crowder; Duchi et al. 2008).
    u = np.sort(z)[::-1]
    cumulative = np.cumsum(u) - mass
    rho = np.nonzero(u - cumulative / np.arange(1, n + 1) > 0)[0][-1]
    theta = cumulative[rho] / (rho + 1)
    return np.clip(z - theta, 0.0, None) + floor


def _check_iterations(iterations: Any) -> None:
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise SolverError(f"iterations must be a positive integer, got {iterations!r}")


# --- correlated equilibria ---------------------------------------------------------------------------------


def correlated_equilibrium(game: Any, coarse: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The welfare-maximising correlated (or, with `coarse`, coarse correlated) equilibrium, by HiGHS.

    Returns (mu, payoffs): mu has shape [A_0, ..., A_{N-1}] and is a distribution over joint
    actions; payoffs[p] is player p's expected payoff under it. These are the (C)CE meta-solvers
    of JPSRO (Marris et al. 2021), with maximum social welfare as the selection criterion.
    CE: for every player p and actions a != a', sum_{a_-p} mu(a, a_-p) [u_p(a', a_-p) - u_p(a, a_-p)] <= 0
    (following the recommendation a is a best response). CCE: for every p and a',
    sum_a mu(a) [u_p(a', a_-p) - u_p(a)] <= 0 (committing to mu beats any fixed deviation).
    """
    from scipy.optimize import linprog

    game = as_game(game)
    shape = game.num_actions
    size = int(np.prod(shape))
    rows: list[np.ndarray] = []
    for p in range(game.num_players):
        u = np.moveaxis(game.payoffs[p], p, 0)  # [A_p, rest...]: the recommended action first
        n = shape[p]
        flat = u.reshape(n, -1)  # flat[a, rest]
        for deviation in range(n):
            # gain[a, rest] = u_p(deviation, rest) - u_p(a, rest)
            gain = flat[deviation][None, :] - flat
            if coarse:
                rows.append(np.moveaxis(gain.reshape(u.shape), 0, p).ravel())
            else:
                for recommended in range(n):
                    if recommended == deviation:
                        continue
                    row = np.zeros_like(flat)
                    row[recommended] = gain[recommended]
                    rows.append(np.moveaxis(row.reshape(u.shape), 0, p).ravel())
    a_ub = np.array(rows) if rows else np.zeros((0, size))
    welfare = game.payoffs.sum(axis=0).ravel()
    result = linprog(
        -welfare,
        A_ub=a_ub,
        b_ub=np.zeros(len(a_ub)),
        A_eq=np.ones((1, size)),
        b_eq=[1.0],
        bounds=[(0.0, None)] * size,
        method="highs",
    )
    if result.status != 0:
        raise SolverError(f"the correlated-equilibrium LP failed: {result.message}")
    mu = _clean_distribution(result.x).reshape(shape)
    payoffs = np.array([float(np.sum(mu * game.payoffs[p])) for p in range(game.num_players)])
    return mu, payoffs


def correlated_gains(game: Any, mu: np.ndarray, coarse: bool = False) -> float:
    """Largest gain any player gets by deviating from the joint distribution `mu` (<= 0 at a (C)CE)."""
    game = as_game(game)
    mu = np.asarray(mu, dtype=np.float64)
    if mu.shape != game.num_actions:
        raise PolicyError(f"joint distribution has shape {mu.shape}, expected {game.num_actions}")
    best = -np.inf
    for p in range(game.num_players):
        u = np.moveaxis(game.payoffs[p], p, 0).reshape(game.num_actions[p], -1)
        m = np.moveaxis(mu, p, 0).reshape(game.num_actions[p], -1)
        if coarse:
            gains = u @ m.sum(axis=0) - float(np.sum(u * m))
        else:
            # gains[a, a'] = sum_rest m[a, rest] (u[a', rest] - u[a, rest])
            gains = m @ u.T - np.sum(m * u, axis=1, keepdims=True)
        best = max(best, float(gains.max()))
    return best
