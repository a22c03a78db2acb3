"""The Nash methods that run Gambit (pygambit): enumeration, Lemke-Howson, simplicial subdivision, gnm, logit.

Equilibrium enumeration (enummixed; enumpoly for more than two players), Lemke-Howson (lcp),
simplicial subdivision (simpdiv), the global Newton method (gnm) and the logit QRE path are
Gambit's; this module turns a `NormalFormGame` into a Gambit game, chooses exact or float
arithmetic, turns Gambit's profiles into `Equilibrium`s and checks the approximate methods'
answers by NashConv. pygambit is an optional extra (`pip install 'marl[gambit]'`): it is
imported inside the functions, and without it every method here raises a one-line SolverError
that names the extra.
"""

from __future__ import annotations

import itertools
from fractions import Fraction
from typing import Any, Sequence

import numpy as np

from games.errors import SolverError
from games.nash_base import (
    Equilibrium,
    NashResult,
    deviation_values,
    game_label,
    make_equilibrium,
    payoff_scale,
    profile_nash_conv,
)
from games.normal_form import NormalFormGame

# Gambit's exact rational arithmetic is used where it is cheap: integer payoffs in games up to
# 8x8, any payoffs up to 4x4. Rationals make degenerate games come out exactly (no near-duplicate
# vertices); floats are much faster on larger games.
_RATIONAL_INTEGER_CELLS = 64
_RATIONAL_ANY_CELLS = 16
# Gambit's approximate methods (simpdiv, gnm, logit) stop at a relative regret of 1e-7..1e-8;
# a returned point whose NashConv exceeds this fraction of the payoff range is not accepted.
APPROXIMATE_TOL = 1e-6
_GNM_RETRIES = 3
GAMBIT_EXTRA = "pip install 'marl[gambit]'"


# Vertex enumeration (enummixed) grows exponentially with the smaller player's action count, and
# enumpoly with the number of supports: past these sizes "enumerate" is refused before it starts.
MAX_ENUMERATE_ACTIONS = 30
MAX_ENUMPOLY_CELLS = 64


def gambit_available() -> bool:
    """True when pygambit can be imported (the `gambit` extra is installed)."""
    try:
        import pygambit  # noqa: F401
    except ImportError:
        return False
    return True


def _pygambit(method: str) -> Any:
    """The pygambit module, or a SolverError naming the extra that provides it."""
    try:
        import pygambit
    except ImportError:
        raise SolverError(
            f"Nash method {method!r} runs Gambit, which is not installed; it is an optional extra: {GAMBIT_EXTRA}"
        ) from None
    return pygambit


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


def _gambit_game(pygambit: Any, game: NormalFormGame) -> Any:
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
        equilibrium = make_equilibrium(game, strategies)
        if all(isinstance(x, Fraction) for row in exact for x in row):
            # A rational profile's payoffs are computed in rationals too, so an exact equilibrium
            # reports exact values (battle of the sexes: 6/5 -> 1.2, not float round-off's 1.2000000000000002).
            equilibrium.payoffs = _rational_expected_values(game.payoffs, exact)
        key = tuple(np.round(np.concatenate(equilibrium.strategies), 9))
        if key not in seen:
            seen.add(key)
            out.append(equilibrium)
    return out


def _run_gambit(method: str, game: NormalFormGame, call: Any, time_limit: float | None = None) -> list[Equilibrium]:
    """Run `call` (a pygambit solver returning a list of `Equilibrium`), its exceptions as SolverError.

    With a `time_limit` (seconds) the call runs in a forked child process that is killed when
    the limit passes: Gambit's path-following and subdivision loops run in C++ without returning
    to Python, so neither a signal handler nor a thread can stop them, and their running time is
    not bounded by the game's size (simpdiv can take minutes on a 10 x 10 game). The child sends
    back plain `Equilibrium` records over a pipe (pickle between this process and its own fork,
    nothing read from disk).
    """

    def run() -> tuple[str, Any]:
        try:
            return "ok", call()
        except (RuntimeError, ValueError, ArithmeticError) as error:
            return "error", f"gambit's {method} failed on game {game_label(game)}: {error}"

    if time_limit is None:
        kind, value = run()
    else:
        kind, value = _in_child(run, time_limit, method, game)
    if kind == "error":
        raise SolverError(value)
    return value


def _in_child(run: Any, time_limit: float, method: str, game: NormalFormGame) -> tuple[str, Any]:
    """`run()` in a forked child, killed after `time_limit` seconds (SolverError then, or if it dies)."""
    import multiprocessing

    context = multiprocessing.get_context("fork")
    receiver, sender = context.Pipe(duplex=False)

    def child() -> None:
        sender.send(run())

    process = context.Process(target=child, daemon=True)
    process.start()
    sender.close()
    try:
        if not receiver.poll(time_limit):
            raise SolverError(
                f"gambit's {method} did not finish within {time_limit:g} s on game {game_label(game)} "
                f"({list(game.num_actions)} actions); raise the time limit or try another method"
            )
        try:
            return receiver.recv()
        except EOFError:
            raise SolverError(f"gambit's {method} died on game {game_label(game)} (exit code {process.exitcode})") from None
    finally:
        if process.is_alive():
            process.kill()
        process.join()
        receiver.close()


def _degenerate_at(game: NormalFormGame, equilibria: Sequence[Equilibrium]) -> bool:
    """True when some listed equilibrium shows the bimatrix game is degenerate.

    A bimatrix game is nondegenerate when no mixed strategy with support size k has more than k
    pure best responses; an equilibrium where a player has more pure best responses than the
    opponent's support size is a witness of degeneracy.
    """
    tol = 1e-9 * payoff_scale(game)
    for e in equilibria:
        for p in range(2):
            values = deviation_values(game.payoffs, e.strategies, p)
            best_responses = int(np.sum(values >= values.max() - tol))
            if best_responses > int(np.sum(e.strategies[1 - p] > 1e-12)):
                return True
    return False


