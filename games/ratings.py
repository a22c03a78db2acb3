"""Elo ratings: a Bradley-Terry fit of a results matrix, and incremental Elo with an uncertainty.

Scale: the Elo scale, P(i beats j) = 1 / (1 + 10^(-(r_i - r_j) / 400)), i.e. a logistic model in
beta (r_i - r_j) with beta = ln(10) / 400. Draws count as half a win for each side.

Fit (`fit_elo`): the maximum a-posteriori ratings under independent Gaussian priors
N(0, prior_sd^2) per player, by Newton's method (scipy's trust-region `trust-exact`, with exact
gradient and Hessian). The likelihood only sees rating differences; the weak prior (default
sd 1000 Elo: the information of about an eighth of one game between equals) makes the optimum unique, finite when a player never
lost or never won, and puts the mean rating at exactly 0 (the gradient of the likelihood sums to
0, so at the optimum sum_i r_i / prior_sd^2 = 0). Ratings are reported relative to that anchor:
mean 0 (pass `offset=1500` for the chess convention). Standard deviations come from the inverse
of the observed Fisher information (the Hessian of the negative log posterior) projected onto the
mean-zero subspace, i.e. the uncertainty of each rating relative to the pool's mean; the pool's
absolute level is fixed by convention, not estimated.

Incremental (`EloRating`): classic Elo updates r_a += K (s - E) with a k-factor, and, per player, a
Glicko-1 rating deviation (Glickman 1999) tracked from the same games: the standard deviation of a
Gaussian belief about the player's strength, shrunk by the information each game carries
(1/RD'^2 = 1/RD^2 + q^2 g(RD_opp)^2 E (1 - E)) and widened by `rd_drift` per game for players
whose strength changes. With `k_factor=None` the mean update is Glicko-1's too (an adaptive K
= q RD'^2 g(RD_opp)), so new players move fast and established ones slowly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from games.errors import PayoffError, SolverError

ELO_SCALE = 400.0 / math.log(10.0)  # rating points per unit of log-odds
BETA = 1.0 / ELO_SCALE  # log-odds per rating point (Glicko's q)


def expected_score(rating_a: float, rating_b: float) -> float:
    """Probability that a player rated `rating_a` beats one rated `rating_b` (draws as half)."""
    return 1.0 / (1.0 + 10.0 ** (-(rating_a - rating_b) / 400.0))


@dataclass
class EloFit:
    """Ratings fitted to a results matrix, with their standard deviations (see the module docstring)."""

    ratings: np.ndarray
    stddev: np.ndarray
    names: list[str]
    games: np.ndarray  # games played between each pair (wins both ways plus draws)
    log_likelihood: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form, as printed by `marl eval elo --json`."""
        return {
            "names": list(self.names),
            "ratings": [float(r) for r in self.ratings],
            "stddev": [float(s) for s in self.stddev],
            "games": [float(g) for g in self.games.sum(axis=1)],
            "log_likelihood": float(self.log_likelihood),
        }


# Bounds on a results matrix: the fit inverts an n x n Hessian (O(n^3)), and counts past
# MAX_COUNT lose the precision of a float64 sum.
MAX_PLAYERS = 2000
MAX_COUNT = 1e12


def _matrix(data: Any, what: str, n: int | None = None) -> np.ndarray:
    try:
        raw = np.asarray(data)
    except (TypeError, ValueError, OverflowError):
        raise PayoffError(f"{what} must be a square matrix of numbers (it is ragged or not numeric)") from None
    if raw.dtype.kind not in "iuf" or raw.dtype.kind == "b":
        # Strings, booleans and objects are not counts, even where numpy would convert them.
        raise PayoffError(f"{what} must be a square matrix of numbers (it is ragged or holds non-numbers)")
    if raw.ndim != 2 or raw.shape[0] != raw.shape[1]:
        raise PayoffError(f"{what} must be a square matrix, got shape {raw.shape}")
    if raw.shape[0] > MAX_PLAYERS:
        raise PayoffError(f"{what} is {raw.shape[0]}x{raw.shape[0]}; at most {MAX_PLAYERS} players are rated")
    array = raw.astype(np.float64)
    if n is not None and array.shape[0] != n:
        raise PayoffError(f"{what} is {array.shape[0]}x{array.shape[0]} but wins is {n}x{n}")
    if not np.all(np.isfinite(array)):
        raise PayoffError(f"{what} contains a non-finite entry")
    if np.any(array < 0):
        i, j = (int(k) for k in np.argwhere(array < 0)[0])
        raise PayoffError(f"{what}[{i}][{j}] is {array[i, j]}; counts cannot be negative")
    if np.any(array > MAX_COUNT):
        i, j = (int(k) for k in np.argwhere(array > MAX_COUNT)[0])
        raise PayoffError(f"{what}[{i}][{j}] is {array[i, j]:g}; counts above {MAX_COUNT:g} are not read")
    if np.any(np.diag(array) != 0):
        i = int(np.flatnonzero(np.diag(array) != 0)[0])
        raise PayoffError(f"{what}[{i}][{i}] is {array[i, i]}; a player does not play itself")
    return array


