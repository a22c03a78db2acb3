"""Alpha-rank (Omidshafiei et al. 2019): the stationary distribution of a finite-population Moran process.

The model is the paper's (and OpenSpiel's `open_spiel.python.egt.alpharank.compute`, whose
conventions we match so the two can be compared to 1e-8):

- The Markov chain lives on pure strategy profiles. Single-population alpha-rank (a symmetric
  two-player game given by one payoff matrix M, M[i, j] = payoff of i against j) has one state
  per strategy; multi-population alpha-rank (one population per player) has one state per joint
  pure strategy profile.
- From state s, a mutant strategy r of one population (r differs from s in that population's
  entry only) fixates with probability rho(s -> r); the transition probability is
  rho / eta, eta = sum_k (|S_k| - 1), the number of possible mutations. The rest of the mass stays.
- Fixation probabilities of the Moran process with Fermi selection of intensity alpha in a
  population of m individuals. With a fitness difference Delta that does not depend on how
  many mutants there are (multi-population games, and the local selection model):
      rho = (1 - exp(-alpha Delta)) / (1 - exp(-m alpha Delta))    (1/m when Delta = 0).
  In the single-population non-local model the fitness depends on the population state:
      rho = 1 / (1 + sum_{l=1}^{m-1} prod_{p=1}^{l} exp(-alpha (f_r(p) - f_s(m - p)))),
      f_r(p) = ((p - 1) M[r, r] + (m - p) M[r, s]) / (m - 1)   (self-interaction excluded),
      f_s(q) = ((q - 1) M[s, s] + (m - q) M[s, r]) / (m - 1).

Local vs non-local selection (single population only; with several populations every
individual meets the other populations' monomorphic strategies, so the distinction vanishes):
non-local (the default, the paper's single-population model) compares fitness against the
whole current population, m - 1 opponents drawn from the mutants and the residents; local
(OpenSpiel's `use_local_selection_model=True`, its default) compares only the payoffs of the
two strategies against each other, Delta = M[r, s] - M[s, r].

Why this is written here rather than called from OpenSpiel: OpenSpiel 2.0.2 evaluates rho with
plain exponentials, which overflow once m alpha |Delta| passes ~700 (it raises on the prisoner's
dilemma at alpha = 100 and biased RPS at alpha = 10), and it takes the stationary distribution
from an eigen-decomposition that cannot separate eigenvalue 1 from 1 - 1e-60, so it raises
"Expected 1 stationary distribution" on games such as the battle of the sexes at alpha >= 1.
Here every rho is computed in log space (expm1/log1p forms, no overflow at any alpha), and the
stationary distribution by the Grassmann-Taksar-Heyman (GTH) algorithm in log space: GTH uses
only sums and products of non-negative numbers (no cancellation), so it is accurate componentwise
even when the transition probabilities span hundreds of orders of magnitude.

Which answer: for every finite alpha and m >= 2 every rho is positive, so the chain is
irreducible and `pi` is its unique stationary distribution, exactly the paper's alpha-rank (and
the limit of what OpenSpiel computes where it works). The apparent multiplicity OpenSpiel sees
is numerical: as alpha grows the chain becomes nearly decomposable into the sink strongly
connected components of the response graph (an edge s -> r when the mutating population does
not lose by the mutation; Omidshafiei et al.'s infinite-alpha result: pi concentrates on these
components). We report those components as `classes`, each with its mass under pi and its own
stationary distribution (the chain restricted to the class), so a game with several attractors
(the two pure equilibria of the battle of the sexes) shows them all.

Large multi-population games (method "sparse"; "auto" past SPARSE_ABOVE profiles) never form the
P x P matrix: each profile's eta mutations are stored per population ([rest, n_k, n_k], ~8 bytes
a mutation; a 300 x 300 bimatrix, 54M mutations, peaks near 1.7 GB). The solver works on the jump
chain J = P / d (d_s, the exit rate, in log space), whose stationary x_s = pi_s d_s is well scaled:
the exponentially long holding times at large alpha sit in d, not in J. The metastable sets left
in J are the sink classes (leaving one takes losing moves, J ~ e^{-m alpha |Delta|}), so the blocks
are the sink classes C_1..C_k and the rest T, and the iteration is Koury-McAllister-Stewart
aggregation-disaggregation: (a) the (k+1)-state coarse chain between blocks, from the moves between
blocks kept in log space and the current within-block shapes, solved by log-space GTH, which gives
each block its log scale; (b) one lazy power step of x J per block, with the inflow from the other
blocks in log space relative to its scale (sums of non-negative terms only, no cancellation).
A fixed point is exactly stationary (the coarse balance is the blocks' flow balance); iteration stops
when the componentwise relative change (profiles with in-block weight > 1e-280) and the change of
the log scales stay below `tol` (1e-13) for three steps, else SolverError. Against the dense GTH
(tests) it agrees to ~1e-11 relative on every probability above 1e-250. Not exact: a profile of T
whose weight underflows (below 1e-308 relative to T's largest) gets 0, not its tiny pi; and a chain
that mixes slowly inside one block (e.g. a sink class that is a long cycle) may exhaust the steps.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.special import logsumexp as _logsumexp

from games.errors import PayoffError, SolverError

# Below this log-probability the linear-space GTH could underflow in its fill-in products.
_LINEAR_GTH_LOG_FLOOR = -300.0
# GTH is dense and O(P^3) in the number of profiles P: past this many (a 50 x 50 bimatrix has
# 2500) the chain is refused before its P x P matrix is allocated.
MAX_PROFILES = 2500
# Multi-population games with more profiles than this use the sparse chain (method "auto").
SPARSE_ABOVE = 400
# The sparse chain stores about 14 bytes per mutation; past this estimate it is refused.
MAX_SPARSE_BYTES = 4 * 2**30
# The coarse chain of the sparse solver has one state per sink class, plus one.
MAX_BLOCKS = 1000
# Sink classes up to this size get their own distribution from a dense GTH solve.
DENSE_CLASS = 500


@dataclass
class AlphaRankClass:
    """A sink strongly connected component of the response graph (an attractor as alpha grows)."""

    profiles: list[tuple[int, ...]]
    labels: list[tuple[str, ...]]
    mass: float
    pi: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "profiles": [list(lab) for lab in self.labels],
            "profile_indices": [list(p) for p in self.profiles],
            "mass": float(self.mass),
            "pi": [float(x) for x in self.pi],
        }


@dataclass
class AlphaRankResult:
    """Alpha-rank's stationary distribution `pi` over `profiles`, and the attractor `classes`."""

    pi: np.ndarray
    profiles: list[tuple[int, ...]]
    labels: list[tuple[str, ...]]
    alpha: float
    population_size: int
    local: bool
    single_population: bool
    classes: list[AlphaRankClass] = field(default_factory=list)

    def ranking(self) -> list[tuple[tuple[str, ...], float]]:
        """(profile labels, mass) from the highest mass down (ties by profile order)."""
        order = sorted(range(len(self.pi)), key=lambda i: (-self.pi[i], i))
        return [(self.labels[i], float(self.pi[i])) for i in order]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form, as printed by `marl eval alpharank --json`."""
        return {
            "pi": [float(x) for x in self.pi],
            "profiles": [list(lab) for lab in self.labels],
            "profile_indices": [list(p) for p in self.profiles],
            "alpha": float(self.alpha),
            "population_size": int(self.population_size),
            "local": bool(self.local),
            "single_population": bool(self.single_population),
            "classes": [c.to_dict() for c in self.classes],
        }


# --- input -------------------------------------------------------------------------------------------


def _finite_array(table: Any, what: str) -> np.ndarray:
    try:
        array = np.asarray(table, dtype=np.float64)
    except (TypeError, ValueError):
        raise PayoffError(f"{what} must be an array of numbers (it is ragged or not numeric)") from None
    if array.size == 0:
        raise PayoffError(f"{what} is empty")
    if not np.all(np.isfinite(array)):
        raise PayoffError(f"{what} contains a non-finite payoff")
    return array


def _tables(payoffs: Any, symmetric: bool) -> tuple[list[np.ndarray], list[list[str]] | None]:
    """Payoff tables in OpenSpiel's convention ([M] single population, [A_0, ..] multi) and action names."""
    from games.normal_form import NormalFormGame

    if isinstance(payoffs, NormalFormGame):
        names = [list(a) for a in payoffs.actions]
        if symmetric:
            if payoffs.num_players != 2 or payoffs.num_actions[0] != payoffs.num_actions[1]:
                raise SolverError(
                    "single-population alpha-rank needs a symmetric two-player game; "
                    f"this game has {payoffs.num_players} players with {payoffs.num_actions} actions"
                )
            row, column = payoffs.payoffs
            scale = max(1.0, float(np.abs(payoffs.payoffs).max()))
            if not np.allclose(column, row.T, rtol=0.0, atol=1e-9 * scale):
                raise SolverError(
                    "single-population alpha-rank needs a symmetric game (column payoffs = row payoffs "
                    "transposed); drop --symmetric to rank joint profiles with one population per player"
                )
            return [np.array(row)], [names[0]]
        return [np.array(payoffs.payoffs[p]) for p in range(payoffs.num_players)], names
    if isinstance(payoffs, np.ndarray) and payoffs.ndim == 2:
        payoffs = [payoffs]
    if not isinstance(payoffs, (list, tuple)) or len(payoffs) == 0:
        raise PayoffError("alpha-rank needs a NormalFormGame or a list of payoff tables")
    tables = [_finite_array(t, f"payoff table {k}") for k, t in enumerate(payoffs)]
    if len(tables) == 1:
        if tables[0].ndim != 2 or tables[0].shape[0] != tables[0].shape[1]:
            raise PayoffError(
                f"a single-population payoff table must be a square matrix, got shape {tables[0].shape}"
            )
        return tables, None
    shape = tables[0].shape
    for k, t in enumerate(tables):
        if t.shape != shape:
            raise PayoffError(f"payoff table {k} has shape {t.shape}, table 0 has {shape}")
        if t.ndim != len(tables):
            raise PayoffError(
                f"{len(tables)} populations need {len(tables)}-dimensional payoff tables, got shape {t.shape}"
            )
    return tables, None


