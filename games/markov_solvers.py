"""Exact solution of tabular Markov games (seed A13.259): Shapley value iteration, best responses, NashConv.

A Markov (stochastic) game is (N, S, A, P, R, γ) (A13.259). Here it is a `games.markov.MarkovGame`:
``transitions [S, A_1..A_N, S]``, ``rewards [N, S, A_1..A_N]``, ``gamma``, ``initial [S]`` and
absorbing ``terminal`` states that pay nothing (their value is 0).

- `shapley_value_iteration`: for two-player zero-sum games, value iteration (A13.115) whose
  greedification step is the value of a matrix game (Shapley 1953): V(s) ← val(R_0[s] + γ Σ P V).
  The Shapley operator is a γ-contraction in the sup norm (A13.111, A13.112), so by Banach's theorem
  (A13.109) it converges to V*, and each state's maximin strategy is a stationary equilibrium
  strategy of the antagonistic game (A13.262).
- `best_response_values`: with the other players' stationary strategies fixed, a player faces an
  MDP (A13.13); value iteration (A13.115) followed by exact policy iteration (A13.116).
- `evaluate_profile`: exact policy evaluation (A13.110), a linear solve of (I − γ P_π) V = r_π.
- `markov_nash_conv`: NashConv = Σ_p (BR value_p − value_p) at the initial distribution (A13.260).

State-dependent action sets: a strategy is still a table [S, A_p] over the player's largest action
set, with zero probability on the actions a state does not offer (`action_masks`); each state's
matrix game is solved on its own legal rows and columns, best responses maximise over legal
actions only, and uniform strategies are uniform over the legal actions.
"""

from __future__ import annotations

import math
import string
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from games.errors import PolicyError, SolverError
from games.types import ExploitabilityResult

# Strategy entries below this are treated as outside the support when a matrix game's support is
# remembered for the next iteration (the support decides which linear system is solved).
_SUPPORT_TOLERANCE = 1e-9
_PROB_TOLERANCE = 1e-6


@dataclass(frozen=True)
class MarkovSolution:
    """Shapley value iteration's result: player 0's state values and both players' maximin strategies."""

    values: np.ndarray  # [S], player 0's value (player 1's is its negative); 0 at terminal states
    policies: list[np.ndarray]  # per player [S, A_p]; uniform at terminal states
    iterations: int
    error_bound: float  # sup-norm bound on |values - V*|
    converged: bool  # always True: a run that does not converge raises SolverError
    lp_calls: int = 0  # matrix games that needed the LP (the rest were certified from old supports)

    def value(self, distribution: np.ndarray) -> float:
        """Player 0's expected value when the start state is drawn from `distribution`."""
        return float(np.asarray(distribution, dtype=np.float64) @ self.values)


# --------------------------------------------------------------------------- matrix games in bulk


