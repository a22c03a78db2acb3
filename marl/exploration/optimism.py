"""Optimism in finite MDPs (seed A13.202): UCRL2 and R-max, beside ε-greedy Q-learning, with regret.

The bandit's exploration principles carried to a finite MDP (A13.202): each (s, a) is a bandit,
but what an action teaches depends on where it leads. The learners here see one continuing
stream s_0, a_0, r_0, s_1, ... of a one-player `games.markov_model.MarkovGame` without terminal
states (RiverSwim, `games.mdp.river_swim`), rewards in [0, 1], and know only the numbers of
states and actions. Their regret after T steps is T ρ* − Σ_t r(s_t, a_t) (A13.202 with the
optimal average reward ρ* in place of V*(s_0), the form UCRL2's bound takes), where r(s, a) is the
model's expected reward of the step taken.

- `extended_value_iteration` — Jaksch, Ortner & Auer (2010), Figure 2: value iteration over the
  set of plausible MDPs, the rewards raised to r̂ + d_r and each transition row p̂(·|s, a) moved,
  within L1 distance d_p, towards the states of highest value: the best state gets
  min(1, p̂ + d_p/2) and mass is taken from the worst states first. It stops when the span of
  u_{i+1} − u_i falls below ε; the midpoint of that difference is the optimistic gain. With zero
  widths it is plain (relative) value iteration, which `optimal_average_reward` uses for ρ*.
- `UCRL2` — the same paper's Figure 1: episodes k = 1, 2, ...; at an episode's start t_k, the
  counts N_k(s, a), the empirical r̂ and p̂, the widths
  d_r = √(7 ln(2 S A t_k/δ) / (2 max(1, N))) and d_p = √(14 S ln(2 A t_k/δ) / max(1, N)), and
  EVI with ε = 1/√t_k give the episode's policy; the episode ends when some pair's visits within
  it, ν_k(s, a), reach max(1, N_k(s, a)) (the doubling rule).
- `RMax` — Brafman & Tennenholtz (2002): a pair is *known* after `m` visits; the planner's model
  uses the empirical r̂, p̂ for known pairs and sends every unknown pair to a fictitious state
  paying r_max for ever, so the greedy policy of the discounted optimal values (γ = `gamma`, value
  iteration) drives the agent towards the unknown. It replans when a pair becomes known.
- `EpsilonGreedyQ` — Q-learning (A13.124) with ε-greedy actions and a constant step size, the
  undirected baseline that the optimistic methods are measured against.

`run_mdp` plays one learner for T steps and records its regret curve and where it went.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, Sequence

import numpy as np

from marl.errors import ConfigError

__all__ = [
    "EVIResult",
    "EpsilonGreedyQ",
    "MDPRun",
    "RMax",
    "UCRL2",
    "continuing_mdp",
    "extended_value_iteration",
    "optimal_average_reward",
    "run_mdp",
]


def _count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{name}: expected an integer of at least 1, got {value!r}")
    return int(value)


def _unit(value: Any, name: str, *, open_low: bool = True) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and (0 < value <= 1 if open_low else 0 <= value <= 1)
    if not ok:
        raise ConfigError(f"{name}: expected a number in {'(0, 1]' if open_low else '[0, 1]'}, got {value!r}")
    return float(value)


def continuing_mdp(game: Any) -> tuple[np.ndarray, np.ndarray]:
    """(P [S, A, S], r [S, A]) of a one-player MarkovGame with no terminal states and rewards in [0, 1].

    Raises ConfigError naming what does not fit: more than one player, a terminal state (these
    learners face one continuing stream), a state with fewer actions, or a reward outside [0, 1]
    (UCRL2's widths assume it).
    """
    name = getattr(game, "name", None) or "unnamed"
    if getattr(game, "num_players", None) != 1:
        raise ConfigError(f"game {name!r}: UCRL2, R-max and the baselines here need a one-player Markov game")
    if np.any(np.asarray(game.terminal, dtype=bool)):
        raise ConfigError(f"game {name!r} has terminal states: these learners need a continuing MDP")
    if not np.all(np.asarray(game.action_masks[0], dtype=bool)):
        raise ConfigError(f"game {name!r}: every state must offer every action")
    P = np.asarray(game.transitions, dtype=np.float64)
    r = np.asarray(game.rewards[0], dtype=np.float64)
    if np.any((r < 0) | (r > 1)):
        raise ConfigError(f"game {name!r}: rewards must lie in [0, 1] (rescale the game's rewards)")
    return P, r


# --- extended value iteration --------------------------------------------------------------------


@dataclass
class EVIResult:
    """What (extended) value iteration returns: a greedy policy, its values u, the (optimistic) gain."""

    policy: np.ndarray  # [S] action per state
    values: np.ndarray  # [S] u_i, shifted so that min u = 0
    gain: float  # the midpoint of u_{i+1} − u_i at the stop: the (optimistic) average reward
    iterations: int
    converged: bool


def _optimistic_transitions(p_hat: np.ndarray, width: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Figure 2's inner step for every (s, a) at once: the row within L1 `width` of p̂ of largest expected `values`."""
    order = np.argsort(-values, kind="stable")
    p = p_hat.copy()
    best = order[0]
    p[..., best] = np.minimum(1.0, p_hat[..., best] + width / 2.0)
    for state in order[:0:-1]:  # the worst state first, never the best
        excess = p.sum(axis=-1) - 1.0
        if not np.any(excess > 0):
            break
        p[..., state] = np.maximum(0.0, p[..., state] - np.maximum(excess, 0.0))
    return p


def extended_value_iteration(p_hat: np.ndarray, r_hat: np.ndarray, p_width: Any = 0.0, r_width: Any = 0.0,
                             epsilon: float = 1e-8, max_iterations: int = 100_000) -> EVIResult:
    """Jaksch et al.'s EVI on the plausible set {r ≤ r̂ + d_r, ‖p − p̂‖₁ ≤ d_p}; plain VI when the widths are 0.

    u_0 = 0; u_{i+1}(s) = max_a [min(1, r̂ + d_r) + Σ_s' p̃(s'|s, a) u_i(s')] until
    max(u_{i+1} − u_i) − min(u_{i+1} − u_i) < ε. Values are shifted by their minimum after every
    sweep (relative value iteration: the differences and the policy are unchanged).
    """
    S, A = r_hat.shape
    rewards = np.minimum(1.0, r_hat + np.broadcast_to(np.asarray(r_width, dtype=np.float64), (S, A)))
    width = np.broadcast_to(np.asarray(p_width, dtype=np.float64), (S, A))
    optimistic = bool(np.any(width > 0))
    u = np.zeros(S)
    q = rewards.copy()
    for i in range(1, max_iterations + 1):
        p = _optimistic_transitions(p_hat, width, u) if optimistic else p_hat
        q = rewards + p @ u
        new = q.max(axis=1)
        diff = new - u
        span = diff.max() - diff.min()
        u = new - new.min()
        if span < epsilon:
            return EVIResult(q.argmax(axis=1), u, float((diff.max() + diff.min()) / 2.0), i, True)
    return EVIResult(q.argmax(axis=1), u, float((diff.max() + diff.min()) / 2.0), max_iterations, False)


def optimal_average_reward(game: Any, epsilon: float = 1e-10) -> EVIResult:
    """ρ*, an optimal policy and its bias of a continuing MDP, by relative value iteration on the model."""
    P, r = continuing_mdp(game)
    result = extended_value_iteration(P, r, epsilon=epsilon)
    if not result.converged:
        raise ConfigError(f"value iteration did not reach span {epsilon} (a periodic MDP?)")
    return result


# --- learners ------------------------------------------------------------------------------------


class _Counts:
    """Visit counts N(s, a), reward sums and transition counts N(s, a, s') of the stream so far."""

    def __init__(self, num_states: int, num_actions: int) -> None:
        self.num_states = _count(num_states, "num_states")
        self.num_actions = _count(num_actions, "num_actions")
        self.visits = np.zeros((self.num_states, self.num_actions))
        self.reward_sums = np.zeros((self.num_states, self.num_actions))
        self.next_counts = np.zeros((self.num_states, self.num_actions, self.num_states))
        self.steps = 0

    def record(self, s: int, a: int, r: float, s2: int) -> None:
        self.visits[s, a] += 1.0
        self.reward_sums[s, a] += r
        self.next_counts[s, a, s2] += 1.0
        self.steps += 1

    def estimates(self) -> tuple[np.ndarray, np.ndarray]:
        """r̂(s, a) and p̂(s' | s, a) with N ∨ 1 in the denominators (A13.202); unvisited rows are 0."""
        n = np.maximum(self.visits, 1.0)
        return self.reward_sums / n, self.next_counts / n[..., None]


class UCRL2(_Counts):
    """UCRL2 with confidence parameter δ (Jaksch, Ortner & Auer 2010)."""

    def __init__(self, num_states: int, num_actions: int, delta: float = 0.05) -> None:
        super().__init__(num_states, num_actions)
        self.delta = _unit(delta, "delta")
        self.policy = np.zeros(self.num_states, dtype=np.int64)
        self.episode_counts = np.zeros((self.num_states, self.num_actions))  # ν_k(s, a)
        self.episode_start_visits = np.zeros((self.num_states, self.num_actions))  # N_k(s, a)
        self.episodes = 0
        self.optimistic_gain = math.nan
        self._new_episode = True

    def widths(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """(d_r, d_p) at an episode starting at step t (t ≥ 1): the paper's confidence radii."""
        S, A = self.num_states, self.num_actions
        n = np.maximum(self.visits, 1.0)
        d_r = np.sqrt(7.0 * math.log(2.0 * S * A * t / self.delta) / (2.0 * n))
        d_p = np.sqrt(14.0 * S * math.log(2.0 * A * t / self.delta) / n)
        return d_r, d_p

    def _start_episode(self) -> None:
        t = max(self.steps, 1)
        r_hat, p_hat = self.estimates()
        d_r, d_p = self.widths(t)
        result = extended_value_iteration(p_hat, r_hat, d_p, d_r, epsilon=1.0 / math.sqrt(t))
        self.policy, self.optimistic_gain = result.policy, result.gain
        self.episode_start_visits = self.visits.copy()
        self.episode_counts[:] = 0.0
        self.episodes += 1
        self._new_episode = False

    def act(self, state: int, rng: np.random.Generator) -> int:
        if self._new_episode:
            self._start_episode()
        return int(self.policy[state])

    def observe(self, s: int, a: int, r: float, s2: int) -> None:
        self.record(s, a, r, s2)
        self.episode_counts[s, a] += 1.0
        # The doubling rule: the episode ends when a pair's visits in it reach its count at the start.
        if self.episode_counts[s, a] >= max(1.0, self.episode_start_visits[s, a]):
            self._new_episode = True


class RMax(_Counts):
    """R-max with known-threshold `m` and planning discount `gamma` (Brafman & Tennenholtz 2002)."""

    def __init__(self, num_states: int, num_actions: int, m: int = 20, gamma: float = 0.95, r_max: float = 1.0,
                 epsilon: float = 1e-6) -> None:
        super().__init__(num_states, num_actions)
        self.m = _count(m, "m")
        self.gamma = _unit(gamma, "gamma")
        if self.gamma >= 1.0:
            raise ConfigError("gamma: R-max plans with a discount below 1")
        self.r_max = float(r_max)
        self.epsilon = float(epsilon)
        self.q = np.full((self.num_states, self.num_actions), self.r_max / (1.0 - self.gamma))
        self.plans = 0

    def known(self) -> np.ndarray:
        return self.visits >= self.m

    def plan(self) -> None:
        """Discounted value iteration on the R-max model: unknown pairs are worth r_max/(1 − γ)."""
        r_hat, p_hat = self.estimates()
        known = self.known()
        heaven = self.r_max / (1.0 - self.gamma)
        q = self.q
        for _ in range(100_000):
            v = q.max(axis=1)
            new = np.where(known, r_hat + self.gamma * (p_hat @ v), heaven)
            done = np.max(np.abs(new - q)) < self.epsilon
            q = new
            if done:
                break
        self.q = q
        self.plans += 1

    def act(self, state: int, rng: np.random.Generator) -> int:
        row = self.q[state]
        best = np.flatnonzero(row >= row.max() - 1e-12)
        return int(best[0] if best.size == 1 else rng.choice(best))

    def observe(self, s: int, a: int, r: float, s2: int) -> None:
        self.record(s, a, r, s2)
        if self.visits[s, a] == self.m:  # the pair has just become known
            self.plan()


class EpsilonGreedyQ:
    """Q-learning with ε-greedy actions: Q(s, a) += α (r + γ max Q(s', ·) − Q(s, a)), Q_0 = `initial`."""

    def __init__(self, num_states: int, num_actions: int, epsilon: float = 0.1, alpha: float = 0.1,
                 gamma: float = 0.95, initial: float = 0.0) -> None:
        self.num_states = _count(num_states, "num_states")
        self.num_actions = _count(num_actions, "num_actions")
        self.epsilon = _unit(epsilon, "epsilon", open_low=False)
        self.alpha = _unit(alpha, "alpha")
        self.gamma = _unit(gamma, "gamma", open_low=False)
        self.q = np.full((self.num_states, self.num_actions), float(initial))

    def act(self, state: int, rng: np.random.Generator) -> int:
        if rng.random() < self.epsilon:
            return int(rng.integers(self.num_actions))
        row = self.q[state]
        best = np.flatnonzero(row >= row.max())
        return int(best[0] if best.size == 1 else rng.choice(best))

    def observe(self, s: int, a: int, r: float, s2: int) -> None:
        target = r + self.gamma * self.q[s2].max()
        self.q[s, a] += self.alpha * (target - self.q[s, a])


class TabularLearner(Protocol):
    def act(self, state: int, rng: np.random.Generator) -> int: ...

    def observe(self, s: int, a: int, r: float, s2: int) -> None: ...


# --- running -------------------------------------------------------------------------------------


@dataclass
class MDPRun:
    """`run_mdp`'s record of one learner's stream."""

    checkpoints: np.ndarray  # [C] step counts T
    regret: np.ndarray  # [C] T ρ* − Σ_{t<T} r(s_t, a_t)
    total_reward: float
    state_visits: np.ndarray  # [S] steps spent in each state
    first_visit: np.ndarray  # [S] the first step in each state (-1: never)
    optimal_gain: float


def run_mdp(game: Any, learner: TabularLearner, steps: int, seed: int = 0,
            checkpoints: Sequence[int] | None = None, gain: float | None = None) -> MDPRun:
    """Run `learner` on `game` from its initial distribution for `steps` steps and record its regret.

    The step's reward is the model's expected r(s, a) (deterministic in RiverSwim), so the regret
    is the pseudo-regret; `gain` (default: `optimal_average_reward`) is ρ*.
    """
    steps = _count(steps, "steps")
    P, r = continuing_mdp(game)
    rho = optimal_average_reward(game).gain if gain is None else float(gain)
    marks = (np.unique(np.linspace(0, steps, 101)[1:].round().astype(np.int64)) if checkpoints is None
             else np.asarray(sorted(set(int(c) for c in checkpoints)), dtype=np.int64))
    if marks.size == 0 or marks[0] < 1 or marks[-1] > steps:
        raise ConfigError(f"checkpoints: expected step counts in 1..{steps}")
    rng = np.random.default_rng(seed)
    cumulative = np.cumsum(P, axis=-1)
    S = r.shape[0]
    state = int(np.searchsorted(np.cumsum(np.asarray(game.initial, dtype=np.float64)), rng.random(), side="right"))
    visits = np.zeros(S)
    first = np.full(S, -1, dtype=np.int64)
    curve = np.zeros(marks.size)
    total = 0.0
    next_mark = 0
    for t in range(steps):
        visits[state] += 1
        if first[state] < 0:
            first[state] = t
        action = learner.act(state, rng)
        reward = float(r[state, action])
        nxt = min(int(np.searchsorted(cumulative[state, action], rng.random(), side="right")), S - 1)
        learner.observe(state, action, reward, nxt)
        total += reward
        state = nxt
        if next_mark < marks.size and t + 1 == marks[next_mark]:
            curve[next_mark] = (t + 1) * rho - total
            next_mark += 1
    return MDPRun(checkpoints=marks, regret=curve, total_reward=total, state_visits=visits, first_visit=first,
                  optimal_gain=rho)