def enumerate_equilibria(game: NormalFormGame, rational: bool | None, time_limit: float | None = None) -> NashResult:
    """The "enumerate" method: every extreme equilibrium (gambit enummixed; enumpoly for N > 2)."""
    smallest = min(game.num_actions)
    cells = int(np.prod(game.num_actions))
    if (game.num_players == 2 and smallest > MAX_ENUMERATE_ACTIONS) or (game.num_players > 2 and cells > MAX_ENUMPOLY_CELLS):
        raise SolverError(
            f"enumeration is exponential in the game's size; game {game_label(game)} has {list(game.num_actions)} "
            f"actions (enumerated up to {MAX_ENUMERATE_ACTIONS} actions for the smaller player of a bimatrix game, "
            f"{MAX_ENUMPOLY_CELLS} joint actions for more players); use method "
            + ("lemke-howson or pure" if game.num_players == 2 else "gnm, logit or pure")
        )
    pygambit = _pygambit("enumerate")
    g = _gambit_game(pygambit, game)
    if game.num_players == 2:
        exact = _use_rational(game) if rational is None else rational
        equilibria = _run_gambit(
            "enummixed", game, lambda: _from_gambit(game, g, pygambit.nash.enummixed_solve(g, rational=exact).equilibria),
            time_limit,
        )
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
    equilibria = _run_gambit(
        "enumpoly",
        game,
        lambda: _from_gambit(game, g, pygambit.nash.enumpoly_solve(g, use_strategic=True, maxregret=1e-8).equilibria),
        time_limit,
    )
    note = (
        f"{len(equilibria)} equilibria from gambit enumpoly (every support profile, isolated equilibria "
        "on each); in degenerate games a component that is not isolated may be represented by some of "
        "its points only"
    )
    return NashResult("enumerate", True, equilibria, note)


def lemke_howson(
    game: NormalFormGame, all_equilibria: bool, rational: bool | None, time_limit: float | None = None
) -> NashResult:
    """The "lemke-howson" method (gambit lcp): one equilibrium, or every one reachable with `all_equilibria`."""
    if game.num_players != 2:
        raise SolverError(f"lemke-howson applies to two-player games; game {game_label(game)} has {game.num_players} players")
    pygambit = _pygambit("lemke-howson")
    g = _gambit_game(pygambit, game)
    exact = _use_rational(game) if rational is None else rational
    stop_after = None if all_equilibria else 1
    equilibria = _run_gambit(
        "lcp",
        game,
        lambda: _from_gambit(
            game, g, pygambit.nash.lcp_solve(g, rational=exact, use_strategic=True, stop_after=stop_after).equilibria
        ),
        time_limit,
    )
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
    tol = APPROXIMATE_TOL * payoff_scale(game)
    kept = [e for e in equilibria if profile_nash_conv(game, e.strategies) <= tol]
    return kept, len(equilibria) - len(kept)


def _dropped_note(dropped: int) -> str:
    return f"; {dropped} point(s) that failed the NashConv check were dropped" if dropped else ""


def simplicial(game: NormalFormGame, time_limit: float | None = None) -> NashResult:
    """The "simplicial" method: one approximate equilibrium by simplicial subdivision (gambit simpdiv)."""
    pygambit = _pygambit("simplicial")
    g = _gambit_game(pygambit, game)
    start = g.mixed_strategy_profile(rational=True)  # uniform
    found = _run_gambit("simpdiv", game, lambda: _from_gambit(game, g, pygambit.nash.simpdiv_solve(start).equilibria),
                        time_limit)
    equilibria, dropped = _verified(game, found)
    note = "one approximate equilibrium by simplicial subdivision from the uniform profile (gambit simpdiv)"
    return NashResult("simplicial", False, equilibria, note + _dropped_note(dropped))


def gnm(game: NormalFormGame, time_limit: float | None = None) -> NashResult:
    """The "gnm" method: equilibria on a global Newton path (gambit gnm), retried from random perturbations."""
    pygambit = _pygambit("gnm")
    g = _gambit_game(pygambit, game)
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
        found = _run_gambit(
            "gnm", game, lambda: _from_gambit(game, g, pygambit.nash.gnm_solve(perturbation).equilibria), time_limit
        )
        equilibria, bad = _verified(game, found)
        dropped += bad
        if equilibria:
            which = "the default perturbation" if attempt == 0 else f"random perturbation {attempt} (seed 0)"
            note = f"{len(equilibria)} equilibria on the global Newton path of {which} (gambit gnm)"
            return NashResult("gnm", False, equilibria, note + _dropped_note(dropped))
    raise SolverError(
        f"gambit's gnm found no equilibrium of game {game_label(game)} from {1 + _GNM_RETRIES} perturbations; "
        "try --method logit or simplicial"
    )


def logit(game: NormalFormGame, time_limit: float | None = None) -> NashResult:
    """The "logit" method: the limit of the logit quantal response path (gambit logit)."""
    pygambit = _pygambit("logit")
    g = _gambit_game(pygambit, game)
    found = _run_gambit(
        "logit", game, lambda: _from_gambit(game, g, pygambit.nash.logit_solve(g, use_strategic=True).equilibria),
        time_limit,
    )
    equilibria, dropped = _verified(game, found)
    note = "the limit of the principal branch of the logit quantal response correspondence (gambit logit)"
    return NashResult("logit", False, equilibria, note + _dropped_note(dropped))