class _MatrixGameBatch:
    """Values and optimal strategies of many small zero-sum matrix games solved again and again.

    Value iteration solves the same states' matrix games at every sweep, and their supports settle
    after a few sweeps. So a game is first tried as a pure saddle point, then with the support its
    last LP had (a square or least-squares linear system, batched over states); an answer is kept
    only if its strategies *certify* it: for distributions x, y, min_j (xᵀM)_j ≤ val(M) ≤ max_i (My)_i,
    so a gap below the tolerance proves the value. Only the rest go to `games.nash.zero_sum_lp`.
    """

    def __init__(self, num_games: int, rows: int, cols: int) -> None:
        self.rows, self.cols = rows, cols
        self.support_rows: list[tuple[int, ...] | None] = [None] * num_games
        self.support_cols: list[tuple[int, ...] | None] = [None] * num_games
        self.lp_calls = 0

    def solve(self, matrices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Values [n], row strategies [n, rows], column strategies [n, cols], and the largest value error."""
        from games.nash import zero_sum_lp

        n = len(matrices)
        scale = 1.0 + np.abs(matrices).reshape(n, -1).max(axis=1) if n else np.zeros(0)
        tolerance = 1e-12 * scale
        values = np.zeros(n)
        x = np.zeros((n, self.rows))
        y = np.zeros((n, self.cols))
        gaps = np.full(n, np.inf)

        # Pure saddle points: maximin of row minima equals minimax of column maxima.
        row_min = matrices.min(axis=2)
        col_max = matrices.max(axis=1)
        best_row = row_min.argmax(axis=1)
        best_col = col_max.argmin(axis=1)
        lower = row_min[np.arange(n), best_row]
        upper = col_max[np.arange(n), best_col]
        pure = upper - lower <= tolerance
        index = np.flatnonzero(pure)
        x[index, best_row[index]] = 1.0
        y[index, best_col[index]] = 1.0
        values[index] = 0.5 * (lower[index] + upper[index])
        gaps[index] = upper[index] - lower[index]
        for i in index:
            self.support_rows[i], self.support_cols[i] = (int(best_row[i]),), (int(best_col[i]),)

        # Remembered supports, grouped by their shape so that each group is one batched solve.
        groups: dict[tuple[int, int], list[int]] = {}
        for i in np.flatnonzero(~pure):
            rows_i, cols_i = self.support_rows[i], self.support_cols[i]
            if rows_i is not None and cols_i is not None and (len(rows_i) > 1 or len(cols_i) > 1):
                groups.setdefault((len(rows_i), len(cols_i)), []).append(int(i))
        for members in groups.values():
            self._solve_on_supports(matrices, np.asarray(members), x, y, values, gaps)

        # Everything not yet certified: the LP, then a polish on the LP's own support.
        for i in np.flatnonzero(~(gaps <= tolerance)):
            self.lp_calls += 1
            _, row, col = zero_sum_lp(matrices[i])
            self._store(i, matrices[i], row, col, x, y, values, gaps)
            rows_i = tuple(int(a) for a in np.flatnonzero(row > _SUPPORT_TOLERANCE))
            cols_i = tuple(int(b) for b in np.flatnonzero(col > _SUPPORT_TOLERANCE))
            self.support_rows[i], self.support_cols[i] = rows_i, cols_i
            if gaps[i] > tolerance[i]:
                self._solve_on_supports(matrices, np.asarray([i]), x, y, values, gaps)
        return values, x, y, float(0.5 * gaps.max()) if n else 0.0

    def _solve_on_supports(self, matrices, members, x, y, values, gaps) -> None:
        """Solve the equalising systems on each member's support and keep certified improvements."""
        rows_idx = np.asarray([self.support_rows[i] for i in members])
        cols_idx = np.asarray([self.support_cols[i] for i in members])
        k, m = rows_idx.shape[1], cols_idx.shape[1]
        sub = matrices[members[:, None, None], rows_idx[:, :, None], cols_idx[:, None, :]]  # [g, k, m]
        # Column strategy y on the support equalises the rows in it: M_IJ y = v 1, Σ y = 1.
        system = np.zeros((len(members), k + 1, m + 1))
        system[:, :k, :m] = sub
        system[:, :k, m] = -1.0
        system[:, k, :m] = 1.0
        rhs = np.zeros((len(members), k + 1))
        rhs[:, k] = 1.0
        # pinv is batched and also covers singular or rectangular (degenerate) systems.
        y_sub = np.einsum("gij,gj->gi", np.linalg.pinv(system), rhs)[:, :m]
        dual = np.zeros((len(members), m + 1, k + 1))
        dual[:, :m, :k] = np.transpose(sub, (0, 2, 1))
        dual[:, :m, k] = -1.0
        dual[:, m, :k] = 1.0
        rhs_dual = np.zeros((len(members), m + 1))
        rhs_dual[:, m] = 1.0
        x_sub = np.einsum("gij,gj->gi", np.linalg.pinv(dual), rhs_dual)[:, :k]
        for g, i in enumerate(members):
            row = np.zeros(self.rows)
            col = np.zeros(self.cols)
            row[rows_idx[g]] = x_sub[g]
            col[cols_idx[g]] = y_sub[g]
            self._store(int(i), matrices[i], row, col, x, y, values, gaps)

    @staticmethod
    def _store(i, matrix, row, col, x, y, values, gaps) -> None:
        """Keep (row, col) for game i if, as distributions, they certify a tighter value interval."""
        row = np.clip(row, 0.0, None)
        col = np.clip(col, 0.0, None)
        if row.sum() <= 0 or col.sum() <= 0:
            return
        row = row / row.sum()
        col = col / col.sum()
        lower = float((row @ matrix).min())
        upper = float((matrix @ col).max())
        gap = upper - lower
        if gap < gaps[i]:
            x[i], y[i] = row, col
            values[i] = 0.5 * (lower + upper)
            gaps[i] = max(gap, 0.0)


# --------------------------------------------------------------------------- checks and helpers


def _require_two_player_zero_sum(game: Any) -> None:
    if game.num_players != 2 or not game.is_zero_sum():
        kind = "general-sum" if game.num_players == 2 else f"a {game.num_players}-player game"
        raise SolverError(
            f"Markov game {_label(game)!r} is {kind}: Shapley value iteration needs a two-player zero-sum game"
        )


def _check_epsilon(epsilon: float) -> float:
    if isinstance(epsilon, bool) or not isinstance(epsilon, (int, float)) or not math.isfinite(epsilon) or epsilon <= 0:
        raise SolverError(f"epsilon must be a positive number, got {epsilon!r}")
    return float(epsilon)


def _error_bound(gamma: float, delta: float, solve_error: float, sweeps: int = 1) -> float:
    """Sup-norm bound on |V_{k+1} − V*| from the last change δ and the per-sweep solve error η.

    With V_{k+1} = T V_k + e, |e| ≤ η and T a γ-contraction (A13.112):
    |V_{k+1} − V*| ≤ γ|V_k − V*| + η ≤ γ(δ + |V_{k+1} − V*|) + η, hence ≤ (γδ + η)/(1 − γ) —
    the γδ/(1 − γ) error bound of Banach's theorem (A13.109) when the sweep is exact.
    For γ = 1 only an exact repeat (δ = 0) proves anything: in a game that ends within T steps the
    sweeps unroll the horizon (A13.113), so after k ≥ T sweeps the error is at most k·η.
    """
    if gamma < 1.0:
        return (gamma * delta + solve_error) / (1.0 - gamma)
    return sweeps * solve_error if delta == 0.0 else math.inf


def _player_index(game: Any, key: Any) -> int:
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool) and 0 <= int(key) < game.num_players:
        return int(key)
    players = list(getattr(game, "players", []))
    if key in players:
        return players.index(key)
    if isinstance(key, str) and key.startswith("player_") and key[7:].isdigit() and int(key[7:]) < game.num_players:
        return int(key[7:])
    raise PolicyError(f"profile names player {key!r}, which Markov game {_label(game)!r} does not have")


