"""PSRO over a tabular Markov game (seed A13.259, A13.262): members are stationary policies.

A member of seat p is a stationary policy, a table ``[S][A_p]`` of action probabilities (a
`league.population.MarkovPolicy`; plain lists in jobs, so a league state stays JSON); the league
reaches these functions through `league.backends.MarkovBackend`. Everything a league needs is
computed exactly from the `games.markov.MarkovGame`, except one thing, said where it is used:

- payoffs: the values of a pair of members at the initial distribution, by exact policy
  evaluation (A13.110, `games.markov_solvers.evaluate_profile`);
- a meta-strategy mixture is kept as what it is, members and weights (``{"policies", "weights"}``):
  a mixture of stationary policies is not a stationary policy (which member plays is fixed for the
  whole episode), so it is never averaged away;
- the oracle's best response to a mixture. Against one stationary opponent a best response is an
  MDP's optimal policy (value iteration + policy iteration, `games.markov_solvers.best_response`).
  Against a mixture, the exact best response is history dependent (the opponent's moves so far
  say which member plays), so the oracle returns the best *stationary* response it finds:
  starting from the best response to the weight-averaged opponent, it repeats "average the
  members by their posterior weight at each state (prior weight times discounted occupancy of
  the state under the current response) and best-respond to that average" while the exact value
  against the mixture improves. The values it reports are exact values of the returned policy;
  the exploitability built from them is therefore a lower bound on the true exploitability
  (labelled so in the league's history), while the meta-game payoffs remain exact.

State-dependent action sets: a table still has a column per action of the seat's largest set;
actions a state does not offer (`games.markov_solvers.action_masks`) have probability 0 in every
member, and every best response and greedy step maximises over the legal actions only.

Why not OpenSpiel: pyspiel has no tabular Markov-game best response or policy evaluation for
general (S, A, P, R, gamma) models; the exact tools live in `games.markov_solvers`.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from games.markov_solvers import action_masks
from league.errors import LeagueError

# The bound that `exploitability_job` reports for Markov games (see the module docstring).
EXPLOITABILITY_BOUND = "lower bound (best stationary response to the mixture)"
_MAX_REFINEMENTS = 20


def _array(policy: Any) -> np.ndarray:
    return np.asarray(policy, dtype=np.float64)


def _as_table(array: np.ndarray) -> list[list[float]]:
    return [[float(p) for p in row] for row in array]


def initial_policy(model: Any, seat: int, how: str, rng: np.random.Generator) -> list[list[float]]:
    """A generation-0 member of `seat`: uniform, the first action, or a random pure action in every state."""
    states, actions = int(model.num_states), int(model.num_actions[seat])
    if getattr(model, "uniform_actions", True):
        if how == "uniform":
            return _as_table(np.full((states, actions), 1.0 / actions))
        high: Any = actions
    else:
        mask = action_masks(model)[seat]
        if how == "uniform":
            return _as_table(mask / mask.sum(axis=1, keepdims=True))
        high = mask.sum(axis=1)  # the legal actions are each state's first ones
    table = np.zeros((states, actions))
    choice = np.zeros(states, dtype=np.int64) if how == "first_action" else rng.integers(high, size=states)
    table[np.arange(states), choice] = 1.0
    return _as_table(table)


def check_policy(model: Any, seat: int, policy: Any, what: str) -> None:
    """Raise LeagueError unless `policy` is a stationary policy [S][A_seat] of the game."""
    shape = (int(model.num_states), int(model.num_actions[seat]))
    try:
        array = _array(policy)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != shape:
        raise LeagueError(f"{what} is not a stationary policy table of shape {shape} for seat {seat}")
    if not np.all(np.isfinite(array)) or array.min() < 0 or np.abs(array.sum(axis=1) - 1.0).max() > 1e-9:
        raise LeagueError(f"{what} has rows that are not probability distributions")
    illegal = np.argwhere((array > 0.0) & ~action_masks(model)[seat])
    if len(illegal):
        state, action = (int(v) for v in illegal[0])
        raise LeagueError(f"{what} plays action {action} in state {state}, where seat {seat} does not have it")


def mixture(policies: Sequence[Any], weights: Any) -> dict[str, Any]:
    """The meta-strategy over stationary policies, kept as members and weights (plain data)."""
    weights = np.asarray(weights, dtype=np.float64)
    return {"policies": [p for p in policies], "weights": [float(w) for w in weights]}


def _profile(model: Any, seat: int, mine: np.ndarray, theirs: np.ndarray) -> list[np.ndarray]:
    return [mine, theirs] if seat == 0 else [theirs, mine]


# Sparse structure of a model, cached per model object: the transition tensor as a CSR matrix
# [(s, a, b), t]. Soccer has 763 states but at most ~10 successors per (s, a, b); dense linear
# algebra on [S, S] systems (what games.markov_solvers does for general games) made one PSRO
# generation take minutes, sparse solves take milliseconds.
_SPARSE: dict[int, tuple[Any, Any]] = {}


def _sparse_model(model: Any) -> Any:
    from scipy import sparse

    cached = _SPARSE.get(id(model))
    if cached is None or cached[0] is not model:
        S, A, B = model.num_states, model.num_actions[0], model.num_actions[1]
        transitions = np.asarray(model.transitions, dtype=np.float64).reshape(S * A * B, S).copy()
        transitions[np.repeat(np.asarray(model.terminal, dtype=bool), A * B)] = 0.0  # absorbing states pay nothing
        cached = (model, sparse.csr_matrix(transitions))
        _SPARSE[id(model)] = cached
    return cached[1]


def _joint_weights(model: Any, profile: Sequence[np.ndarray]) -> np.ndarray:
    return np.einsum("sa,sb->sab", profile[0], profile[1])


def _chain(model: Any, profile: Sequence[np.ndarray]) -> tuple[Any, np.ndarray]:
    """The profile's Markov chain over states (sparse [S, S], zero rows at terminal states) and rewards [2, S]."""
    from scipy import sparse

    S = model.num_states
    weights = _joint_weights(model, profile).reshape(S, -1)
    rows = np.repeat(np.arange(S), weights.shape[1])
    columns = np.arange(weights.size)
    mixing = sparse.csr_matrix((weights.ravel(), (rows, columns)), shape=(S, weights.size))
    chain = mixing @ _sparse_model(model)
    rewards = np.einsum("sk,psk->ps", weights, np.asarray(model.rewards, dtype=np.float64).reshape(2, S, -1))
    return chain, rewards


