"""The linear programs of the Nash solvers, by scipy's HiGHS: the zero-sum LP and the (C)CE LP.

`zero_sum_lp` gives the value and maximin/minimax strategies of a two-player zero-sum matrix game
(the minimax solution that self-play in two-player zero-sum games targets, seed A13.262);
`correlated_equilibrium` the welfare-maximising correlated or coarse correlated equilibrium
(seed A13.260). scipy is imported inside the functions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from games.errors import PayoffError, PolicyError, SolverError
from games.nash_base import Equilibrium, NashResult, as_game, clean_distribution, game_label, payoff_scale
from games.normal_form import NormalFormGame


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
    row = clean_distribution(result.x[:rows])
    column = -np.asarray(result.ineqlin.marginals, dtype=np.float64)
    if column.min() < -1e-9 or abs(column.sum() - 1.0) > 1e-7 or float((a @ column).max()) > value + 1e-7 * max(
        1.0, float(np.abs(a).max())
    ):
        column = _column_lp(a)
    else:
        column = clean_distribution(column)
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
    return clean_distribution(result.x[:cols])


def is_constant_sum(game: NormalFormGame) -> bool:
    """True for a two-player game whose payoffs sum to one constant (within round-off)."""
    return game.num_players == 2 and game.is_constant_sum(1e-9 * payoff_scale(game))


def lp_equilibrium(game: NormalFormGame) -> NashResult:
    """The "lp" method: the value and one maximin/minimax pair of a two-player constant-sum game."""
    # Constant-sum games (u_0 + u_1 = c) are zero-sum games shifted by c: the same LP solves them.
    if not is_constant_sum(game):
        kind = f"a {game.num_players}-player game" if game.num_players != 2 else "general-sum"
        raise SolverError(f"lp applies to two-player zero-sum games; game {game_label(game)} is {kind}")
    total = float(np.mean(game.payoffs.sum(axis=0)))
    value, row, column = zero_sum_lp(game.payoffs[0])
    value += 0.0  # no -0.0
    note = (
        f"game value {value:.10g} for the row player (scipy HiGHS LP); the value is unique and every "
        "equilibrium pairs a maximin with a minimax strategy, so one such pair is listed"
    )
    return NashResult("lp", False, [Equilibrium([row, column], [value, total - value + 0.0])], note)


# The (C)CE LP's constraint matrix is built dense: past this many entries (1.5 GiB; a 60 x 60
# bimatrix's CE LP has 3600 x 7080) it is refused before it is allocated.
MAX_CORRELATED_LP_ENTRIES = 200_000_000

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
    constraints = sum(n if coarse else n * (n - 1) for n in shape)
    if constraints * size > MAX_CORRELATED_LP_ENTRIES:
        kind = "coarse correlated" if coarse else "correlated"
        raise SolverError(
            f"the {kind}-equilibrium LP of game {game_label(game)} has {size} variables and {constraints} "
            f"constraints ({constraints * size * 8 / 2**30:.1f} GiB dense); at most {MAX_CORRELATED_LP_ENTRIES} "
            "entries are solved" + ("" if coarse else " (the coarse correlated LP, --coarse, has far fewer constraints)")
        )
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
    mu = clean_distribution(result.x).reshape(shape)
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