def check_profile(game: Any, profile: Any) -> list[np.ndarray]:
    """A stationary profile as per-player arrays [S, A_p], validated and renormalised (PolicyError)."""
    if isinstance(profile, Mapping):
        by_player = {_player_index(game, key): value for key, value in profile.items()}
        missing = [p for p in range(game.num_players) if p not in by_player]
        if missing:
            raise PolicyError(f"profile has no strategy for players {missing} of Markov game {_label(game)!r}")
        profile = [by_player[p] for p in range(game.num_players)]
    if not isinstance(profile, Sequence) or isinstance(profile, (str, bytes)) or len(profile) != game.num_players:
        raise PolicyError(f"a profile of Markov game {_label(game)!r} is {game.num_players} arrays [S, A_p], one per player")
    live = ~np.asarray(game.terminal, dtype=bool)
    masks = action_masks(game)
    checked = []
    for player, strategy in enumerate(profile):
        expected = (game.num_states, game.num_actions[player])
        try:
            array = np.array(strategy, dtype=np.float64)
        except (TypeError, ValueError):
            raise PolicyError(f"the strategy of player {player} is not numeric") from None
        if array.shape != expected:
            raise PolicyError(f"the strategy of player {player} has shape {array.shape}, expected {expected}")
        if not np.all(np.isfinite(array[live])):
            raise PolicyError(f"the strategy of player {player} contains NaN or infinite values")
        if np.any(array[live] < -_PROB_TOLERANCE):
            raise PolicyError(f"the strategy of player {player} has a negative probability")
        sums = np.clip(array[live], 0.0, None).sum(axis=1)
        bad = np.flatnonzero(np.abs(sums - 1.0) > _PROB_TOLERANCE)
        if len(bad):
            state = int(np.flatnonzero(live)[bad[0]])
            raise PolicyError(
                f"the strategy of player {player} at state {_state_name(game, state)} sums to {sums[bad[0]]:.9g}, not 1"
            )
        mask = masks[player]
        illegal = np.argwhere((array > _PROB_TOLERANCE) & ~mask & live[:, None])
        if len(illegal):
            state, action = (int(v) for v in illegal[0])
            raise PolicyError(
                f"the strategy of player {player} gives action {action} probability {array[state, action]:.9g} at state "
                f"{_state_name(game, state)}, where it is not legal"
            )
        # Terminal states are never acted in; give them a harmless uniform row over the legal actions.
        if mask.all():
            array[~live] = 1.0 / expected[1]
        else:
            array[~live] = mask[~live] / mask[~live].sum(axis=1, keepdims=True)
            array = np.where(mask, array, 0.0)
        array = np.clip(array, 0.0, None)
        checked.append(array / array.sum(axis=1, keepdims=True))
    return checked


