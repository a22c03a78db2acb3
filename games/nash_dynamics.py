"""Learning dynamics on normal-form games: regret matching, fictitious play, projected replicator dynamics.

Each runs in self-play for a given number of iterations and returns a `DynamicsResult` with the
time-averaged and the last strategies; `games.nash.solve_nash` reports whichever is closer to
equilibrium for its iterative methods. The replicator dynamics are the PSRO meta-solver of
Lanctot et al. (2017).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from games.errors import SolverError
from games.nash_base import (
    DynamicsResult,
    as_game,
    check_iterations,
    clean_distribution,
    deviation_values,
    expected_values,
    payoff_scale,
    uniform_profile,
)


def regret_matching(game: Any, iterations: int, rng: np.random.Generator | None = None) -> DynamicsResult:
    """Regret matching (Hart & Mas-Colell 2000) in self-play: each player plays its positive regrets.

    Without `rng` every player updates its regrets with the expected payoffs of all its actions
    against the others' current mixed strategies (deterministic); with `rng` the players sample
    actions and update with realised payoffs (the original procedure). The average joint play
    (`joint`) converges to the set of coarse correlated equilibria; in two-player zero-sum games
    the average strategies (`strategies`) converge to a Nash equilibrium.
    """
    game = as_game(game)
    check_iterations(iterations)
    n = game.num_players
    regrets = [np.zeros(a) for a in game.num_actions]
    strategy_sums = [np.zeros(a) for a in game.num_actions]
    joint_sum = np.zeros(game.num_actions)
    strategies = uniform_profile(game)
    for _ in range(iterations):
        strategies = [_regret_matching_strategy(r) for r in regrets]
        if rng is None:
            values = expected_values(game.payoffs, strategies)
            for p in range(n):
                regrets[p] += deviation_values(game.payoffs, strategies, p) - values[p]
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
    check_iterations(iterations)
    averages = uniform_profile(game)
    last = averages
    for t in range(1, iterations + 1):
        last = [np.eye(game.num_actions[p])[int(np.argmax(deviation_values(game.payoffs, averages, p)))] for p in range(game.num_players)]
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
    check_iterations(iterations)
    if not (np.isfinite(step) and step > 0):
        raise SolverError(f"step must be a positive number, got {step!r}")
    if not (np.isfinite(gamma) and 0 <= gamma < 1):
        raise SolverError(f"gamma must be in [0, 1), got {gamma!r}")
    payoffs = game.payoffs / payoff_scale(game)
    if initial is None:
        strategies = uniform_profile(game)
    else:
        game.expected_payoffs(initial)  # validates the profile (PolicyError naming the player)
        strategies = [clean_distribution(np.asarray(s, dtype=np.float64)) for s in initial]
    floors = [gamma / n if projected else 0.0 for n in game.num_actions]
    sums = [np.zeros(n) for n in game.num_actions]
    for _ in range(iterations):
        updated = []
        for p in range(game.num_players):
            u = deviation_values(payoffs, strategies, p)
            x = strategies[p] + step * strategies[p] * (u - strategies[p] @ u)
            updated.append(project_floored_simplex(x, floors[p]) if projected else clean_distribution(x))
        strategies = updated
        for p in range(game.num_players):
            sums[p] += strategies[p]
    return DynamicsResult(
        strategies=[s / iterations for s in sums], last_strategies=strategies, iterations=iterations
    )


def project_floored_simplex(x: np.ndarray, floor: float) -> np.ndarray:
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
