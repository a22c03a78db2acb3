"""Multi-armed bandits (seed A13.194–A13.201): stochastic and adversarial arms, ε-greedy, UCB1, Thompson sampling, EXP3.

A K-armed bandit (A13.194) pays a reward r_t ~ p_{a_t} for the arm a_t chosen at step t. The
regret after T steps is R(T) = Σ_a Δ(a) E[N_a(T)] with gaps Δ(a) = μ* − μ(a) (A13.194, A13.195);
`simulate` records the pseudo-regret Σ_t Δ(a_t) of every run, the quantity whose expectation is
R(T).

Everything here is vectorised over runs: a learner holds its statistics as arrays ``[runs, K]``
and chooses one arm per run per step, so a thousand independent runs cost one numpy call per step
(1000 runs of 100,000 steps: 18 s for ε-greedy to 94 s for Thompson sampling here,
`bench/bandits.py`). The field's bandit libraries (MABWiser, PyBandits) run one bandit per
object, so 1000 runs would be 1000 Python calls a step; that is why the algorithms are written
here.

Environments:

- `BernoulliBandit` (rewards in {0, 1}) and `GaussianBandit` (unit-variance by default): the
  stochastic setting, each run an independent copy.
- `AdversarialBandit`: an oblivious adversary's reward table ``[T, K]`` fixed in advance, the
  setting EXP3 is built for.

Learners, each ``select(rng) -> arms [runs]`` then ``update(arms, rewards)``:

- `EpsilonGreedy` — A13.196: sample averages Q(a) by the incremental rule
  Q ← Q + (r − Q)/n(a); with probability ε a uniform arm, else argmax Q (ties broken uniformly).
- `UCB1` — A13.198 (Auer, Cesa-Bianchi & Fischer 2002): each arm once, then
  argmax Q(a) + c √(ln k / n(a)) with k the pulls so far; c = √2 is the paper's UCB1. Its
  finite-time bound (Theorem 1) is `ucb1_regret_bound`. The confidence width is Hoeffding's
  inequality (A13.199) solved for a deviation with probability k^{-4}.
- `BetaThompson` — A13.200, A13.201: a Beta(α, β) posterior per arm, one sample per arm, the
  largest sample's arm; α += r, β += 1 − r. `GaussianThompson`: the conjugate normal posterior of
  each arm's mean under a known reward variance σ² (A13.200's "Gaussian prior").
- `Exp3` — Auer, Cesa-Bianchi, Freund & Schapire (2002, "The nonstochastic multiarmed bandit
  problem"): weights w, probabilities p = (1 − γ) w/Σw + γ/K, importance-weighted reward
  estimate r/p(a) for the arm played, w(a) ← w(a) exp(γ r/(p(a) K)). Weights are kept as logs.
  `exp3_gamma` and `exp3_regret_bound` are the paper's Corollary 3.2 tuning and bound;
  `exp3_self_play` runs two EXP3 players on a matrix game (the repeated-game setting), whose
  average strategies approach a Nash equilibrium in two-player zero-sum games.

The Lai–Robbins lower bound (A13.197): every uniformly good policy has
lim inf R(T)/log T ≥ Σ_{Δ(a)>0} Δ(a)/KL(p_a ‖ p_{a*}) (`lai_robbins_constant`), the slope that
Thompson sampling attains for Bernoulli arms (Kaufmann, Korda & Munos 2012); `log_slope` fits a
regret curve's slope against ln T.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, Sequence

import numpy as np

from marl.errors import ConfigError

__all__ = [
    "AdversarialBandit",
    "BanditRun",
    "BernoulliBandit",
    "BetaThompson",
    "EpsilonGreedy",
    "Exp3",
    "GaussianBandit",
    "GaussianThompson",
    "SelfPlayRun",
    "UCB1",
    "bernoulli_kl",
    "exp3_gamma",
    "exp3_regret_bound",
    "exp3_self_play",
    "lai_robbins_constant",
    "log_slope",
    "simulate",
    "ucb1_regret_bound",
]


def _means(means: Any, name: str = "means") -> np.ndarray:
    array = np.asarray(means, dtype=np.float64)
    if array.ndim != 1 or array.size < 2:
        raise ConfigError(f"{name}: expected a list of at least 2 arm means, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ConfigError(f"{name}: every arm mean must be finite")
    return array


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{name}: expected an integer of at least 1, got {value!r}")
    return int(value)


# --- environments --------------------------------------------------------------------------------


class BernoulliBandit:
    """K Bernoulli arms: arm a pays 1 with probability ``means[a]``, else 0."""

    def __init__(self, means: Sequence[float]) -> None:
        self.means = _means(means)
        if np.any((self.means < 0) | (self.means > 1)):
            raise ConfigError("means: Bernoulli arm means must lie in [0, 1]")

    @property
    def num_arms(self) -> int:
        return self.means.size

    def pull(self, rng: np.random.Generator, arms: np.ndarray, step: int) -> np.ndarray:
        return (rng.random(arms.shape) < self.means[arms]).astype(np.float64)

    def expected(self, step: int) -> np.ndarray:
        """The arms' expected rewards at `step` (the same at every step)."""
        return self.means