def action_masks(game: Any) -> list[np.ndarray]:
    """Per player a boolean [S, A_p]: the actions legal in each state (every action where the game has no masks)."""
    masks = getattr(game, "action_masks", None)
    if masks is not None:
        return [np.asarray(m, dtype=bool) for m in masks]
    return [np.ones((game.num_states, n), dtype=bool) for n in game.num_actions]


def _label(game: Any) -> str:
    return getattr(game, "name", None) or "unnamed"


def _state_name(game: Any, state: int) -> str:
    names = getattr(game, "state_names", None)
    return str(names[state]) if names is not None and len(names) > state else str(state)


def _action_letters(num_players: int) -> str:
    letters = [c for c in string.ascii_letters if c not in "szt"]
    return "".join(letters[:num_players])


def _joint_weights(game: Any, profile: Sequence[np.ndarray], skip: int | None = None) -> np.ndarray:
    """[S, A_1..A_N]: the probability of each joint action under the profile (player `skip` weighted 1)."""
    letters = _action_letters(game.num_players)
    operands, subscripts = [], []
    for player, strategy in enumerate(profile):
        if player == skip:
            strategy = np.ones_like(strategy)
        operands.append(strategy)
        subscripts.append("s" + letters[player])
    return np.einsum(",".join(subscripts) + "->s" + letters, *operands)


