"""PSRO meta-solvers: the payoff table (the empirical game) -> one distribution per population over its members.

Policy-Space Response Oracles (Lanctot et al. 2017) grows each population by a best response to
the opponents' *meta-strategy*, which a meta-solver computes from the payoff table. With
"uniform" PSRO is fictitious play over the population (fictitious self-play), with "nash" it is
the double oracle; seed A13.262 describes the same loop as self-play against a mixture of past
policies, and A13.260 the Nash equilibrium it targets. "prd" is projected replicator dynamics
(Lanctot et al. 2017), "alpharank" the alpha-rank meta-solver (Muller et al. 2020).

Each meta-solver is a function ``(payoffs, copies, shared, config) -> [weights per population]``
registered under its name with `meta_solver`; `solve_meta_game` looks it up. `payoffs` is the
complete table [N, n_0, ..., n_{N-1}]; with `shared` every seat holds the same population (a
symmetric game) and one distribution is returned; `copies` are the members' multiplicities
(fictitious play's empirical counts); `config` is the league config, whose section of the same
name holds the meta-solver's options.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from league.errors import LeagueError

MetaSolver = Callable[[np.ndarray, Sequence[np.ndarray], bool, Any], list[np.ndarray]]

# name -> meta-solver, in the order the config lists them.
META_SOLVERS: dict[str, MetaSolver] = {}

# Relative tolerance (of the payoff range) under which a meta-game counts as constant-sum.
_CONSTANT_SUM_TOL = 1e-9


def meta_solver(name: str) -> Callable[[MetaSolver], MetaSolver]:
    """Register the decorated function as the meta-solver `name`."""

    def register(function: MetaSolver) -> MetaSolver:
        if name in META_SOLVERS:
            raise LeagueError(f"meta-solver {name!r} is registered twice")
        META_SOLVERS[name] = function
        return function

    return register


def solve_meta_game(name: str, payoffs: Any, copies: Sequence[np.ndarray], shared: bool, config: Any) -> list[np.ndarray]:
    """The meta-strategy of the meta-solver `name`: one distribution per population over its members."""
    solver = META_SOLVERS.get(name)
    if solver is None:
        raise LeagueError(f"unknown meta-solver {name!r} (choose from {', '.join(META_SOLVERS)})")
    return solver(np.asarray(payoffs, dtype=np.float64), copies, shared, config)


def _normalised(vector: Any) -> np.ndarray:
    vector = np.clip(np.asarray(vector, dtype=np.float64), 0.0, None)
    return vector / vector.sum()


def _constant_sum(payoffs: np.ndarray) -> bool:
    total = payoffs.sum(axis=0)
    scale = max(float(np.ptp(payoffs)), 1.0)
    return bool(np.ptp(total) <= _CONSTANT_SUM_TOL * scale)


@meta_solver("nash")
def nash(payoffs: np.ndarray, copies: Sequence[np.ndarray], shared: bool, config: Any) -> list[np.ndarray]:
    """A Nash equilibrium of the meta-game (`config.nash.method`); a symmetric one for a shared population."""
    from games.nash import solve_nash, zero_sum_lp

    if payoffs.shape[0] == 2 and _constant_sum(payoffs):
        # Constant-sum: the row player's maximin strategy against payoffs[0] is an equilibrium
        # strategy whatever the constant; one LP gives both sides.
        _, row, column = zero_sum_lp(payoffs[0])
        return [_normalised(row)] if shared else [_normalised(row), _normalised(column)]
    result = solve_nash(payoffs, method=config.nash.method, all_equilibria=shared)
    if not result.equilibria:
        raise LeagueError(f"the Nash meta-solver ({result.method}) found no equilibrium of the meta-game")
    if not shared:
        return [_normalised(s) for s in result.equilibria[0].strategies]
    for equilibrium in result.equilibria:
        first, second = equilibrium.strategies
        if np.allclose(first, second, atol=1e-9):
            return [_normalised(first)]
    raise LeagueError(
        "the Nash meta-solver found no symmetric equilibrium of the one-population meta-game; "
        "use league.populations: per_seat"
    )


@meta_solver("uniform")
def uniform(payoffs: np.ndarray, copies: Sequence[np.ndarray], shared: bool, config: Any) -> list[np.ndarray]:
    """Each member weighted by its copies: fictitious play's empirical distribution."""
    return [np.asarray(c, dtype=np.float64) / float(np.sum(c)) for c in copies]


@meta_solver("alpharank")
def alpharank(payoffs: np.ndarray, copies: Sequence[np.ndarray], shared: bool, config: Any) -> list[np.ndarray]:
    """Alpha-rank meta-strategy: per population, the marginal of the stationary distribution over profiles.

    This is the alpha-rank PSRO meta-solver of Muller et al. (2020) as OpenSpiel's PSRO uses it
    (marginals of the joint distribution); a one-population league ranks its members directly.
    """
    from games.alpharank import alpharank as rank

    tables = [payoffs[0]] if shared else [payoffs[p] for p in range(payoffs.shape[0])]
    result = rank(tables, alpha=config.alpharank.alpha, population_size=config.alpharank.population_size)
    pi = np.asarray(result.pi, dtype=np.float64)
    sizes = (payoffs.shape[1],) if shared else payoffs.shape[1:]
    marginals = [np.zeros(n) for n in sizes]
    for mass, profile in zip(pi, result.profiles):
        for population, member in enumerate(profile):
            marginals[population][member] += mass
    return [_normalised(m) for m in marginals]


@meta_solver("prd")
def prd(payoffs: np.ndarray, copies: Sequence[np.ndarray], shared: bool, config: Any) -> list[np.ndarray]:
    """Projected replicator dynamics from the uniform start, time-averaged (`config.prd`)."""
    from games.nash import replicator_dynamics

    result = replicator_dynamics(payoffs, config.prd.iterations, step=config.prd.step, projected=True, gamma=config.prd.gamma)
    # From the uniform start a symmetric game's two seats follow the same orbit.
    strategies = [_normalised(s) for s in result.strategies]
    return [strategies[0]] if shared else strategies