# The prior's sd in Elo points: below MIN_PRIOR_SD its precision (1 / sd^2) swamps every result
# (and overflows as sd -> 0); above MAX_PRIOR_SD it is numerically no prior at all.
MIN_PRIOR_SD = 1e-3
MAX_PRIOR_SD = 1e9


def fit_elo(
    wins: Any,
    draws: Any | None = None,
    names: Sequence[str] | None = None,
    prior_sd: float = 1000.0,
    offset: float = 0.0,
) -> EloFit:
    """Bradley-Terry (Elo-scale) ratings from wins[i][j] = wins of i over j, by MAP with a tiny prior.

    `draws[i][j]` (symmetric) counts draws between i and j, each a half win both ways. Returns
    ratings with mean `offset` and their standard deviations relative to the mean.
    """
    from scipy.optimize import minimize

    w = _matrix(wins, "wins")
    n = w.shape[0]
    if n < 2:
        raise PayoffError(f"ratings need at least 2 players, got {n}")
    if draws is not None:
        d = _matrix(draws, "draws", n)
        if not np.allclose(d, d.T, rtol=0, atol=1e-12):
            i, j = (int(k) for k in np.argwhere(~np.isclose(d, d.T, rtol=0, atol=1e-12))[0])
            raise PayoffError(f"draws must be symmetric: draws[{i}][{j}] = {d[i, j]} but draws[{j}][{i}] = {d[j, i]}")
        w = w + d / 2.0
    if names is None:
        names = [f"player_{i}" for i in range(n)]
    else:
        names = [str(x) for x in names]
        if len(names) != n:
            raise PayoffError(f"{len(names)} names for {n} players")
    if isinstance(prior_sd, bool) or not isinstance(prior_sd, (int, float, np.integer, np.floating)) or not (
        math.isfinite(prior_sd) and MIN_PRIOR_SD <= prior_sd <= MAX_PRIOR_SD
    ):
        raise SolverError(f"prior_sd must be a number in [{MIN_PRIOR_SD:g}, {MAX_PRIOR_SD:g}] (Elo points), got {prior_sd!r}")
    if isinstance(offset, bool) or not isinstance(offset, (int, float, np.integer, np.floating)) or not math.isfinite(offset):
        raise SolverError(f"offset must be a finite number, got {offset!r}")
    games = w + w.T
    precision = 1.0 / prior_sd**2

    def objective(r: np.ndarray) -> tuple[float, np.ndarray]:
        """Negative log posterior and its gradient."""
        diff = BETA * (r[:, None] - r[None, :])
        # -log sigmoid(x) = log(1 + e^-x), computed without overflow.
        nll = float(np.sum(w * np.logaddexp(0.0, -diff))) + 0.5 * precision * float(r @ r)
        p = 1.0 / (1.0 + np.exp(-diff))  # p[i, j] = P(i beats j)
        grad = -BETA * np.sum(w - games * p, axis=1) + precision * r
        return nll, grad

    def hessian(r: np.ndarray) -> np.ndarray:
        """Hessian of the negative log posterior (for trust-exact)."""
        return _hessian(r, games, precision)

    result = minimize(
        objective, np.zeros(n), jac=True, hess=hessian, method="trust-exact", options={"gtol": 1e-10, "maxiter": 500}
    )
    if not result.success and float(np.abs(result.jac).max()) > 1e-6:
        raise SolverError(f"the Elo fit did not converge: {result.message}")
    ratings = result.x - result.x.mean()  # the prior makes the mean 0 already; remove round-off
    h = _hessian(ratings, games, precision)
    projector = np.eye(n) - np.full((n, n), 1.0 / n)
    covariance = projector @ np.linalg.inv(h) @ projector
    stddev = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    diff = BETA * (ratings[:, None] - ratings[None, :])
    log_likelihood = -float(np.sum(w * np.logaddexp(0.0, -diff)))
    return EloFit(ratings + offset, stddev, list(names), games, log_likelihood)