def _markov_chain(game: Any, profile: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Expected rewards r_π [N, S] and transition matrix P_π [S, S] under a stationary profile."""
    weights = _joint_weights(game, profile)
    letters = _action_letters(game.num_players)
    rewards = np.asarray(game.rewards, dtype=np.float64)
    transitions = np.asarray(game.transitions, dtype=np.float64)
    r = np.einsum(f"s{letters},ps{letters}->ps", weights, rewards)
    # einsum contracts the joint action without materialising weights x transitions [S, A.., S].
    p = np.einsum(f"s{letters},s{letters}t->st", weights, transitions)
    return r, p


def _solve_linear(game: Any, r: np.ndarray, p: np.ndarray) -> np.ndarray:
    """V with V = r + γ P V on live states and V = 0 on the absorbing terminal states."""
    live = ~np.asarray(game.terminal, dtype=bool)
    gamma = float(game.gamma)
    values = np.zeros(r.shape[:-1] + (game.num_states,))
    index = np.flatnonzero(live)
    if not len(index):
        return values
    # Terminal states pay nothing and absorb, so moving into one contributes 0: drop those columns.
    matrix = np.eye(len(index)) - gamma * p[np.ix_(index, index)]
    if gamma >= 1.0 and np.linalg.cond(matrix) > 1e12:
        raise SolverError(
            f"Markov game {_label(game)!r} has γ = 1 and this profile can avoid the terminal states forever, "
            "so its values are not finite"
        )
    try:
        solved = np.linalg.solve(matrix, np.atleast_2d(r[..., index]).T).T
    except np.linalg.LinAlgError:
        raise SolverError(f"policy evaluation of Markov game {_label(game)!r} is singular (γ = {gamma})") from None
    values[..., index] = solved.reshape(r[..., index].shape)
    return values


# --------------------------------------------------------------------------- public solvers


def _sweeps(game: Any, batches: list, live: np.ndarray, x: np.ndarray, y: np.ndarray, epsilon: float, max_iterations: int
            ) -> tuple[np.ndarray, int, float, bool]:
    """The sweeps of `shapley_value_iteration` (filling the strategies x, y) -> (values, sweeps, error bound, converged)."""
    gamma = float(game.gamma)
    live_transitions = np.asarray(game.transitions, dtype=np.float64)[live]
    live_rewards = np.asarray(game.rewards[0], dtype=np.float64)[live]
    values = np.zeros(game.num_states)
    new_live = np.zeros(len(live))
    bound, converged, iteration = math.inf, False, 0
    for iteration in range(1, max_iterations + 1):
        q = live_rewards + gamma * (live_transitions @ values)
        if not np.all(np.isfinite(q)):
            raise SolverError(
                f"Shapley value iteration on Markov game {_label(game)!r} diverged (values overflowed) at "
                f"sweep {iteration}{_gamma_one_hint(game)}"
            )
        solve_error = 0.0
        for members, r, c, batch in batches:
            group_values, x[members, :r], y[members, :c], error = batch.solve(q[members, :r, :c])
            new_live[members] = group_values
            solve_error = max(solve_error, error)
        new_values = np.zeros_like(values)
        new_values[live] = new_live
        delta = float(np.abs(new_values - values).max()) if len(live) else 0.0
        values = new_values
        bound = _error_bound(gamma, delta, solve_error, iteration)
        if bound < epsilon:
            converged = True
            break
    return values, iteration, bound, converged


def shapley_value_iteration(game: Any, epsilon: float = 1e-8, max_iterations: int = 100_000) -> MarkovSolution:
    """Shapley's value iteration for a two-player zero-sum Markov game (seed A13.259, A13.115).

    Sweeps V(s) ← val(R_0[s] + γ Σ_s' P[s, a, b, s'] V(s')) with each state's matrix game solved
    exactly (certified; `games.nash.zero_sum_lp` where a support changed) and stops with the
    γδ/(1−γ) error bound below `epsilon` (δ the sup-norm change of the last sweep, so
    ‖V − V*‖ ≤ epsilon, i.e. δ < ε(1−γ)/γ). Terminal states have value 0. A run that does not
    reach the bound within `max_iterations` sweeps, or whose values overflow, raises SolverError
    (with γ = 1 that happens when play can avoid the terminal states forever, `endless_states`).
    """
    _require_two_player_zero_sum(game)
    epsilon = _check_epsilon(epsilon)
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1:
        raise SolverError(f"max_iterations must be a positive integer, got {max_iterations!r}")
    live = np.flatnonzero(~np.asarray(game.terminal, dtype=bool))
    rows, cols = game.num_actions
    # The live states grouped by their action counts: each group is one batch of equal-shape matrix games.
    counts = np.stack([m.sum(axis=1) for m in action_masks(game)], axis=1)[live]
    groups: dict[tuple[int, int], list[int]] = {}
    for k, (r, c) in enumerate(counts):
        groups.setdefault((int(r), int(c)), []).append(k)
    batches = [
        (np.asarray(members), r, c, _MatrixGameBatch(len(members), r, c)) for (r, c), members in groups.items()
    ]
    x = np.zeros((len(live), rows))
    y = np.zeros((len(live), cols))
    # Overflow is not warned about but detected: a sweep with non-finite values raises SolverError.
    with np.errstate(over="ignore", invalid="ignore"):
        values, iteration, bound, converged = _sweeps(game, batches, live, x, y, epsilon, int(max_iterations))
    if not converged:
        raise SolverError(
            f"Shapley value iteration on Markov game {_label(game)!r} did not converge within {iteration} sweeps "
            f"(error bound {bound:.3g} > epsilon {epsilon:g}){_gamma_one_hint(game)}"
        )
    policies = [np.full((game.num_states, rows), 1.0 / rows), np.full((game.num_states, cols), 1.0 / cols)]
    policies[0][live] = x
    policies[1][live] = y
    if not getattr(game, "uniform_actions", True):
        terminal = np.asarray(game.terminal, dtype=bool)
        for policy, mask in zip(policies, action_masks(game)):
            policy[terminal] = mask[terminal] / mask[terminal].sum(axis=1, keepdims=True)  # uniform over legal actions
    return MarkovSolution(
        values=values, policies=policies, iterations=iteration, error_bound=bound, converged=converged,
        lp_calls=sum(batch.lp_calls for *_, batch in batches),
    )


def _gamma_one_hint(game: Any) -> str:
    """For γ = 1, the reason values can be infinite, naming states the players can stay among forever."""
    if float(game.gamma) < 1.0:
        return ""
    trapped = endless_states(game)
    names = ", ".join(_state_name(game, s) for s in trapped[:5]) + (", ..." if len(trapped) > 5 else "")
    where = f" (some joint actions keep the game among states {names} forever)" if trapped else ""
    return f"; with gamma = 1 the game must reach a terminal state{where}"


def endless_states(game: Any) -> list[int]:
    """The live states from which some stationary joint play never reaches a terminal state (γ = 1 needs none)."""
    transitions = np.asarray(game.transitions, dtype=np.float64)
    legal = np.asarray(getattr(game, "joint_action_mask", np.ones(transitions.shape[:-1], dtype=bool)))
    stay = ~np.asarray(game.terminal, dtype=bool)
    # The largest set C of live states in which every state has a legal joint action staying inside C.
    while True:
        inside = (transitions[..., ~stay].sum(axis=-1) == 0) & legal  # [S, A..]: joint actions that never leave C
        keep = stay & inside.reshape(game.num_states, -1).any(axis=1)
        if np.array_equal(keep, stay):
            return [int(s) for s in np.flatnonzero(stay)]
        stay = keep


def _player_mdp(game: Any, profile: Sequence[np.ndarray], player: int) -> tuple[np.ndarray, np.ndarray]:
    """The MDP `player` faces against the others' fixed profile: r [S, A_p], P [S, A_p, S]."""
    weights = _joint_weights(game, profile, skip=player)
    letters = _action_letters(game.num_players)
    mine = letters[player]
    rewards = np.asarray(game.rewards[player], dtype=np.float64)
    transitions = np.asarray(game.transitions, dtype=np.float64)
    r = np.einsum(f"s{letters},s{letters}->s{mine}", weights, rewards)
    p = np.einsum(f"s{letters},s{letters}t->s{mine}t", weights, transitions)
    return r, p


def best_response(
    game: Any, profile: Any, player: int, epsilon: float = 1e-10, max_iterations: int = 100_000
) -> tuple[np.ndarray, np.ndarray]:
    """State values [S] and a deterministic best-response strategy [S, A_p] of `player` to the others."""
    profile = check_profile(game, profile)
    player = _player_index(game, player)
    epsilon = _check_epsilon(epsilon)
    r, p = _player_mdp(game, profile, player)
    live = ~np.asarray(game.terminal, dtype=bool)
    gamma = float(game.gamma)
    mask = action_masks(game)[player]
    illegal = None if mask.all() else ~mask  # illegal actions are never maximised over

    def legal_q(values: np.ndarray) -> np.ndarray:
        q = r + gamma * (p @ values)
        return q if illegal is None else np.where(illegal, -np.inf, q)

    values = np.zeros(game.num_states)
    converged = False
    for _ in range(int(max_iterations)):
        q = legal_q(values)
        new_values = np.where(live, q.max(axis=1), 0.0)
        if not np.all(np.isfinite(new_values)):
            break
        delta = float(np.abs(new_values - values).max())
        values = new_values
        if _error_bound(gamma, delta, 0.0) < epsilon:
            converged = True
            break
    # Policy iteration (A13.116) from the greedy policy: a few exact evaluations make the value exact.
    choice = legal_q(values).argmax(axis=1)
    for _ in range(100):
        states = np.arange(game.num_states)
        try:
            exact = _solve_linear(game, r[states, choice][None, :], p[states, choice])[0]
        except SolverError:
            if not converged:
                raise SolverError(
                    f"the best response of player {player} in Markov game {_label(game)!r} did not converge within "
                    f"{int(max_iterations)} sweeps{_gamma_one_hint(game)}"
                ) from None
            break  # γ = 1 with a policy that never ends: keep the value-iteration answer
        q = legal_q(exact)
        # Keep the current action unless another is strictly better, so the loop cannot cycle on ties.
        current = q[states, choice]
        better = q.max(axis=1) > current + 1e-12 * (1.0 + np.abs(current))
        values = np.where(live, exact, 0.0)
        if not np.any(better & live):
            break
        choice = np.where(better, q.argmax(axis=1), choice)
    strategy = np.zeros((game.num_states, game.num_actions[player]))
    strategy[np.arange(game.num_states), choice] = 1.0
    return values, strategy


def best_response_values(game: Any, profile: Any, player: int, epsilon: float = 1e-10) -> np.ndarray:
    """`player`'s best-response state values [S] against the other players' stationary profile."""
    return best_response(game, profile, player, epsilon)[0]


def evaluate_profile(game: Any, profile: Any) -> np.ndarray:
    """Every player's state values [N, S] under a stationary profile (exact policy evaluation, A13.110)."""
    profile = check_profile(game, profile)
    r, p = _markov_chain(game, profile)
    return _solve_linear(game, r, p)


def markov_nash_conv(game: Any, profile: Any, epsilon: float = 1e-10) -> ExploitabilityResult:
    """NashConv of a stationary profile at the game's initial distribution: Σ_p (BR value − value)."""
    profile = check_profile(game, profile)
    initial = np.asarray(game.initial, dtype=np.float64)
    values = evaluate_profile(game, profile) @ initial
    best = [float(best_response_values(game, profile, p, epsilon) @ initial) for p in range(game.num_players)]
    return ExploitabilityResult.from_values([float(v) for v in values], best)


def uniform_profile(game: Any) -> list[np.ndarray]:
    """Every player uniform over its legal actions in every state."""
    if getattr(game, "uniform_actions", True):
        return [np.full((game.num_states, a), 1.0 / a) for a in game.num_actions]
    return [mask / mask.sum(axis=1, keepdims=True) for mask in action_masks(game)]


def solve_markov_cli(game: Any, epsilon: float = 1e-8) -> tuple[dict[str, Any], str]:
    """Shapley values and maximin policies of a zero-sum Markov game, as a JSON document and a table."""
    _require_two_player_zero_sum(game)
    solution = shapley_value_iteration(game, epsilon)
    initial = np.asarray(game.initial, dtype=np.float64)
    players = [str(p) for p in getattr(game, "players", ["player_0", "player_1"])]
    action_names = getattr(game, "action_names", None)

    def names(player: int) -> list[str]:
        if action_names is not None and len(action_names) > player:
            return [str(a) for a in action_names[player]]
        return [str(a) for a in range(game.num_actions[player])]

    states = []
    rows = []
    for s in np.flatnonzero(~np.asarray(game.terminal, dtype=bool)):
        strategies = {
            players[p]: {a: float(prob) for a, prob in zip(names(p), solution.policies[p][s]) if prob > 1e-9}
            for p in range(2)
        }
        states.append({"state": _state_name(game, int(s)), "value": float(solution.values[s]), "policies": strategies})
        shown = [" ".join(f"{a}:{prob:.3f}" for a, prob in strategies[players[p]].items()) for p in range(2)]
        rows.append((_state_name(game, int(s)), f"{solution.values[s]:.6f}", *shown))
    # Column widths from the content, so that the table stays compact for short and long names.
    headings = ("state", "value", players[0], players[1])
    widths = [max(len(str(row[c])) for row in [headings, *rows]) for c in range(4)]
    lines = [
        f"{row[0]:<{widths[0]}}  {row[1]:>{widths[1]}}  {row[2]:<{widths[2]}}  {row[3]}".rstrip()
        for row in [headings, *rows]
    ]
    document = {
        "game": _label(game),
        "method": "shapley_value_iteration",
        "gamma": float(game.gamma),
        "epsilon": epsilon,
        "iterations": solution.iterations,
        "converged": solution.converged,
        "error_bound": solution.error_bound,
        "value": solution.value(initial),
        "states": states,
    }
    summary = (
        f"{_label(game)}: Shapley value iteration, {solution.iterations} sweeps, stopped with the γδ/(1−γ) error bound "
        f"{solution.error_bound:.3g} (epsilon {epsilon:g}); value at the initial distribution "
        f"{solution.value(initial):.6f} for {players[0]}"
    )
    text = "\n".join([summary, *lines])
    return document, text


__all__ = [
    "MarkovSolution",
    "action_masks",
    "best_response",
    "best_response_values",
    "check_profile",
    "endless_states",
    "evaluate_profile",
    "markov_nash_conv",
    "shapley_value_iteration",
    "solve_markov_cli",
    "uniform_profile",
]
