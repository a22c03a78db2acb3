"""Nash equilibria, (coarse) correlated equilibria and NashConv of normal-form games: the front door.

The solution concepts are those of seed A13.260 (Nash equilibrium: no player gains by a
unilateral deviation; correlated equilibrium) on the one-shot case of the Markov game of
A13.259. Self-play in two-player zero-sum games (A13.262) targets the minimax solution that
`zero_sum_lp` computes.

We use the field's libraries for everything that has one: the zero-sum LP and the (C)CE LP are
solved by scipy's HiGHS (`games.nash_lp`), and equilibrium enumeration, Lemke-Howson, simplicial
subdivision, the global Newton method and the logit QRE path are Gambit's (`games.nash_gambit`;
pygambit is the optional `gambit` extra, and those methods raise a one-line SolverError naming
it when it is absent).
Written here are only the pieces no library offers in a usable form: pure-equilibrium
enumeration (a few vectorised numpy lines, in this module), the learning dynamics
(`games.nash_dynamics`: regret matching, fictitious play, projected replicator dynamics) and
NashConv. `solve_nash` dispatches on the method; the result types and profile arithmetic are in
`games.nash_base`. Every public name of those modules that callers use is importable from here.
"""

from __future__ import annotations

import math

from typing import Any

import numpy as np

from games.errors import SolverError
from games.nash_base import (
    DynamicsResult,
    Equilibrium,
    NashResult,
    as_game,
    check_iterations,
    game_label,
    make_equilibrium,
    profile_nash_conv,
)
from games.nash_dynamics import fictitious_play, regret_matching, replicator_dynamics
from games.nash_gambit import (
    APPROXIMATE_TOL,
    GAMBIT_EXTRA,
    enumerate_equilibria,
    gambit_available,
    gnm,
    lemke_howson,
    logit,
    simplicial,
)
from games.nash_lp import correlated_equilibrium, correlated_gains, is_constant_sum, lp_equilibrium, zero_sum_lp
from games.nash_methods import DEFAULT_ITERATIONS, EXACT_METHODS, ITERATIVE_METHODS, METHODS
from games.normal_form import NormalFormGame
from games.types import ExploitabilityResult

__all__ = [
    "APPROXIMATE_TOL",
    "DEFAULT_ITERATIONS",
    "EXACT_METHODS",
    "ITERATIVE_METHODS",
    "METHODS",
    "DynamicsResult",
    "Equilibrium",
    "NashResult",
    "as_game",
    "correlated_equilibrium",
    "correlated_gains",
    "fictitious_play",
    "gambit_available",
    "nash_conv",
    "pure_equilibria",
    "regret_matching",
    "replicator_dynamics",
    "solve_nash",
    "zero_sum_lp",
]

# `auto` enumerates bimatrix games up to this many joint actions (enummixed is exponential in
# the worst case; 10x10 random games take milliseconds), above it Lemke-Howson finds one.
_AUTO_ENUMERATE_CELLS = 100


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


# --- the front door ----------------------------------------------------------------------------------------


def solve_nash(
    game: Any,
    method: str = "auto",
    all_equilibria: bool = False,
    iterations: int | None = None,
    rational: bool | None = None,
    time_limit: float | None = None,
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
      (enumpoly when `all_equilibria` and the game is small). Without Gambit (the `gambit` extra)
      auto uses the LP for two-player constant-sum games, `all_equilibria` or not (one pair,
      marked incomplete), and raises SolverError for every other game: no exact method for
      general-sum games works without Gambit ("pure" and the iterative methods still do).

    `rational` forces gambit's exact (True) or floating-point (False) arithmetic; by default
    exact arithmetic is used for small games. `time_limit` (seconds) bounds each Gambit call:
    it then runs in a child process that is killed at the limit (SolverError); by default the
    call runs here, unbounded.
    """
    game = as_game(game)
    if method not in METHODS:
        raise SolverError(f"unknown Nash method {method!r}; the methods are {', '.join(METHODS)}")
    if iterations is not None:
        check_iterations(iterations)
    if time_limit is not None and not (isinstance(time_limit, (int, float)) and not isinstance(time_limit, bool)
                                       and math.isfinite(time_limit) and time_limit > 0):
        raise SolverError(f"time_limit must be a positive number of seconds, got {time_limit!r}")
    if method == "auto":
        return _auto(game, all_equilibria, rational, time_limit)
    if method == "lp":
        return lp_equilibrium(game)
    if method == "enumerate":
        return enumerate_equilibria(game, rational, time_limit)
    if method == "lemke-howson":
        return lemke_howson(game, all_equilibria, rational, time_limit)
    if method == "simplicial":
        return simplicial(game, time_limit)
    if method == "gnm":
        return gnm(game, time_limit)
    if method == "logit":
        return logit(game, time_limit)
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
    average = make_equilibrium(game, dynamics.strategies)
    last = make_equilibrium(game, dynamics.last_strategies)
    average_gap = profile_nash_conv(game, average.strategies)
    last_gap = profile_nash_conv(game, last.strategies)
    if last_gap < average_gap:
        chosen, gap, which = last, last_gap, "last iterate"
    else:
        chosen, gap, which = average, average_gap, "time-averaged profile"
    note = f"{which} after {steps} iterations of {method}; NashConv {gap:.3g} (approximate)"
    return NashResult(method, False, [chosen], note)


def _auto(game: NormalFormGame, all_equilibria: bool, rational: bool | None, time_limit: float | None) -> NashResult:
    cells = int(np.prod(game.num_actions))
    if not gambit_available():
        return _auto_without_gambit(game, all_equilibria)
    if game.num_players == 2:
        if is_constant_sum(game) and not all_equilibria:
            result = lp_equilibrium(game)
        elif cells <= _AUTO_ENUMERATE_CELLS:
            result = enumerate_equilibria(game, rational, time_limit)
            if not all_equilibria and len(result.equilibria) > 1:
                result = NashResult(
                    "enumerate",
                    False,
                    result.equilibria[:1],
                    f"the first of {len(result.equilibria)} equilibria found by enumeration (ask for all to list them)",
                )
        else:
            result = lemke_howson(game, all_equilibria, rational, time_limit)
    elif all_equilibria and cells <= 64:
        result = enumerate_equilibria(game, rational, time_limit)
    else:
        try:
            result = gnm(game, time_limit)
        except SolverError:
            result = logit(game, time_limit)
        if not result.equilibria:
            result = logit(game, time_limit)
    return NashResult(result.method, result.complete, result.equilibria, f"auto: {result.note}")


def _auto_without_gambit(game: NormalFormGame, all_equilibria: bool) -> NashResult:
    """`auto` when pygambit is absent: the LP where the game is two-player constant-sum, else SolverError."""
    if not is_constant_sum(game):
        kind = "general-sum" if game.num_players == 2 else f"{game.num_players}-player"
        raise SolverError(
            f"auto: a Nash equilibrium of the {kind} game {game_label(game)} needs Gambit, an optional extra "
            f"({GAMBIT_EXTRA}); without it use method pure, regret-matching, fictitious-play or replicator"
        )
    result = lp_equilibrium(game)
    note = result.note
    if all_equilibria:
        note += f"; listing every equilibrium needs Gambit ({GAMBIT_EXTRA})"
    return NashResult(result.method, False, result.equilibria, f"auto: {note}")