# --- fixation probabilities in log space ------------------------------------------------------------


def _log_expm1(x: np.ndarray) -> np.ndarray:
    """log(exp(x) - 1) for x > 0 without overflow."""
    return x + np.log(-np.expm1(-x))


def log_fixation_constant(u: np.ndarray, m: int) -> np.ndarray:
    """log of (1 - e^-u) / (1 - e^-mu), the Moran fixation probability for a constant advantage u."""
    u = np.asarray(u, dtype=np.float64)
    out = np.full(u.shape, -np.log(m))
    positive = u > 0
    negative = u < 0
    up = u[positive]
    # Both numerator and denominator are in (0, 1]: expm1 keeps them accurate for tiny u.
    out[positive] = np.log(-np.expm1(-up)) - np.log(-np.expm1(-m * up))
    # For u < 0 multiply through by e^{m|u|}: (e^{|u|} - 1) / (e^{m|u|} - 1), both terms in log space.
    v = -u[negative]
    out[negative] = _log_expm1(v) - _log_expm1(m * v)
    return out


def _single_population_terms(matrix: np.ndarray, m: int, local: bool) -> np.ndarray:
    """Per-unit-alpha exponents -(f_r(p) - f_s(m - p)) for p = 1..m-1, shape [s, r, m-1]."""
    if local:
        # Fitness is the payoff against the other strategy only: M[r, s] - M[s, r], for every p.
        delta = matrix.T - matrix  # delta[s, r] = M[r, s] - M[s, r]
        return np.repeat(-delta[:, :, None], m - 1, axis=2)
    p = np.arange(1, m, dtype=np.float64)  # number of mutants r
    diag = np.diag(matrix)
    m_rs = matrix.T  # [s, r] -> M[r, s]
    m_sr = matrix  # [s, r] -> M[s, r]
    f_r = ((p - 1)[None, None, :] * diag[None, :, None] + (m - p)[None, None, :] * m_rs[:, :, None]) / (m - 1)
    f_s = ((m - p - 1)[None, None, :] * diag[:, None, None] + p[None, None, :] * m_sr[:, :, None]) / (m - 1)
    return -(f_r - f_s)