class GaussianBandit:
    """K Gaussian arms: arm a pays N(means[a], stds[a]²) (the book's 10-armed testbed uses stds 1)."""

    def __init__(self, means: Sequence[float], stds: float | Sequence[float] = 1.0) -> None:
        self.means = _means(means)
        self.stds = np.broadcast_to(np.asarray(stds, dtype=np.float64), self.means.shape).copy()
        if np.any(self.stds <= 0) or not np.all(np.isfinite(self.stds)):
            raise ConfigError("stds: every arm's standard deviation must be a finite number > 0")

    @property
    def num_arms(self) -> int:
        return self.means.size

    def pull(self, rng: np.random.Generator, arms: np.ndarray, step: int) -> np.ndarray:
        return self.means[arms] + self.stds[arms] * rng.standard_normal(arms.shape)

    def expected(self, step: int) -> np.ndarray:
        return self.means


class AdversarialBandit:
    """An oblivious adversary: ``rewards[t, a]`` in [0, 1], fixed before play, paid to every run alike."""

    def __init__(self, rewards: Any) -> None:
        table = np.asarray(rewards, dtype=np.float64)
        if table.ndim != 2 or table.shape[1] < 2 or table.shape[0] < 1:
            raise ConfigError(f"rewards: expected a table [T, K] with K >= 2 arms, got shape {table.shape}")
        if np.any((table < 0) | (table > 1)) or not np.all(np.isfinite(table)):
            raise ConfigError("rewards: every reward of an adversarial bandit must lie in [0, 1]")
        self.rewards = table

    @property
    def num_arms(self) -> int:
        return self.rewards.shape[1]

    def pull(self, rng: np.random.Generator, arms: np.ndarray, step: int) -> np.ndarray:
        return self.rewards[step, arms]

    def expected(self, step: int) -> np.ndarray:
        return self.rewards[step]


class Bandit(Protocol):
    num_arms: int

    def pull(self, rng: np.random.Generator, arms: np.ndarray, step: int) -> np.ndarray: ...

    def expected(self, step: int) -> np.ndarray: ...


# --- learners ------------------------------------------------------------------------------------


