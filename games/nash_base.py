"""What the Nash solvers share: their result types and fast arithmetic on mixed profiles.

`games.nash` (the front door, `solve_nash`), `games.nash_lp` (scipy HiGHS), `games.nash_gambit`
(pygambit) and `games.nash_dynamics` (learning dynamics) build on this module. The profile
arithmetic here skips validation: it serves profiles the solvers built themselves
(`NormalFormGame.expected_payoffs` validates profiles that come from outside).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from games.errors import SolverError
from games.normal_form import NormalFormGame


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


# --- input and profile arithmetic -------------------------------------------------------------


def as_game(game: Any) -> NormalFormGame:
    """A NormalFormGame from a game or from a payoff array [N, A_0, ..., A_{N-1}] (PayoffError if invalid)."""
    if isinstance(game, NormalFormGame):
        return game
    return NormalFormGame(game)


def game_label(game: NormalFormGame) -> str:
    """How a game is named in messages: its name quoted, or "(unnamed)"."""
    return repr(game.name) if game.name else "(unnamed)"


def payoff_scale(game: NormalFormGame) -> float:
    """The payoff range (max - min), 1 for a constant game: the unit in which tolerances are set."""
    span = float(game.payoffs.max() - game.payoffs.min())
    return span if span > 0 else 1.0


def clean_distribution(vector: np.ndarray) -> np.ndarray:
    """Clip the round-off negatives (-1e-16) LP solvers return and renormalise to sum 1."""
    vector = np.clip(np.asarray(vector, dtype=np.float64), 0.0, None)
    total = vector.sum()
    if total <= 0:
        raise SolverError("the solver returned a probability vector with no positive entry")
    return vector / total


def deviation_values(payoffs: np.ndarray, strategies: Sequence[np.ndarray], player: int) -> np.ndarray:
    """Payoff of each pure action of `player` against the others' mixed strategies."""
    if len(strategies) == 2:  # the common case: one matrix-vector product, no general contraction
        return payoffs[0] @ strategies[1] if player == 0 else strategies[0] @ payoffs[1]
    values = payoffs[player]
    # Contract from the last axis so that the remaining axis numbers stay valid.
    for q in reversed(range(len(strategies))):
        if q != player:
            values = np.tensordot(values, strategies[q], axes=([q], [0]))
    return values


def expected_values(payoffs: np.ndarray, strategies: Sequence[np.ndarray]) -> np.ndarray:
    """Expected payoff of every player under a product of mixed strategies -> [N]."""
    if len(strategies) == 2:
        x, y = strategies
        return np.array([x @ payoffs[0] @ y, x @ payoffs[1] @ y])
    values = payoffs
    for p in reversed(range(len(strategies))):
        values = np.tensordot(values, strategies[p], axes=([p + 1], [0]))
    return np.asarray(values, dtype=np.float64)


def uniform_profile(game: NormalFormGame) -> list[np.ndarray]:
    """Every player's uniform mixed strategy."""
    return [np.full(n, 1.0 / n) for n in game.num_actions]


def profile_nash_conv(game: NormalFormGame, strategies: Sequence[np.ndarray]) -> float:
    """NashConv without validation, for profiles the solvers built themselves."""
    values = expected_values(game.payoffs, strategies)
    return float(
        sum(deviation_values(game.payoffs, strategies, p).max() - values[p] for p in range(game.num_players))
    )


def make_equilibrium(game: NormalFormGame, strategies: Sequence[np.ndarray]) -> Equilibrium:
    """An `Equilibrium` of cleaned `strategies` with every player's expected payoff."""
    strategies = [clean_distribution(s) for s in strategies]
    # "+ 0.0" turns the -0.0 of round-off into 0.0, which reads better in tables and JSON.
    return Equilibrium(strategies, [float(v) + 0.0 for v in expected_values(game.payoffs, strategies)])


def check_iterations(iterations: Any) -> None:
    """Raise `SolverError` unless `iterations` is a positive integer."""
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise SolverError(f"iterations must be a positive integer, got {iterations!r}")