def _log_fixation_single(matrix: np.ndarray, alpha: float, m: int, local: bool) -> tuple[np.ndarray, np.ndarray]:
    """log rho[s, r] of mutant r in resident s, and the response-graph edges [s, r] (limit alpha -> inf)."""
    terms = _single_population_terms(matrix, m, local)  # [s, r, m-1]
    partial = np.cumsum(terms, axis=2)
    scale = max(1.0, float(np.abs(matrix).max()))
    # As alpha -> inf, log rho / alpha -> -max(0, max_l partial_l): the transition survives iff
    # no partial sum is positive, i.e. the mutant never loses along the way.
    edges = partial.max(axis=2) <= 1e-12 * scale * m  # ties up to round-off count as neutral
    if local:
        # The constant-advantage closed form is exact here; use the stable expm1 version.
        log_rho = log_fixation_constant(-alpha * terms[:, :, 0], m)
    else:
        exponents = np.concatenate([np.zeros(partial.shape[:2] + (1,)), alpha * partial], axis=2)
        log_rho = -_logsumexp(exponents, axis=2)
    np.fill_diagonal(edges, False)
    return log_rho, edges


# --- the chain ----------------------------------------------------------------------------------------


def _chain(
    tables: list[np.ndarray], alpha: float, m: int, local: bool
) -> tuple[list[tuple[int, ...]], np.ndarray, np.ndarray]:
    """Profiles, log transition probabilities [P, P] (-inf off the mutation graph), response edges."""
    if len(tables) == 1:
        matrix = tables[0]
        n = matrix.shape[0]
        profiles = [(i,) for i in range(n)]
        if n == 1:
            return profiles, np.full((1, 1), -np.inf), np.zeros((1, 1), dtype=bool)
        log_rho, edges = _log_fixation_single(matrix, alpha, m, local)
        log_c = log_rho - np.log(n - 1)
        np.fill_diagonal(log_c, -np.inf)
        return profiles, log_c, edges
    shape = tables[0].shape
    profiles = [tuple(int(i) for i in index) for index in np.ndindex(*shape)]  # OpenSpiel's order
    count = len(profiles)
    eta = float(sum(n - 1 for n in shape))
    log_c = np.full((count, count), -np.inf)
    edges = np.zeros((count, count), dtype=bool)
    if eta == 0:
        return profiles, log_c, edges
    ids = np.arange(count).reshape(shape)
    scale = max(1.0, max(float(np.abs(t).max()) for t in tables))
    for k, n_k in enumerate(shape):
        # Every transition where population k switches from strategy a to b: the other
        # populations' strategies are the remaining axes, vectorised.
        table_k = np.moveaxis(tables[k], k, 0)  # [S_k, rest...]
        id_k = np.moveaxis(ids, k, 0)
        for a, b in itertools.permutations(range(n_k), 2):
            delta = (table_k[b] - table_k[a]).ravel()  # payoff change of the mutating population
            source = id_k[a].ravel()
            target = id_k[b].ravel()
            log_c[source, target] = log_fixation_constant(alpha * delta, m) - np.log(eta)
            edges[source, target] = delta >= -1e-12 * scale  # ties up to round-off count as neutral
    return profiles, log_c, edges