def _argmax_random_ties(values: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Per row, the index of the largest value, ties broken uniformly at random."""
    best = values >= values.max(axis=1, keepdims=True)
    return np.argmax(np.where(best, rng.random(values.shape), -1.0), axis=1)


class _SampleAverages:
    """Pull counts n(a) and sample means Q(a) per run, by the incremental rule of A13.196."""

    def __init__(self, runs: int, num_arms: int, initial: float = 0.0) -> None:
        self.runs = _positive_int(runs, "runs")
        self.num_arms = _positive_int(num_arms, "num_arms")
        self.counts = np.zeros((self.runs, self.num_arms))
        self.values = np.full((self.runs, self.num_arms), float(initial))
        self.steps = 0
        self._rows = np.arange(self.runs)

    def update(self, arms: np.ndarray, rewards: np.ndarray) -> None:
        rows = self._rows
        self.counts[rows, arms] += 1.0
        self.values[rows, arms] += (rewards - self.values[rows, arms]) / self.counts[rows, arms]
        self.steps += 1


class EpsilonGreedy(_SampleAverages):
    """ε-greedy on sample averages (A13.196); `initial` > 0 gives optimistic initial values."""

    def __init__(self, runs: int, num_arms: int, epsilon: float = 0.1, initial: float = 0.0) -> None:
        if not 0.0 <= epsilon <= 1.0:
            raise ConfigError(f"epsilon: expected a probability in [0, 1], got {epsilon!r}")
        super().__init__(runs, num_arms, initial)
        self.epsilon = float(epsilon)

    def select(self, rng: np.random.Generator) -> np.ndarray:
        greedy = _argmax_random_ties(self.values, rng)
        explore = rng.random(self.runs) < self.epsilon
        return np.where(explore, rng.integers(0, self.num_arms, self.runs), greedy)


class UCB1(_SampleAverages):
    """UCB1 (A13.198): each arm once, then argmax Q(a) + c √(ln k / n(a)), k = pulls so far."""

    def __init__(self, runs: int, num_arms: int, c: float = math.sqrt(2.0)) -> None:
        if not c > 0:
            raise ConfigError(f"c: expected an exploration constant > 0, got {c!r}")
        super().__init__(runs, num_arms)
        self.c = float(c)

    def indices(self) -> np.ndarray:
        """The upper confidence indices ``[runs, K]``; an arm never pulled has index +inf."""
        with np.errstate(divide="ignore", invalid="ignore"):
            bonus = self.c * np.sqrt(math.log(max(self.steps, 1)) / self.counts)
        return np.where(self.counts > 0, self.values + bonus, np.inf)

    def select(self, rng: np.random.Generator) -> np.ndarray:
        if self.steps < self.num_arms:  # the initial round: arm k at step k
            return np.full(self.runs, self.steps, dtype=np.int64)
        return _argmax_random_ties(self.indices(), rng)


class BetaThompson:
    """Thompson sampling for Bernoulli arms with Beta(α, β) posteriors (A13.200, A13.201)."""

    def __init__(self, runs: int, num_arms: int, alpha: float = 1.0, beta: float = 1.0) -> None:
        if not (alpha > 0 and beta > 0):
            raise ConfigError(f"alpha, beta: the Beta prior's pseudo-counts must be > 0, got {alpha!r}, {beta!r}")
        self.runs = _positive_int(runs, "runs")
        self.num_arms = _positive_int(num_arms, "num_arms")
        self.alpha = np.full((self.runs, self.num_arms), float(alpha))
        self.beta = np.full((self.runs, self.num_arms), float(beta))
        self._rows = np.arange(self.runs)

    def posterior_mean(self) -> np.ndarray:
        return self.alpha / (self.alpha + self.beta)

    def select(self, rng: np.random.Generator) -> np.ndarray:
        return np.argmax(rng.beta(self.alpha, self.beta), axis=1)

    def update(self, arms: np.ndarray, rewards: np.ndarray) -> None:
        self.alpha[self._rows, arms] += rewards
        self.beta[self._rows, arms] += 1.0 - rewards


class GaussianThompson:
    """Thompson sampling for Gaussian arms of known variance σ²: prior N(μ0, σ0²) on each arm's mean.

    After n rewards with sum S the posterior is normal with precision 1/σ0² + n/σ² and mean
    (μ0/σ0² + S/σ²) / precision.
    """

    def __init__(self, runs: int, num_arms: int, noise_std: float = 1.0, prior_mean: float = 0.0,
                 prior_std: float = 1.0) -> None:
        if not (noise_std > 0 and prior_std > 0):
            raise ConfigError("noise_std, prior_std: expected standard deviations > 0")
        self.runs = _positive_int(runs, "runs")
        self.num_arms = _positive_int(num_arms, "num_arms")
        self.noise_var = float(noise_std) ** 2
        self.prior_mean, self.prior_var = float(prior_mean), float(prior_std) ** 2
        self.counts = np.zeros((self.runs, self.num_arms))
        self.sums = np.zeros((self.runs, self.num_arms))
        self._rows = np.arange(self.runs)

    def posterior(self) -> tuple[np.ndarray, np.ndarray]:
        """The posterior means and standard deviations ``[runs, K]``."""
        precision = 1.0 / self.prior_var + self.counts / self.noise_var
        mean = (self.prior_mean / self.prior_var + self.sums / self.noise_var) / precision
        return mean, 1.0 / np.sqrt(precision)

    def select(self, rng: np.random.Generator) -> np.ndarray:
        mean, std = self.posterior()
        return np.argmax(mean + std * rng.standard_normal(mean.shape), axis=1)

    def update(self, arms: np.ndarray, rewards: np.ndarray) -> None:
        self.counts[self._rows, arms] += 1.0
        self.sums[self._rows, arms] += rewards


class Exp3:
    """EXP3 with exploration rate γ for rewards in [0, 1] (Auer et al. 2002, Figure 1)."""

    def __init__(self, runs: int, num_arms: int, gamma: float) -> None:
        if not 0.0 < gamma <= 1.0:
            raise ConfigError(f"gamma: EXP3's exploration rate must lie in (0, 1], got {gamma!r}")
        self.runs = _positive_int(runs, "runs")
        self.num_arms = _positive_int(num_arms, "num_arms")
        self.gamma = float(gamma)
        self.log_weights = np.zeros((self.runs, self.num_arms))
        self._rows = np.arange(self.runs)
        self._probs: np.ndarray | None = None  # the distribution `select` drew from, until `update`
        self.last_probabilities: np.ndarray | None = None  # the distribution of the latest `select`

    def probabilities(self) -> np.ndarray:
        """p(a) = (1 − γ) w(a)/Σw + γ/K per run ``[runs, K]``."""
        shifted = np.exp(self.log_weights - self.log_weights.max(axis=1, keepdims=True))
        return (1.0 - self.gamma) * shifted / shifted.sum(axis=1, keepdims=True) + self.gamma / self.num_arms

    def select(self, rng: np.random.Generator) -> np.ndarray:
        self._probs = self.last_probabilities = self.probabilities()
        cumulative = np.cumsum(self._probs, axis=1)
        draws = rng.random((self.runs, 1)) * cumulative[:, -1:]
        return np.minimum((cumulative <= draws).sum(axis=1), self.num_arms - 1)

    def update(self, arms: np.ndarray, rewards: np.ndarray) -> None:
        probs = self._probs if self._probs is not None else self.probabilities()
        estimate = rewards / probs[self._rows, arms]
        self.log_weights[self._rows, arms] += self.gamma * estimate / self.num_arms
        self._probs = None


class Learner(Protocol):
    runs: int

    def select(self, rng: np.random.Generator) -> np.ndarray: ...

    def update(self, arms: np.ndarray, rewards: np.ndarray) -> None: ...


# --- running and measuring -----------------------------------------------------------------------


@dataclass
class BanditRun:
    """The record of `simulate`: per run, the pseudo-regret Σ_{t ≤ T} Δ(a_t) at each checkpoint T."""

    checkpoints: np.ndarray  # [C] step counts T, increasing
    regret: np.ndarray  # [runs, C] pseudo-regret at each checkpoint (stochastic bandits)
    reward: np.ndarray  # [runs] total reward received
    pulls: np.ndarray  # [runs, K] final pull counts
    hindsight_regret: np.ndarray  # [runs] max_a Σ_t x_t(a) − Σ_t x_t(a_t) for an adversarial table, else NaN


def simulate(bandit: Bandit, learner: Learner, horizon: int, seed: int = 0,
             checkpoints: Sequence[int] | None = None) -> BanditRun:
    """Play `learner` (all its runs at once) for `horizon` steps; the regret at every checkpoint.

    The pseudo-regret of a step is μ* − μ(a_t) from the bandit's expected rewards at that step,
    so an adversarial table gives the regret against the best arm of each step, and its
    `hindsight_regret` (against the best single arm over the whole table, EXP3's benchmark) is
    filled in too. Checkpoints default to 50 steps spaced evenly in log T, rounded (repeats dropped).
    """
    horizon = _positive_int(horizon, "horizon")
    if checkpoints is None:
        checkpoints = np.unique(np.geomspace(1, horizon, 50).round().astype(np.int64))
    marks = np.asarray(sorted(set(int(c) for c in checkpoints)), dtype=np.int64)
    if marks.size == 0 or marks[0] < 1 or marks[-1] > horizon:
        raise ConfigError(f"checkpoints: expected step counts in 1..{horizon}")
    rng = np.random.default_rng(seed)
    runs = learner.runs
    regret = np.zeros(runs)
    reward = np.zeros(runs)
    pulls = np.zeros((runs, bandit.num_arms))
    curve = np.zeros((runs, marks.size))
    rows = np.arange(runs)
    adversarial = isinstance(bandit, AdversarialBandit)
    next_mark = 0
    for t in range(horizon):
        arms = learner.select(rng)
        rewards = bandit.pull(rng, arms, t)
        learner.update(arms, rewards)
        expected = bandit.expected(t)
        regret += expected.max() - expected[arms]
        reward += rewards
        pulls[rows, arms] += 1.0
        if next_mark < marks.size and t + 1 == marks[next_mark]:
            curve[:, next_mark] = regret
            next_mark += 1
    hindsight = np.full(runs, np.nan)
    if adversarial:
        hindsight = bandit.rewards[:horizon].sum(axis=0).max() - reward
    return BanditRun(checkpoints=marks, regret=curve, reward=reward, pulls=pulls, hindsight_regret=hindsight)


def bernoulli_kl(p: Any, q: Any) -> np.ndarray:
    """KL(Bernoulli(p) ‖ Bernoulli(q)) = p ln(p/q) + (1 − p) ln((1 − p)/(1 − q)), with 0 ln 0 = 0."""
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        first = np.where(p > 0, p * np.log(p / q), 0.0)
        second = np.where(p < 1, (1 - p) * np.log((1 - p) / (1 - q)), 0.0)
    return first + second


def lai_robbins_constant(means: Sequence[float]) -> float:
    """Σ_{Δ(a)>0} Δ(a) / KL(μ(a) ‖ μ*) for Bernoulli arms: the asymptotic slope of R(T) against ln T (A13.197)."""
    mu = _means(means)
    best = mu.max()
    gaps = best - mu
    worse = gaps > 0
    if np.any(worse) and best >= 1.0:
        return math.inf  # KL(μ ‖ 1) is infinite: the lower bound's constant vanishes only in the limit
    return float(np.sum(gaps[worse] / bernoulli_kl(mu[worse], best)))


def ucb1_regret_bound(means: Sequence[float], steps: Any) -> np.ndarray:
    """Auer et al. (2002) Theorem 1: E[R(n)] ≤ 8 Σ_{Δ>0} ln n / Δ + (1 + π²/3) Σ Δ, for rewards in [0, 1]."""
    mu = _means(means)
    gaps = mu.max() - mu
    worse = gaps[gaps > 0]
    n = np.asarray(steps, dtype=np.float64)
    return 8.0 * np.log(n) * np.sum(1.0 / worse) + (1.0 + math.pi ** 2 / 3.0) * np.sum(worse)


def exp3_gamma(num_arms: int, horizon: int, gain_bound: float | None = None) -> float:
    """Corollary 3.2's rate min(1, √(K ln K / ((e − 1) g))) for a bound g ≥ G_max (default g = T)."""
    g = float(horizon if gain_bound is None else gain_bound)
    return min(1.0, math.sqrt(num_arms * math.log(num_arms) / ((math.e - 1.0) * g)))


def exp3_regret_bound(num_arms: int, horizon: int, gain_bound: float | None = None) -> float:
    """Corollary 3.2: G_max − E[G_EXP3] ≤ 2 √(e − 1) √(g K ln K) with the rate of `exp3_gamma`."""
    g = float(horizon if gain_bound is None else gain_bound)
    return 2.0 * math.sqrt(math.e - 1.0) * math.sqrt(g * num_arms * math.log(num_arms))


def log_slope(steps: Any, regret: Any, start: int | None = None) -> float:
    """The least-squares slope of `regret` against ln(steps), over the steps ≥ `start` (default: the last decade)."""
    t = np.asarray(steps, dtype=np.float64)
    r = np.asarray(regret, dtype=np.float64)
    first = t[-1] / 10.0 if start is None else float(start)
    keep = t >= first
    if keep.sum() < 2:
        raise ConfigError("log_slope: need at least two checkpoints at or after the start")
    slope, _ = np.polyfit(np.log(t[keep]), r[keep], 1)
    return float(slope)


# --- the repeated-game setting -------------------------------------------------------------------


@dataclass
class SelfPlayRun:
    """`exp3_self_play`'s record: the players' average strategies and their NashConv at each checkpoint."""

    checkpoints: np.ndarray  # [C]
    nash_conv: np.ndarray  # [runs, C] NashConv of the pair of average strategies
    average_strategies: list[np.ndarray]  # per player [runs, A_p] at the last step


def exp3_self_play(game: Any, horizon: int, runs: int = 1, seed: int = 0, gamma: float | None = None,
                   checkpoints: Sequence[int] | None = None) -> SelfPlayRun:
    """Two EXP3 players repeat a two-player normal-form game (`games.normal_form.NormalFormGame`).

    Each player sees only its own payoff, rescaled into [0, 1] by the game's payoff range, and
    plays EXP3 against the other's changing play (an adversary to it). The running averages of
    their mixed strategies p_t are recorded; in a two-player zero-sum game their NashConv
    (`games.nash.nash_conv`) goes to 0 at the rate of the players' average regrets.
    """
    from games.nash import nash_conv

    payoffs = np.asarray(game.payoffs, dtype=np.float64)
    if payoffs.shape[0] != 2:
        raise ConfigError(f"exp3_self_play: expected a two-player game, got {payoffs.shape[0]} players")
    horizon = _positive_int(horizon, "horizon")
    low, high = payoffs.min(), payoffs.max()
    scaled = (payoffs - low) / (high - low) if high > low else np.zeros_like(payoffs)
    sizes = payoffs.shape[1:]
    rates = [gamma if gamma is not None else exp3_gamma(k, horizon) for k in sizes]
    players = [Exp3(runs, k, rate) for k, rate in zip(sizes, rates)]
    marks = (np.unique(np.geomspace(1, horizon, 30).round().astype(np.int64)) if checkpoints is None
             else np.asarray(sorted(set(int(c) for c in checkpoints)), dtype=np.int64))
    rng = np.random.default_rng(seed)
    totals = [np.zeros((runs, k)) for k in sizes]
    curve = np.zeros((runs, marks.size))
    next_mark = 0
    for t in range(horizon):
        arms = [player.select(rng) for player in players]
        for total, player in zip(totals, players):
            total += player.last_probabilities
        players[0].update(arms[0], scaled[0][arms[0], arms[1]])
        players[1].update(arms[1], scaled[1][arms[0], arms[1]])
        if next_mark < marks.size and t + 1 == marks[next_mark]:
            for r in range(runs):
                profile = [totals[0][r] / (t + 1), totals[1][r] / (t + 1)]
                curve[r, next_mark] = nash_conv(game, profile).nash_conv
            next_mark += 1
    return SelfPlayRun(checkpoints=marks, nash_conv=curve,
                       average_strategies=[total / horizon for total in totals])