def _occupancy_and_values(model: Any, profile: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Discounted occupancy d [S] from the initial distribution (d = mu + gamma P^T d) and both values at it."""
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    chain, rewards = _chain(model, profile)
    system = (sparse.identity(model.num_states, format="csc") - float(model.gamma) * chain.T).tocsc()
    occupancy = spsolve(system, np.asarray(model.initial, dtype=np.float64))
    return occupancy, rewards @ occupancy


def pair_values(model: Any, policies: Sequence[Sequence[Any]]) -> np.ndarray:
    """Exact values [2, k_0, k_1] at the initial distribution of every pair of the given members."""
    if model.num_players != 2:
        raise LeagueError(f"Markov-game leagues need two players; this game has {model.num_players}")
    first, second = [_array(p) for p in policies[0]], [_array(p) for p in policies[1]]
    values = np.zeros((2, len(first), len(second)))
    for i, row in enumerate(first):
        for j, column in enumerate(second):
            values[:, i, j] = _occupancy_and_values(model, [row, column])[1]
    return values


def best_response_to_mixture(
    model: Any, seat: int, opponent: dict[str, Any], candidates: Sequence[Any] = ()
) -> tuple[list[list[float]], float]:
    """The best stationary response of `seat` to the other seat's mixture that the search finds, and its exact value.

    Two improvement steps alternate while the exact value against the mixture rises: best-respond
    to the members averaged by their posterior weight at each state, and the greedy step on the
    mixture objective itself — in each state the action maximising sum_k w_k d_k(s) Q_k(s, a),
    the direction of steepest ascent of sum_k w_k V_k (d_k, Q_k: occupancy and action values
    against member k). `candidates` (policies of this seat, e.g. the own meta-strategy's members)
    are starting points too, so the answer is never worse than the best of them.
    """
    members = [_array(p) for p in opponent["policies"]]
    weights = np.asarray(opponent["weights"], dtype=np.float64)
    keep = weights > 0.0
    members, weights = [m for m, k in zip(members, keep) if k], weights[keep] / weights[keep].sum()
    stacked = np.stack(members)  # [K, S, A]
    mdps = [_player_mdp(model, seat, m) for m in members]
    starts = [_best_response(model, seat, np.einsum("k,ksa->sa", weights, stacked))] + [_array(c) for c in candidates]
    best_policy, best_value = None, -np.inf
    for policy in starts:
        value, occupancy, q_values = _against(model, seat, policy, mdps, weights)
        for _ in range(_MAX_REFINEMENTS):
            posterior = weights[:, None] * occupancy
            total = posterior.sum(axis=0)
            posterior = np.where(total > 0.0, posterior / np.where(total > 0.0, total, 1.0), weights[:, None])
            greedy = np.zeros_like(policy)
            ascent = _legal(model, seat, np.einsum("ks,ksa->sa", weights[:, None] * occupancy, q_values))
            greedy[np.arange(len(policy)), ascent.argmax(axis=1)] = 1.0
            improved = False
            for candidate in (_best_response(model, seat, np.einsum("ks,ksa->sa", posterior, stacked)), greedy):
                candidate_value, candidate_occupancy, candidate_q = _against(model, seat, candidate, mdps, weights)
                if candidate_value > value + 1e-12 * (1.0 + abs(value)):
                    policy, value, occupancy, q_values = candidate, candidate_value, candidate_occupancy, candidate_q
                    improved = True
                    break
            if not improved:
                break
        if value > best_value:
            best_policy, best_value = policy, value
    assert best_policy is not None
    return _as_table(best_policy), float(best_value)


def _player_mdp(model: Any, seat: int, opponent: np.ndarray) -> tuple[Any, np.ndarray]:
    """The MDP `seat` faces against one stationary opponent: transitions [(s, a), t] (sparse CSR), rewards [S, A]."""
    from scipy import sparse

    S, A, B = model.num_states, model.num_actions[0], model.num_actions[1]
    mine = A if seat == 0 else B
    # flat[s, m, a * B + b]: the weight of row (s, a, b) of the transition matrix for (s, my action m).
    if seat == 0:
        flat = np.einsum("ac,sb->sacb", np.eye(A), opponent).reshape(S, A, A * B)
    else:
        flat = np.einsum("sa,bc->sbac", opponent, np.eye(B)).reshape(S, B, A * B)
    rows = np.repeat(np.arange(S * mine), A * B)
    columns = np.broadcast_to(np.arange(S)[:, None, None] * (A * B) + np.arange(A * B)[None, None, :], (S, mine, A * B)).ravel()
    mixing = sparse.csr_matrix((flat.ravel(), (rows, columns)), shape=(S * mine, S * A * B))
    transitions = (mixing @ _sparse_model(model)).tocsr()
    rewards = np.einsum("smk,sk->sm", flat, np.asarray(model.rewards[seat], dtype=np.float64).reshape(S, A * B))
    return transitions, rewards


def _evaluate(model: Any, mdp: tuple[Any, np.ndarray], policy: np.ndarray) -> np.ndarray:
    """State values [S] of a deterministic or stochastic `policy` in a player MDP (a sparse linear solve)."""
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    transitions, rewards = mdp
    S, mine = rewards.shape
    rows = np.repeat(np.arange(S), mine)
    mixing = sparse.csr_matrix((policy.ravel(), (rows, np.arange(S * mine))), shape=(S, S * mine))
    chain = mixing @ transitions
    system = (sparse.identity(S, format="csc") - float(model.gamma) * chain).tocsc()
    live = ~np.asarray(model.terminal, dtype=bool)
    return np.where(live, spsolve(system, (policy * rewards).sum(axis=1)), 0.0)


def _against(model: Any, seat: int, policy: np.ndarray, mdps: list[tuple[Any, np.ndarray]], weights: np.ndarray
             ) -> tuple[float, np.ndarray, np.ndarray]:
    """Exact value of `policy` against the mixture; per member its occupancy [K, S] and action values [K, S, A]."""
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    initial = np.asarray(model.initial, dtype=np.float64)
    gamma = float(model.gamma)
    value, occupancies, q_values = 0.0, [], []
    for weight, (transitions, rewards) in zip(weights, mdps):
        S, mine = rewards.shape
        values = _evaluate(model, (transitions, rewards), policy)
        rows = np.repeat(np.arange(S), mine)
        mixing = sparse.csr_matrix((policy.ravel(), (rows, np.arange(S * mine))), shape=(S, S * mine))
        chain = mixing @ transitions
        system = (sparse.identity(S, format="csc") - gamma * chain.T).tocsc()
        occupancies.append(spsolve(system, initial))
        q_values.append(rewards + gamma * (transitions @ values).reshape(S, mine))
        value += float(weight) * float(values @ initial)
    return value, np.stack(occupancies), np.stack(q_values)


def _legal(model: Any, seat: int, q: np.ndarray) -> np.ndarray:
    """`q` [S, A_seat] with -inf on the actions a state does not offer (unchanged where every action is legal)."""
    if getattr(model, "uniform_actions", True):
        return q
    return np.where(action_masks(model)[seat], q, -np.inf)


def _best_response(model: Any, seat: int, opponent: np.ndarray) -> np.ndarray:
    """A deterministic best response [S, A_seat] to one stationary opponent: value iteration, then policy iteration.

    The steps of `games.markov_solvers.best_response` (A13.115, A13.116) on sparse matrices.
    """
    transitions, rewards = _player_mdp(model, seat, opponent)
    S, mine = rewards.shape
    live = ~np.asarray(model.terminal, dtype=bool)
    gamma = float(model.gamma)
    values = np.zeros(S)
    for _ in range(100_000):
        q = _legal(model, seat, rewards + gamma * (transitions @ values).reshape(S, mine))
        new_values = np.where(live, q.max(axis=1), 0.0)
        delta = float(np.abs(new_values - values).max())
        values = new_values
        if (delta * gamma / (1.0 - gamma) if gamma < 1.0 else delta) < 1e-10:
            break
    states = np.arange(S)
    choice = _legal(model, seat, rewards + gamma * (transitions @ values).reshape(S, mine)).argmax(axis=1)
    for _ in range(100):
        policy = np.zeros((S, mine))
        policy[states, choice] = 1.0
        exact = _evaluate(model, (transitions, rewards), policy)
        q = _legal(model, seat, rewards + gamma * (transitions @ exact).reshape(S, mine))
        current = q[states, choice]
        better = q.max(axis=1) > current + 1e-12 * (1.0 + np.abs(current))
        if not np.any(better & live):
            break
        choice = np.where(better, q.argmax(axis=1), choice)
    policy = np.zeros((S, mine))
    policy[states, choice] = 1.0
    return policy


def exploitability(model: Any, mixtures: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """NashConv / exploitability of the two mixtures: exact values, best stationary responses (a lower bound)."""
    from games.types import ExploitabilityResult

    keep = [np.asarray(m["weights"]) > 0.0 for m in mixtures]
    policies = [[p for p, k in zip(m["policies"], kept) if k] for m, kept in zip(mixtures, keep)]
    weights = [np.asarray(m["weights"], dtype=np.float64)[kept] for m, kept in zip(mixtures, keep)]
    table = pair_values(model, policies)
    values = [float(weights[0] @ table[p] @ weights[1]) for p in range(2)]
    best = [best_response_to_mixture(model, seat, mixtures[1 - seat], policies[seat])[1] for seat in range(2)]
    result = ExploitabilityResult.from_values(values, best).to_dict()
    result["bound"] = EXPLOITABILITY_BOUND
    return result