def stationary_distribution(log_transitions: np.ndarray, log: bool = False) -> np.ndarray:
    """Stationary distribution of an irreducible chain given log transition probabilities (GTH).

    Only the off-diagonal entries are used (the diagonal is whatever makes rows sum to 1), which
    is what makes GTH free of cancellation. Runs in linear space when every probability is well
    above underflow, in log space otherwise; O(P^3). With `log` the log-probabilities are
    returned (finite even where the probability underflows to 0).
    """
    log_p = np.array(log_transitions, dtype=np.float64)
    n = log_p.shape[0]
    if n == 1:
        return np.zeros(1) if log else np.ones(1)
    np.fill_diagonal(log_p, -np.inf)
    finite = log_p[np.isfinite(log_p)]
    if finite.size and finite.min() > _LINEAR_GTH_LOG_FLOOR:
        pi = _gth_linear(np.exp(log_p))
        if not log:
            return pi
        with np.errstate(divide="ignore"):
            return np.log(pi)
    log_pi = _gth_log(log_p)
    return log_pi if log else np.exp(log_pi)


def _gth_linear(p: np.ndarray) -> np.ndarray:
    n = p.shape[0]
    for k in range(n - 1, 0, -1):
        s = p[k, :k].sum()
        if s <= 0:
            raise SolverError("the alpha-rank chain is reducible (a state cannot be left); no unique distribution")
        p[:k, k] /= s
        p[:k, :k] += np.outer(p[:k, k], p[k, :k])
    x = np.zeros(n)
    x[0] = 1.0
    for j in range(1, n):
        x[j] = x[:j] @ p[:j, j]
    return x / x.sum()