def _hessian(r: np.ndarray, games: np.ndarray, precision: float) -> np.ndarray:
    """Hessian of the negative log posterior: beta^2 times the graph Laplacian of n_ij p_ij (1 - p_ij)."""
    diff = BETA * (r[:, None] - r[None, :])
    p = 1.0 / (1.0 + np.exp(-diff))
    weights = BETA**2 * games * p * (1.0 - p)
    h = -weights
    np.fill_diagonal(h, weights.sum(axis=1) - np.diag(weights))
    return h + precision * np.eye(len(r))


# --- incremental Elo -----------------------------------------------------------------------------------


def _g(rd: float) -> float:
    """Glicko's attenuation of a rating difference by the opponent's uncertainty."""
    return 1.0 / math.sqrt(1.0 + 3.0 * BETA**2 * rd**2 / math.pi**2)


class EloRating:
    """Incremental Elo ratings (k-factor updates) with a Glicko-1 rating deviation per player."""

    def __init__(
        self,
        k_factor: float | None = 32.0,
        initial_rating: float = 0.0,
        initial_rd: float = 350.0,
        rd_drift: float = 0.0,
    ) -> None:
        if k_factor is not None and not (math.isfinite(k_factor) and k_factor > 0):
            raise SolverError(f"k_factor must be a positive number or None, got {k_factor!r}")
        if not (math.isfinite(initial_rd) and initial_rd > 0):
            raise SolverError(f"initial_rd must be a positive number, got {initial_rd!r}")
        if not (math.isfinite(rd_drift) and rd_drift >= 0):
            raise SolverError(f"rd_drift must be a number >= 0, got {rd_drift!r}")
        if not math.isfinite(initial_rating):
            raise SolverError(f"initial_rating must be finite, got {initial_rating!r}")
        self.k_factor = k_factor
        self.initial_rating = float(initial_rating)
        self.initial_rd = float(initial_rd)
        self.rd_drift = float(rd_drift)
        self.ratings: dict[str, float] = {}
        self.deviations: dict[str, float] = {}
        self.games: dict[str, int] = {}

    def add(self, name: str) -> None:
        """Register a player at the initial rating and deviation (no-op if already known)."""
        if name not in self.ratings:
            self.ratings[name] = self.initial_rating
            self.deviations[name] = self.initial_rd
            self.games[name] = 0

    def rating(self, name: str) -> float:
        """Current rating of `name` (the initial rating if it has not played)."""
        return self.ratings.get(name, self.initial_rating)

    def deviation(self, name: str) -> float:
        """Current rating deviation (Glicko-1 RD, rating points) of `name`."""
        return self.deviations.get(name, self.initial_rd)

    def expected(self, a: str, b: str) -> float:
        """Expected score of `a` against `b` under the current ratings."""
        return expected_score(self.rating(a), self.rating(b))

    def update(self, a: str, b: str, score: float) -> tuple[float, float]:
        """Record one game, `score` = 1 (a won), 0.5 (draw) or 0 (b won); returns the new ratings."""
        if a == b:
            raise SolverError(f"a player cannot play itself ({a!r})")
        if not (isinstance(score, (int, float)) and not isinstance(score, bool) and 0.0 <= score <= 1.0):
            raise SolverError(f"score must be a number in [0, 1], got {score!r}")
        self.add(a)
        self.add(b)
        ra, rb = self.ratings[a], self.ratings[b]
        # Drift first: uncertainty grows between games for a strength that may have changed.
        da = min(math.hypot(self.deviations[a], self.rd_drift), self.initial_rd)
        db = min(math.hypot(self.deviations[b], self.rd_drift), self.initial_rd)
        new_a, new_da = self._one_side(ra, da, rb, db, score)
        new_b, new_db = self._one_side(rb, db, ra, da, 1.0 - score)
        self.ratings[a], self.deviations[a] = new_a, new_da
        self.ratings[b], self.deviations[b] = new_b, new_db
        self.games[a] += 1
        self.games[b] += 1
        return new_a, new_b

    def _one_side(self, r: float, rd: float, r_opp: float, rd_opp: float, score: float) -> tuple[float, float]:
        g = _g(rd_opp)
        e = 1.0 / (1.0 + 10.0 ** (-g * (r - r_opp) / 400.0))
        information = BETA**2 * g**2 * e * (1.0 - e)  # 1 / d^2 in Glicko's notation
        new_rd = 1.0 / math.sqrt(1.0 / rd**2 + information)
        if self.k_factor is None:
            new_r = r + BETA * new_rd**2 * g * (score - e)
        else:
            new_r = r + self.k_factor * (score - expected_score(r, r_opp))
        return new_r, new_rd

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: ratings, deviations and games per player."""
        return {
            "ratings": dict(self.ratings),
            "deviations": dict(self.deviations),
            "games": dict(self.games),
            "k_factor": self.k_factor,
        }
