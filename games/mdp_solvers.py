"""Dynamic programming on finite MDPs (seed A13.110–A13.116, A13.188–A13.192): evaluation, policy and value iteration, GPI, soft DP.

An MDP is a one-player `games.markov_model.MarkovGame` (A13.13; `games.mdp` builds gymnasium's
toy-text tasks): p(s' | s, a) = ``transitions[s, a, s']``, r(s, a) = ``rewards[0, s, a]``, γ =
``gamma``. Terminal states are absorbing and pay nothing (A13.25), so their value is 0 and every
method leaves them at 0. A state may offer only some actions (``action_masks[0]``): maximisations
run over the legal actions only, so an illegal action is never chosen, and a policy given as input
must put no probability on one (`games.markov_solvers.check_profile`).

Every sweep is synchronous — the "two-array" form in which the reference writes its algorithms —
and vectorised over all states and actions: the backups are ``r + γ P V`` on whole arrays.

- `policy_evaluation`: iterative policy evaluation, Algorithm 6 (A13.114): V_{k+1} = B_π V_k
  with the Bellman expectation operator B_π (A13.110, A13.111), from V_0 = 0, until the
  reference's stopping rule max_s |V_{k+1}(s) − V_k(s)| < θ. For γ < 1, B_π is a γ-contraction in
  the sup norm (A13.112), so the iterates converge to V^π (Banach, A13.109); for γ = 1 they do when
  π ends every episode (A13.113 for a bounded horizon).
- `exact_policy_evaluation`: the linear solve of the Bellman expectation equation
  (I − γ P_π) V = r_π on the live states (A13.110).
- `value_iteration`: A13.115: V_{k+1}(s) = max_a [r(s, a) + γ Σ_s' p(s'|s, a) V_k(s')], the same
  stopping rule, then the greedy policy of the last V.
- `policy_iteration`: Algorithm 8 (A13.116): evaluate π_k (exactly, or iteratively with threshold
  θ), improve greedily with Q^{π_k}, stop when π_{k+1} ≡ π_k. The greedy step keeps π_k's action
  unless another is better by more than a rounding tolerance, so ties cannot make it cycle.
- `modified_policy_iteration`: generalised policy iteration, Algorithm 9 (A13.116): N sweeps of
  B_π per greedy improvement (N = 1 is value iteration, N → ∞ policy iteration), stopped by the
  value criterion max_s |T V(s) − V(s)| < θ with T the Bellman optimality operator.

Maximum-entropy DP at temperature α (A13.188–A13.192): `soft_policy_evaluation` (the linear
solve with the reward r_π + α H(π)), `soft_value_iteration` (the log-sum-exp backup
V(s) = α log Σ_a exp(Q(s, a)/α)) and `soft_policy_iteration` (exact soft evaluation, then the
Boltzmann improvement π ∝ exp(Q_soft/α)); their policies are the Boltzmann policies of their
soft Q, and as α → 0 they tend to the hard methods' values and greedy policies.

Each returns an `MDPSolution` with its sweeps (full Bellman backups over the states), iterations
(evaluations for policy iteration, improvements for modified policy iteration) and the Bellman
residual max_s |T V − V| of the values it returns (B_π for the evaluations, T for the rest).
For γ < 1 the residual bounds the error: |V − V^π| ≤ residual / (1 − γ), the same for V*.

γ = 1 (the undiscounted episodic tasks): values are finite only where the policy ends episodes or
earns nothing while it does not. `exact_policy_evaluation` gives value 0 to the states from which
π never reaches a terminal state when they pay nothing there, and raises `SolverError` when they
pay something; the iterative methods raise `SolverError` when they do not settle within their
sweep limit. Policy iteration starts by default from the uniform policy, which ends the episodes
of every task in `games.mdp`. With γ = 1 the optimality operator can have more than one fixed
point where a policy can stay among live states forever earning nothing (FrozenLake: V = 1 on
every live state is one), so value iteration is only sure to reach V* from V_0 = 0, its default.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from games.errors import SolverError
from games.markov_solvers import check_profile, uniform_profile

METHODS = ("value-iteration", "policy-iteration", "modified-policy-iteration", "policy-evaluation")
DEFAULT_THETA = 1e-10
DEFAULT_MAX_SWEEPS = 100_000
DEFAULT_SWEEPS_PER_IMPROVEMENT = 5
# Q-values within this (relative) distance of the best count as tied: the greedy step then keeps
# the current action, or takes the lowest-numbered one, instead of following rounding noise.
_TIE = 1e-10


@dataclass(frozen=True)
class MDPSolution:
    """What a dynamic-programming method returns (module docstring)."""

    method: str
    values: np.ndarray  # [S]; 0 at terminal states
    policy: np.ndarray  # [S, A] probabilities; uniform over the legal actions at terminal states
    q: np.ndarray  # [S, A] = r + γ P V; NaN at illegal actions, 0 at terminal states
    gamma: float
    sweeps: int
    iterations: int
    residual: float  # max_s |T V − V| (B_π for the evaluations) of `values`
    theta: float | None  # the stopping threshold (None for the linear solve)
    terminal: np.ndarray = field(repr=False)  # [S] booleans

    @property
    def error_bound(self) -> float:
        """Sup-norm bound residual / (1 − γ) on the distance of `values` from V^π (evaluations) or V*; inf for γ = 1."""
        return self.residual / (1.0 - self.gamma) if self.gamma < 1.0 else math.inf

    @property
    def actions(self) -> np.ndarray:
        """[S]: the most probable action in each state (the lowest on ties); −1 at terminal states."""
        return np.where(self.terminal, -1, np.argmax(self.policy, axis=1))

    def value(self, distribution: Any) -> float:
        """The expected value when the start state is drawn from `distribution` [S]."""
        return float(np.asarray(distribution, dtype=np.float64) @ self.values)


@dataclass(frozen=True)
class _MDP:
    P: np.ndarray  # [S, A, S]
    r: np.ndarray  # [S, A], 0 at illegal actions
    legal: np.ndarray  # [S, A]
    live: np.ndarray  # [S]
    gamma: float
    game: Any


def _mdp(game: Any) -> _MDP:
    players = getattr(game, "num_players", None)
    if players != 1:
        label = getattr(game, "name", None) or "unnamed"
        raise SolverError(
            f"Markov game {label!r} has {players} players: the MDP solvers need a one-player game "
            "(`marl eval markov` solves two-player zero-sum games)"
        )
    legal = np.asarray(game.action_masks[0], dtype=bool)
    r = np.where(legal, np.asarray(game.rewards[0], dtype=np.float64), 0.0)
    return _MDP(np.asarray(game.transitions, dtype=np.float64), r, legal, ~np.asarray(game.terminal, dtype=bool),
                float(game.gamma), game)


def _positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or value <= 0:
        raise SolverError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def _count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise SolverError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _label(m: _MDP) -> str:
    return getattr(m.game, "name", None) or "unnamed"


def _state(m: _MDP, s: int) -> str:
    return f"{m.game.state_names[s]!r} (index {s})"


# --- the Bellman operators ------------------------------------------------------------------------------


def _q(m: _MDP, values: np.ndarray) -> np.ndarray:
    """Q(s, a) = r(s, a) + γ Σ_s' p(s'|s, a) V(s') [S, A]."""
    return m.r + m.gamma * (m.P @ values)


def _best(m: _MDP, q: np.ndarray) -> np.ndarray:
    """max over legal actions [S], 0 at terminal states (the Bellman optimality backup T V)."""
    return np.where(m.live, np.where(m.legal, q, -np.inf).max(axis=1), 0.0)


def _greedy(m: _MDP, q: np.ndarray, current: np.ndarray | None = None) -> np.ndarray:
    """A greedy action per state [S]: `current` where it is tied with the best, else the lowest tied action."""
    masked = np.where(m.legal, q, -np.inf)
    best = masked.max(axis=1, keepdims=True)
    tied = masked >= best - _TIE * (1.0 + np.abs(best))
    choice = np.argmax(tied, axis=1)
    if current is not None:
        choice = np.where(tied[np.arange(len(choice)), current], current, choice)
    return choice


def _one_hot(m: _MDP, choice: np.ndarray) -> np.ndarray:
    policy = np.zeros(m.legal.shape)
    policy[np.arange(len(choice)), choice] = 1.0
    policy[~m.live] = m.legal[~m.live] / m.legal[~m.live].sum(axis=1, keepdims=True)
    return policy


def _chain(m: _MDP, policy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """r_π [S] and P_π [S, S] of a stationary policy [S, A]."""
    return (policy * m.r).sum(axis=1), np.einsum("sa,sat->st", policy, m.P)


def _backup(m: _MDP, r_pi: np.ndarray, p_pi: np.ndarray, values: np.ndarray) -> np.ndarray:
    """B_π V: the Bellman expectation backup (A13.111), 0 at terminal states."""
    return np.where(m.live, r_pi + m.gamma * (p_pi @ values), 0.0)


def _hint(m: _MDP) -> str:
    return "; with gamma = 1 the policy must end every episode (or earn nothing while it does not)" if m.gamma >= 1 else ""


def _iterate(m: _MDP, r_pi: np.ndarray, p_pi: np.ndarray, values: np.ndarray, theta: float, max_sweeps: int,
             what: str) -> tuple[np.ndarray, int]:
    """Sweeps of B_π from `values` until max |V_{k+1} − V_k| < θ -> (values, sweeps); SolverError past `max_sweeps`."""
    for sweep in range(1, max_sweeps + 1):
        new = _backup(m, r_pi, p_pi, values)
        delta = float(np.abs(new - values).max())
        values = new
        if not math.isfinite(delta):
            raise SolverError(f"{what} of {_label(m)!r} diverged{_hint(m)}")
        if delta < theta:
            return values, sweep
    raise SolverError(f"{what} of {_label(m)!r} did not reach theta {theta:g} within {max_sweeps} sweeps{_hint(m)}")


def _solve(m: _MDP, r_pi: np.ndarray, p_pi: np.ndarray) -> np.ndarray:
    """V^π from (I − γ P_π) V = r_π on the live states; V = 0 on terminal states and (γ = 1) on never-ending ones."""
    values = np.zeros(len(r_pi))
    solve = m.live.copy()
    if m.gamma >= 1.0:
        ends = ~m.live  # the states from which a terminal state is reached with positive probability
        while True:
            grown = ends | (p_pi[:, ends].sum(axis=1) > 0)
            if np.array_equal(grown, ends):
                break
            ends = grown
        never = m.live & ~ends
        paying = np.flatnonzero(never & (r_pi != 0))
        if paying.size:
            raise SolverError(
                f"with gamma = 1 the policy never ends an episode from state {_state(m, int(paying[0]))} of "
                f"{_label(m)!r} and earns {r_pi[paying[0]]:.6g} a step there, so its value is not finite"
            )
        solve &= ends
    index = np.flatnonzero(solve)
    if index.size:
        matrix = np.eye(index.size) - m.gamma * p_pi[np.ix_(index, index)]
        try:
            values[index] = np.linalg.solve(matrix, r_pi[index])
        except np.linalg.LinAlgError:
            raise SolverError(f"policy evaluation of {_label(m)!r} is singular (gamma {m.gamma:g})") from None
    return values


def _result(m: _MDP, method: str, values: np.ndarray, policy: np.ndarray, sweeps: int, iterations: int,
            theta: float | None, optimal: bool) -> MDPSolution:
    q = _q(m, values)
    if optimal:
        backed = _best(m, q)
    else:
        backed = np.where(m.live, (policy * np.where(m.legal, q, 0.0)).sum(axis=1), 0.0)
    residual = float(np.abs(backed - values).max())
    shown = np.where(m.legal, q, np.nan)
    shown[~m.live] = 0.0
    for array in (values, policy, shown):
        array.flags.writeable = False
    return MDPSolution(method=method, values=values, policy=policy, q=shown, gamma=m.gamma, sweeps=sweeps,
                       iterations=iterations, residual=residual, theta=theta, terminal=~m.live)


def _start(m: _MDP, values: Any) -> np.ndarray:
    if values is None:
        return np.zeros(m.live.shape)
    try:
        array = np.array(values, dtype=np.float64)
    except (TypeError, ValueError):
        array = np.full(1, np.nan)
    if array.shape != m.live.shape or not np.all(np.isfinite(array)):
        raise SolverError(f"initial values must be {m.live.size} finite numbers, one per state")
    return np.where(m.live, array, 0.0)


# --- the methods ----------------------------------------------------------------------------------------


def policy_evaluation(game: Any, policy: Any, theta: float = DEFAULT_THETA, max_sweeps: int = DEFAULT_MAX_SWEEPS,
                      initial_values: Any = None) -> MDPSolution:
    """Iterative policy evaluation (Algorithm 6, A13.114) of the stationary `policy` [S, A]."""
    m = _mdp(game)
    theta, max_sweeps = _positive(theta, "theta"), _count(max_sweeps, "max_sweeps")
    pi = check_profile(game, [policy])[0]
    r_pi, p_pi = _chain(m, pi)
    values, sweeps = _iterate(m, r_pi, p_pi, _start(m, initial_values), theta, max_sweeps, "policy evaluation")
    return _result(m, "policy-evaluation", values, pi, sweeps, sweeps, theta, optimal=False)


def exact_policy_evaluation(game: Any, policy: Any) -> MDPSolution:
    """V^π of the stationary `policy` [S, A] by one linear solve (A13.110); no sweeps."""
    m = _mdp(game)
    pi = check_profile(game, [policy])[0]
    return _result(m, "exact-policy-evaluation", _solve(m, *_chain(m, pi)), pi, 0, 0, None, optimal=False)


def value_iteration(game: Any, theta: float = DEFAULT_THETA, max_sweeps: int = DEFAULT_MAX_SWEEPS,
                    initial_values: Any = None) -> MDPSolution:
    """Value iteration (A13.115) from V_0 = 0 until max |V_{k+1} − V_k| < θ; the greedy policy of the last V."""
    m = _mdp(game)
    theta, max_sweeps = _positive(theta, "theta"), _count(max_sweeps, "max_sweeps")
    values = _start(m, initial_values)
    for sweep in range(1, max_sweeps + 1):
        new = _best(m, _q(m, values))
        delta = float(np.abs(new - values).max())
        values = new
        if not math.isfinite(delta):
            raise SolverError(f"value iteration of {_label(m)!r} diverged{_hint(m)}")
        if delta < theta:
            break
    else:
        raise SolverError(f"value iteration of {_label(m)!r} did not reach theta {theta:g} within {max_sweeps} sweeps"
                          f"{_hint(m)}")
    policy = _one_hot(m, _greedy(m, _q(m, values)))
    return _result(m, "value-iteration", values, policy, sweep, sweep, theta, optimal=True)


def policy_iteration(game: Any, policy: Any = None, evaluation: str = "exact", theta: float = DEFAULT_THETA,
                     max_iterations: int = 10_000, max_sweeps: int = DEFAULT_MAX_SWEEPS) -> MDPSolution:
    """Policy iteration (Algorithm 8, A13.116) from `policy` (default uniform) until the greedy policy is stable.

    `evaluation` "exact" solves each policy's values (`exact_policy_evaluation`); "iterative" runs
    Algorithm 6 with threshold `theta`, warm-started from the previous policy's values, and counts
    its sweeps.
    """
    m = _mdp(game)
    if evaluation not in ("exact", "iterative"):
        raise SolverError(f"evaluation must be 'exact' or 'iterative', got {evaluation!r}")
    theta, max_iterations = _positive(theta, "theta"), _count(max_iterations, "max_iterations")
    max_sweeps = _count(max_sweeps, "max_sweeps")
    pi = uniform_profile(game)[0] if policy is None else check_profile(game, [policy])[0]
    values = np.zeros(m.live.shape)
    # A deterministic starting policy is π_0 itself; a stochastic one (the uniform) is first improved.
    deterministic = bool(np.all(np.isclose(pi[m.live].max(axis=1), 1.0)))
    current: np.ndarray | None = np.argmax(pi, axis=1) if deterministic else None
    sweeps = 0
    for iteration in range(1, max_iterations + 1):
        r_pi, p_pi = _chain(m, pi)
        if evaluation == "exact":
            values = _solve(m, r_pi, p_pi)
        else:
            values, used = _iterate(m, r_pi, p_pi, values, theta, max_sweeps - sweeps, "policy evaluation")
            sweeps += used
        choice = _greedy(m, _q(m, values), current)
        if current is not None and np.array_equal(choice[m.live], current[m.live]):
            return _result(m, "policy-iteration", values, pi, sweeps, iteration,
                           theta if evaluation == "iterative" else None, optimal=True)
        current = choice
        pi = _one_hot(m, choice)
    raise SolverError(f"policy iteration of {_label(m)!r} did not settle within {max_iterations} policies")


def modified_policy_iteration(game: Any, k: int = DEFAULT_SWEEPS_PER_IMPROVEMENT, theta: float = DEFAULT_THETA,
                              max_sweeps: int = DEFAULT_MAX_SWEEPS) -> MDPSolution:
    """Generalised policy iteration (Algorithm 9, A13.116): `k` sweeps of B_π per greedy improvement.

    From V = 0 and its greedy policy; stops when max_s |T V − V| < θ after an evaluation, and
    returns that V with its greedy policy. `iterations` counts the improvements, `sweeps` the k per.
    """
    m = _mdp(game)
    k, theta, max_sweeps = _count(k, "k"), _positive(theta, "theta"), _count(max_sweeps, "max_sweeps")
    values = np.zeros(m.live.shape)
    q = _q(m, values)
    choice = _greedy(m, q)
    sweeps = iterations = 0
    states = np.arange(len(choice))
    while True:
        r_pi, p_pi = m.r[states, choice], m.P[states, choice]
        for _ in range(k):
            values = _backup(m, r_pi, p_pi, values)
        sweeps += k
        iterations += 1
        q = _q(m, values)
        residual = float(np.abs(_best(m, q) - values).max())
        if not math.isfinite(residual):
            raise SolverError(f"modified policy iteration of {_label(m)!r} diverged{_hint(m)}")
        choice = _greedy(m, q, choice)
        if residual < theta:
            break
        if sweeps + k > max_sweeps:
            raise SolverError(f"modified policy iteration of {_label(m)!r} did not reach theta {theta:g} within "
                              f"{max_sweeps} sweeps{_hint(m)}")
    return _result(m, "modified-policy-iteration", values, _one_hot(m, choice), sweeps, iterations, theta, optimal=True)


# --- maximum-entropy (soft) dynamic programming ----------------------------------------------------------


def _soft_backup(m: _MDP, q: np.ndarray, alpha: float) -> np.ndarray:
    """α log Σ_{legal a} exp(Q(s, a)/α) [S] (computed from the row maximum), 0 at terminal states."""
    masked = np.where(m.legal, q, -np.inf)
    top = masked.max(axis=1, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    soft = top[:, 0] + alpha * np.log(np.where(m.legal, np.exp((masked - top) / alpha), 0.0).sum(axis=1))
    return np.where(m.live, soft, 0.0)


def _boltzmann(m: _MDP, q: np.ndarray, alpha: float) -> np.ndarray:
    """π(a|s) ∝ exp(Q(s, a)/α) over the legal actions (A13.192); uniform over them at terminal states."""
    masked = np.where(m.legal, q, -np.inf)
    weights = np.where(m.legal, np.exp((masked - masked.max(axis=1, keepdims=True)) / alpha), 0.0)
    policy = weights / weights.sum(axis=1, keepdims=True)
    policy[~m.live] = m.legal[~m.live] / m.legal[~m.live].sum(axis=1, keepdims=True)
    return policy


def _entropy(policy: np.ndarray) -> np.ndarray:
    """H(π(·|s)) = −Σ_a π log π [S], with 0 log 0 = 0 (A13.187)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return -np.where(policy > 0, policy * np.log(policy), 0.0).sum(axis=1)


def _soft_result(m: _MDP, method: str, values: np.ndarray, policy: np.ndarray, alpha: float, sweeps: int,
                 iterations: int, theta: float | None, optimal: bool) -> MDPSolution:
    q = _q(m, values)
    if optimal:
        backed = _soft_backup(m, q, alpha)
    else:
        backed = np.where(m.live, (policy * np.where(m.legal, q, 0.0)).sum(axis=1) + alpha * _entropy(policy), 0.0)
    shown = np.where(m.legal, q, np.nan)
    shown[~m.live] = 0.0
    for array in (values, policy, shown):
        array.flags.writeable = False
    return MDPSolution(method=method, values=values, policy=policy, q=shown, gamma=m.gamma, sweeps=sweeps,
                       iterations=iterations, residual=float(np.abs(backed - values).max()), theta=theta,
                       terminal=~m.live)


def soft_policy_evaluation(game: Any, policy: Any, temperature: float) -> MDPSolution:
    """V^π_soft of a stationary `policy` [S, A] at temperature α (A13.189–A13.191), by the linear solve.

    The soft Bellman expectation equation V(s) = Σ_a π(a|s) [r(s, a) − α log π(a|s)] + γ Σ p V is
    the ordinary one with the reward r_π(s) + α H(π(·|s)), so `exact_policy_evaluation`'s solve
    applies; ``q`` holds Q_soft(s, a) = r + γ P V (A13.189's (6.9)).
    """
    m = _mdp(game)
    alpha = _positive(temperature, "temperature")
    pi = check_profile(game, [policy])[0]
    r_pi, p_pi = _chain(m, pi)
    values = _solve(m, r_pi + alpha * _entropy(pi), p_pi)
    return _soft_result(m, "soft-policy-evaluation", values, pi, alpha, 0, 1, None, optimal=False)


def soft_value_iteration(game: Any, temperature: float, theta: float = DEFAULT_THETA,
                         max_sweeps: int = DEFAULT_MAX_SWEEPS) -> MDPSolution:
    """V_{k+1}(s) = α log Σ_a exp([r(s, a) + γ Σ p V_k](s, a)/α) until max |V_{k+1} − V_k| < θ; π ∝ exp(Q/α).

    The soft Bellman optimality operator is a γ-contraction like the hard one, whose max it
    replaces by the log-sum-exp; as α → 0 it tends to value iteration (A13.115).
    """
    m = _mdp(game)
    alpha = _positive(temperature, "temperature")
    theta = _positive(theta, "theta")
    values = np.zeros(m.live.shape)
    for sweep in range(1, _count(max_sweeps, "max_sweeps") + 1):
        new = _soft_backup(m, _q(m, values), alpha)
        delta = float(np.abs(new - values).max())
        values = new
        if not math.isfinite(delta):
            raise SolverError(f"soft value iteration of {_label(m)!r} diverged{_hint(m)}")
        if delta < theta:
            return _soft_result(m, "soft-value-iteration", values, _boltzmann(m, _q(m, values), alpha), alpha,
                                sweep, sweep, theta, optimal=True)
    raise SolverError(f"soft value iteration of {_label(m)!r} did not reach theta {theta:g} within {max_sweeps} "
                      f"sweeps{_hint(m)}")


def soft_policy_iteration(game: Any, temperature: float, theta: float = DEFAULT_THETA,
                          max_iterations: int = 10_000) -> MDPSolution:
    """Soft policy iteration (A13.191, A13.192): soft-evaluate π_k exactly, π_{k+1} ∝ exp(Q_soft^{π_k}/α).

    Starts from the uniform policy; stops when max |π_{k+1} − π_k| < θ. Each improvement raises
    V_soft in every state (A13.192), and the fixed point is the soft-optimal policy.
    """
    m = _mdp(game)
    alpha = _positive(temperature, "temperature")
    theta = _positive(theta, "theta")
    policy = m.legal / m.legal.sum(axis=1, keepdims=True)
    for iteration in range(1, _count(max_iterations, "max_iterations") + 1):
        r_pi, p_pi = _chain(m, policy)
        values = _solve(m, r_pi + alpha * _entropy(policy), p_pi)
        improved = _boltzmann(m, _q(m, values), alpha)
        change = float(np.abs(improved - policy).max())
        policy = improved
        if change < theta:
            r_pi, p_pi = _chain(m, policy)
            values = _solve(m, r_pi + alpha * _entropy(policy), p_pi)
            return _soft_result(m, "soft-policy-iteration", values, policy, alpha, iteration + 1, iteration, theta,
                                optimal=True)
    raise SolverError(f"soft policy iteration of {_label(m)!r} did not settle within {max_iterations} improvements")


def solve_mdp(game: Any, method: str = "value-iteration", *, theta: float = DEFAULT_THETA,
              k: int = DEFAULT_SWEEPS_PER_IMPROVEMENT, policy: Any = None,
              temperature: float | None = None) -> MDPSolution:
    """Run one of `METHODS`; "policy-evaluation" evaluates `policy` (default uniform over the legal actions).

    With a `temperature` α, the maximum-entropy (soft) version of the method at that α:
    `soft_value_iteration`, `soft_policy_iteration`, `soft_policy_evaluation`
    (modified policy iteration has none).
    """
    if temperature is not None:
        if method == "value-iteration":
            return soft_value_iteration(game, temperature, theta)
        if method == "policy-iteration":
            return soft_policy_iteration(game, temperature, theta)
        if method == "policy-evaluation":
            _mdp(game)
            return soft_policy_evaluation(game, uniform_profile(game)[0] if policy is None else policy, temperature)
        raise SolverError(f"method {method!r} has no soft version (soft: value-iteration, policy-iteration, "
                          "policy-evaluation)")
    if method == "value-iteration":
        return value_iteration(game, theta)
    if method == "policy-iteration":
        return policy_iteration(game)
    if method == "modified-policy-iteration":
        return modified_policy_iteration(game, k, theta)
    if method == "policy-evaluation":
        _mdp(game)  # a one-player game, before its uniform policy is made
        return policy_evaluation(game, uniform_profile(game)[0] if policy is None else policy, theta)
    raise SolverError(f"unknown method {method!r} (valid: {', '.join(METHODS)})")


__all__ = [
    "METHODS", "MDPSolution", "exact_policy_evaluation", "modified_policy_iteration", "policy_evaluation",
    "policy_iteration", "soft_policy_evaluation", "soft_policy_iteration", "soft_value_iteration", "solve_mdp",
    "value_iteration",
]