def _gth_log(log_p: np.ndarray) -> np.ndarray:
    n = log_p.shape[0]
    with np.errstate(invalid="ignore"):
        for k in range(n - 1, 0, -1):
            s = _logsumexp(log_p[k, :k])
            if not np.isfinite(s):
                raise SolverError("the alpha-rank chain is reducible (a state cannot be left); no unique distribution")
            log_p[:k, k] -= s
            log_p[:k, :k] = np.logaddexp(log_p[:k, :k], log_p[:k, k, None] + log_p[None, k, :k])
        log_x = np.full(n, -np.inf)
        log_x[0] = 0.0
        for j in range(1, n):
            log_x[j] = _logsumexp(log_x[:j] + log_p[:j, j])
    return log_x - _logsumexp(log_x)


def _sink_components(edges: Any, pairs: tuple[np.ndarray, np.ndarray] | None = None) -> list[list[int]]:
    """Sink strongly connected components of a directed graph (closed communicating classes).

    `edges` is a dense boolean matrix or a sparse one; `pairs` (its edges as source and target
    arrays) saves recomputing them for a large sparse graph.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    graph = csr_matrix(edges)
    count, labels = connected_components(graph, directed=True, connection="strong")
    source, target = pairs if pairs is not None else graph.nonzero()
    leaves = np.zeros(count, dtype=bool)
    crossing = labels[source] != labels[target]
    leaves[labels[source][crossing]] = True
    members = np.flatnonzero(~leaves[labels])
    order = np.argsort(labels[members], kind="stable")
    members = members[order]
    splits = np.flatnonzero(np.diff(labels[members])) + 1
    components = [part.tolist() for part in np.split(members, splits)] if members.size else []
    return sorted(components, key=lambda c: c[0])


# --- the sparse chain (multi-population, large meta-games) -------------------------------------------


@dataclass
class _SparseChain:
    """The multi-population jump chain J = P / d, stored per population, split into blocks.

    `ids[k]` [R_k, n_k] numbers the profiles with population k's strategy on the last axis (the
    other populations' strategies flattened into R_k rows); `within[k]` [R_k, n_k, n_k] holds
    J[ids[k][r, a], ids[k][r, b]] for moves that stay in a block (0 elsewhere and on the
    diagonal). The moves between blocks are kept in log space, as the arrays `cross_*`.
    """

    ids: list[np.ndarray]
    within: list[np.ndarray]
    log_d: np.ndarray
    block: np.ndarray
    sinks: list[np.ndarray]
    cross_source: np.ndarray
    cross_target: np.ndarray
    cross_log: np.ndarray

    def sweep(self, v: np.ndarray) -> np.ndarray:
        """v J restricted to the moves inside blocks."""
        out = np.zeros_like(v)
        for idk, jump in zip(self.ids, self.within):
            out[idk] += np.einsum("ra,rab->rb", v[idk], jump)
        return out


def sparse_bytes(shape: tuple[int, ...]) -> int:
    """Estimated peak bytes of the sparse chain of a game with these strategy counts."""
    count = int(np.prod(shape))
    entries = count * sum(n - 1 for n in shape)
    # 8 bytes per entry for J, ~12 per response edge (half the entries) for the graph and its
    # components, chunked temporaries, and a few dozen bytes per profile.
    return int(entries * 14 + count * 200 + 64 * 2**20)


def _grouped_logsumexp(values: np.ndarray, order: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """logsumexp of `values` over groups: `order` sorts them by group, `starts` opens each group."""
    if values.size == 0:
        return np.zeros(0)
    ordered = values[order]
    top = np.maximum.reduceat(ordered, starts)
    shift = np.where(np.isfinite(top), top, 0.0)
    counts = np.diff(np.append(starts, ordered.size))
    with np.errstate(divide="ignore"):
        return shift + np.log(np.add.reduceat(np.exp(ordered - np.repeat(shift, counts)), starts))


def _groups(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sorting order, group starts and group keys of `keys` (for `_grouped_logsumexp`)."""
    order = np.argsort(keys, kind="stable")
    ordered = keys[order]
    starts = np.flatnonzero(np.r_[True, ordered[1:] != ordered[:-1]]) if keys.size else np.zeros(0, dtype=np.int64)
    return order, starts, ordered[starts] if keys.size else ordered


def _sparse_chain(tables: list[np.ndarray], alpha: float, m: int, chunk: int = 1 << 22) -> _SparseChain:
    """Build the jump chain of a multi-population game without its P x P matrix (see `_SparseChain`)."""
    from scipy.sparse import coo_matrix

    shape = tables[0].shape
    count = int(np.prod(shape))
    eta = sum(n - 1 for n in shape)
    ids_all = np.arange(count, dtype=np.int64).reshape(shape)
    scale = max(1.0, max(float(np.abs(t).max()) for t in tables))
    ids, logs, sources, targets = [], [], [], []
    for k, n in enumerate(shape):
        table = np.moveaxis(tables[k], k, -1).reshape(-1, n)
        idk = np.moveaxis(ids_all, k, -1).reshape(-1, n)
        log_c = np.empty((table.shape[0], n, n))
        step = max(1, chunk // (n * n))
        for start in range(0, table.shape[0], step):
            rows = slice(start, start + step)
            delta = table[rows, None, :] - table[rows, :, None]  # [r, a, b]: gain of the move a -> b
            log_c[rows] = log_fixation_constant(alpha * delta, m) - np.log(eta)
            edge = delta >= -1e-12 * scale  # ties up to round-off count as neutral
            edge[:, np.arange(n), np.arange(n)] = False
            r, a, b = np.nonzero(edge)
            sources.append(idk[start + r, a].astype(np.int32))
            targets.append(idk[start + r, b].astype(np.int32))
        log_c[:, np.arange(n), np.arange(n)] = -np.inf
        ids.append(idk)
        logs.append(log_c)
    source, target = np.concatenate(sources), np.concatenate(targets)
    del sources, targets
    graph = coo_matrix((np.ones(source.size, dtype=np.int8), (source, target)), shape=(count, count)).tocsr()
    sinks = [np.asarray(c, dtype=np.int64) for c in _sink_components(graph, (source, target))]
    del graph, source, target
    block = np.full(count, len(sinks), dtype=np.int64)  # the transient profiles: one block
    for i, component in enumerate(sinks):
        block[component] = i
    # Exit rates d_s (log space) and the jump chain J = P / d.
    top = np.full(count, -np.inf)
    for idk, log_c in zip(ids, logs):
        top[idk] = np.maximum(top[idk], log_c.max(axis=2))
    total = np.zeros(count)
    for idk, log_c in zip(ids, logs):
        total[idk] += np.exp(log_c - top[idk][:, :, None]).sum(axis=2)
    log_d = top + np.log(total)
    cross_s, cross_t, cross_l = [], [], []
    for idk, log_c in zip(ids, logs):
        log_c -= log_d[idk][:, :, None]
        blocks = block[idk]
        step = max(1, chunk // (idk.shape[1] ** 2))
        for start in range(0, idk.shape[0], step):
            rows = slice(start, start + step)
            part = log_c[rows]
            crossing = blocks[rows, :, None] != blocks[rows, None, :]
            r, a, b = np.nonzero(crossing)
            cross_s.append(idk[start + r, a])
            cross_t.append(idk[start + r, b])
            cross_l.append(part[r, a, b])
            part[crossing] = -np.inf
            np.exp(part, out=part)
    return _SparseChain(
        ids=ids,
        within=logs,
        log_d=log_d,
        block=block,
        sinks=sinks,
        cross_source=np.concatenate(cross_s),
        cross_target=np.concatenate(cross_t),
        cross_log=np.concatenate(cross_l),
    )


def _sparse_solve(chain: _SparseChain, tol: float, max_iterations: int) -> np.ndarray:
    """log of the stationary x = pi d of the jump chain, by iterative aggregation-disaggregation."""
    blocks = int(chain.block.max()) + 1
    if blocks > MAX_BLOCKS:
        raise SolverError(
            f"the sparse alpha-rank chain has {len(chain.sinks)} sink classes; its coarse chain (GTH, cubic "
            f"in their number, once per step) is limited to {MAX_BLOCKS} blocks"
        )
    sizes = np.bincount(chain.block, minlength=blocks).astype(np.float64)
    source, target, log_j = chain.cross_source, chain.cross_target, chain.cross_log
    src_block, tgt_block = chain.block[source], chain.block[target]
    coarse_order, coarse_starts, coarse_keys = _groups(src_block * blocks + tgt_block)
    in_order, in_starts, in_keys = _groups(target)
    v = 1.0 / sizes[chain.block]
    log_xi = np.full(blocks, -np.log(blocks))
    quiet = 0
    for iteration in range(max_iterations):
        with np.errstate(divide="ignore"):
            log_v = np.log(v)
        flow = log_v[source] + log_j
        coarse = np.full(blocks * blocks, -np.inf)
        coarse[coarse_keys] = _grouped_logsumexp(flow, coarse_order, coarse_starts)
        new_xi = stationary_distribution(coarse.reshape(blocks, blocks), log=True) if blocks > 1 else np.zeros(1)
        inflow = _grouped_logsumexp(flow + new_xi[src_block] - new_xi[tgt_block], in_order, in_starts)
        y = chain.sweep(v)
        y[in_keys] += np.exp(inflow)
        y /= np.bincount(chain.block, weights=y, minlength=blocks)[chain.block]
        y = 0.5 * (v + y)  # lazy: a block that is (nearly) a cycle would otherwise oscillate
        live = y > 1e-280
        change = float(np.max(np.abs(y[live] - v[live]) / y[live], initial=0.0))
        change = max(change, float(np.max(np.abs(new_xi - log_xi))))
        v, log_xi = y, new_xi
        quiet = quiet + 1 if change < tol else 0
        if quiet >= 3:
            break
    else:
        raise SolverError(
            f"the sparse alpha-rank iteration did not converge in {max_iterations} steps "
            f"(componentwise relative change {change:.2g}, tolerance {tol:g})"
        )
    with np.errstate(divide="ignore"):
        return log_xi[chain.block] + np.log(v)


def _class_log_chain(tables: list[np.ndarray], component: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Payoff changes [c, c] of the moves inside a set of profiles, and which pairs are moves."""
    shape = tables[0].shape
    coords = np.array(np.unravel_index(component, shape)).T  # [c, N]
    payoff = np.stack([t[tuple(coords.T)] for t in tables])  # [N, c]
    differ = coords[:, None, :] != coords[None, :, :]
    move = differ.sum(axis=2) == 1
    mover = differ.argmax(axis=2)
    delta = payoff[mover, np.arange(len(component))[None, :]] - payoff[mover, np.arange(len(component))[:, None]]
    return delta, move


def _class_pi(tables: list[np.ndarray], chain: _SparseChain, component: np.ndarray, alpha: float, m: int,
              tol: float, max_iterations: int) -> np.ndarray:
    """Stationary distribution of the chain restricted to a sink class (the dense path's `classes[i].pi`)."""
    if len(component) == 1:
        return np.ones(1)
    if len(component) <= DENSE_CLASS:
        delta, move = _class_log_chain(tables, component.tolist())
        eta = sum(n - 1 for n in tables[0].shape)
        log_c = np.where(move, log_fixation_constant(alpha * delta, m) - np.log(eta), -np.inf)
        return stationary_distribution(log_c)
    # Power iteration on the restricted jump chain J[s, r] / w_s (w_s: the part of row s inside the class).
    count = chain.block.size
    w = np.zeros(count)
    for idk, jump in zip(chain.ids, chain.within):
        w[idk] += jump.sum(axis=2)
    inside = np.zeros(count, dtype=bool)
    inside[component] = True
    y = inside / inside.sum()
    quiet = 0
    for _ in range(max_iterations):
        z = chain.sweep(np.where(inside, y / np.where(inside, w, 1.0), 0.0))
        z = 0.5 * (y + np.where(inside, z, 0.0) / z[inside].sum())
        live = z > 1e-280
        change = float(np.max(np.abs(z[live] - y[live]) / z[live]))
        y = z
        quiet = quiet + 1 if change < tol else 0
        if quiet >= 3:
            break
    else:
        raise SolverError(f"the sparse alpha-rank class distribution did not converge in {max_iterations} steps")
    with np.errstate(divide="ignore"):
        log_pi = np.log(y[component]) - np.log(w[component]) - chain.log_d[component]
    return np.exp(log_pi - _logsumexp(log_pi))


def _sparse_alpharank(
    tables: list[np.ndarray], alpha: float, m: int, tol: float, max_iterations: int = 20_000
) -> tuple[np.ndarray, list[list[int]], list[np.ndarray]]:
    """pi, the sink classes and their own distributions, through the sparse chain."""
    count = int(np.prod(tables[0].shape))
    if count == 1:
        return np.ones(1), [[0]], [np.ones(1)]
    chain = _sparse_chain(tables, alpha, m)
    log_pi = _sparse_solve(chain, tol, max_iterations) - chain.log_d
    pi = np.exp(log_pi - _logsumexp(log_pi))
    class_pis = [_class_pi(tables, chain, c, alpha, m, tol, max_iterations) for c in chain.sinks]
    return pi, [c.tolist() for c in chain.sinks], class_pis


# --- the front door -------------------------------------------------------------------------------------


def alpharank(
    payoffs: Any,
    alpha: float = 100.0,
    population_size: int = 50,
    local: bool = False,
    symmetric: bool = False,
    action_names: Any = None,
    method: str = "auto",
    tol: float = 1e-13,
) -> AlphaRankResult:
    """Alpha-rank of a game: a NormalFormGame (one population per player, or one with `symmetric`),
    a single square payoff matrix (one population), or a list of payoff tables in OpenSpiel's
    convention ([M] for one population, [A_0, ..., A_{N-1}] for N populations).

    `local` selects the local selection model (single population only; see the module docstring).
    `action_names` (one list per population) labels the profiles of raw payoff tables.
    `method`: "dense" (GTH on the P x P chain), "sparse" (multi-population only: aggregation-
    disaggregation on the jump chain, to componentwise relative change `tol`), or "auto" (sparse
    for multi-population games with more than SPARSE_ABOVE profiles).
    """
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float, np.floating, np.integer)) or not (
        np.isfinite(alpha) and alpha >= 0
    ):
        raise SolverError(f"alpha must be a finite number >= 0, got {alpha!r}")
    if isinstance(population_size, bool) or not isinstance(population_size, (int, np.integer)) or population_size < 2:
        raise SolverError(f"population size must be an integer >= 2, got {population_size!r}")
    if method not in ("auto", "dense", "sparse"):
        raise SolverError(f"method must be 'auto', 'dense' or 'sparse', got {method!r}")
    m = int(population_size)
    tables, names = _tables(payoffs, symmetric)
    single = len(tables) == 1
    count = tables[0].shape[0] if single else int(np.prod(tables[0].shape))
    if single and method == "sparse":
        raise SolverError("the sparse chain is for multi-population games; one population has one state per strategy")
    sparse = not single and (method == "sparse" or (method == "auto" and count > SPARSE_ABOVE))
    if sparse and sparse_bytes(tables[0].shape) > MAX_SPARSE_BYTES:
        raise SolverError(
            f"alpha-rank over {count} profiles (payoff shape {list(tables[0].shape)}) needs about "
            f"{sparse_bytes(tables[0].shape) / 2**30:.1f} GiB for its sparse chain; the limit is "
            f"{MAX_SPARSE_BYTES / 2**30:.0f} GiB"
        )
    if not sparse and count > MAX_PROFILES:
        raise SolverError(
            f"alpha-rank over {count} profiles (payoff shape {list(tables[0].shape)}) needs a dense "
            f"{count} x {count} chain; at most {MAX_PROFILES} profiles are ranked densely "
            "(method 'auto' or 'sparse' ranks larger multi-population games)"
        )
    sizes = tables[0].shape[:1] if single else tables[0].shape
    if action_names is not None:
        names = [[str(a) for a in population] for population in action_names]
        if len(names) != len(sizes) or any(len(n) != size for n, size in zip(names, sizes)):
            raise PayoffError(f"action_names must give {list(sizes)} names (one list per population)")
    if names is None:
        names = [[str(i) for i in range(n)] for n in sizes]
    if sparse:
        profiles = [tuple(int(i) for i in index) for index in np.ndindex(*sizes)]
        pi, components, class_pis = _sparse_alpharank(tables, float(alpha), m, tol)
    else:
        profiles, log_c, edges = _chain(tables, float(alpha), m, local and single)
        pi = stationary_distribution(log_c)
        components = _sink_components(edges)
        class_pis = [stationary_distribution(log_c[np.ix_(c, c)]) for c in components]
    labels = [tuple(names[k][a] for k, a in enumerate(profile)) for profile in profiles]
    classes = [
        AlphaRankClass(
            profiles=[profiles[i] for i in component],
            labels=[labels[i] for i in component],
            mass=float(pi[component].sum()),
            pi=class_pi,
        )
        for component, class_pi in zip(components, class_pis)
    ]
    classes.sort(key=lambda c: -c.mass)
    return AlphaRankResult(
        pi=pi,
        profiles=profiles,
        labels=labels,
        alpha=float(alpha),
        population_size=m,
        local=bool(local and single),
        single_population=single,
        classes=classes,
    )
