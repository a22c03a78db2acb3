"""Maximum-entropy inverse RL on finite MDPs (A13.228–A13.230; Ziebart et al. 2008, with discounting).

IRL (A13.228) recovers, from trajectories of an expert, a reward under which the expert's
behaviour is optimal. The maximum-entropy model explains the demonstrations by the soft-optimal
policy of a reward r_ψ; maximising their likelihood has the gradient of A13.230, expert feature
counts minus the policy's:

    ∇_ψ L = E_{τ∼π_E}[ Σ_t γᵗ φ(s_t, a_t) ] − E_{τ∼π_ψ}[ Σ_t γᵗ φ(s_t, a_t) ],   r_ψ(s, a) = φ(s, a)·ψ.

On a finite MDP with a known model the second expectation is exact, which is what makes this the
tabular case of guided cost learning (A13.229, whose sampled trajectories and importance weights
stand in for it when the model is unknown). One iteration of `maxent_irl`:

1. the reward r_ψ = Φψ, zero at terminal states (which pay nothing, `games.markov_model`);
2. π_ψ ∝ exp(Q_soft/α): soft value iteration (A13.188–A13.192) on the MDP with r_ψ
   (`games.mdp_solvers.soft_value_iteration`, temperature α);
3. its discounted state occupancy d = ρ₀ᵀ(I − γP_π)⁻¹ from the demonstrations' empirical start
   distribution ρ₀, by one linear solve, and its feature expectations Σ_s d(s) Σ_a π(a|s) φ(s, a);
4. the gradient above, minus an L2 term, and one Adam ascent step on ψ.

Features. The default `arrival_features` rewards the state an action arrives at:
φ(s, a) = p(· | s, a), so r_ψ(s, a) = Σ_s' p(s' | s, a) ψ(s'): one weight per state, and entering a
terminal goal can pay. Terminal states' own rows are zero (the expert's trajectories stop there).

The numpy and linear-algebra steps are written here because `imitation`'s MCE IRL
(`imitation.algorithms.mce_irl`) runs on its own tabular-model class and a finite horizon over
seals environments, not on marl's `MarkovGame` models and discounted solvers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import torch

from games.errors import SolverError
from games.mdp import with_rewards
from games.mdp_solvers import soft_value_iteration, value_iteration
from marl.errors import ConfigError
from marl.schema import validate

__all__ = [
    "MaxEntIRLConfig", "MaxEntIRLResult", "arrival_features", "expert_feature_counts", "feature_expectations",
    "maxent_irl", "occupancy", "optimal_action_agreement", "sample_trajectories", "start_distribution",
]

Trajectory = tuple[np.ndarray, np.ndarray]  # (states [T], actions [T]): a demonstration, in time order


@dataclass
class MaxEntIRLConfig:
    """Hyperparameters of `maxent_irl`."""

    iterations: int = field(default=1000, metadata={"min": 1})
    learning_rate: float = field(default=0.1, metadata={"min": 0.0, "exclusive_min": True})  # Adam's step on ψ
    l2: float = field(default=0.0, metadata={"min": 0.0})  # weight decay on ψ
    temperature: float = field(default=1.0, metadata={"min": 0.0, "exclusive_min": True})  # α of the soft policy
    theta: float = field(default=1e-8, metadata={"min": 0.0, "exclusive_min": True})  # soft value iteration's threshold

    def __post_init__(self) -> None:
        """Check every field against its bounds (errors name ``maxent_irl.<field>``)."""
        validate(self, "maxent_irl")


@dataclass
class MaxEntIRLResult:
    """The recovered reward and what the fit went through."""

    weights: np.ndarray  # ψ [K]
    rewards: np.ndarray  # r_ψ(s, a) [S, A], zero at terminal states
    policy: np.ndarray  # π_ψ [S, A], the soft-optimal policy of r_ψ
    expert_features: np.ndarray  # [K]
    gaps: list[float]  # ‖μ_E − μ_π‖∞ at each iteration, before its step


def arrival_features(game: Any) -> np.ndarray:
    """φ(s, a) = p(· | s, a) `[S, A, S]`: the reward of the state an action arrives at; zero rows at terminal states."""
    features = np.array(game.transitions, dtype=np.float64)
    features[np.asarray(game.terminal, dtype=bool)] = 0.0
    return features


def start_distribution(game: Any, trajectories: Sequence[Trajectory]) -> np.ndarray:
    """The empirical distribution `[S]` of the demonstrations' first states."""
    counts = np.zeros(game.num_states)
    for states, _ in trajectories:
        counts[int(states[0])] += 1.0
    return counts / counts.sum()


def expert_feature_counts(game: Any, features: np.ndarray, trajectories: Sequence[Trajectory]) -> np.ndarray:
    """μ_E `[K]`: the mean over demonstrations of Σ_t γᵗ φ(s_t, a_t)."""
    total = np.zeros(features.shape[-1])
    for states, actions in trajectories:
        discounts = game.gamma ** np.arange(len(states))
        total += discounts @ features[np.asarray(states, dtype=np.int64), np.asarray(actions, dtype=np.int64)]
    return total / len(trajectories)


def occupancy(game: Any, policy: np.ndarray, start: np.ndarray) -> np.ndarray:
    """d `[S]`: Σ_t γᵗ P(s_t = s) from `start` under `policy`, counted until a terminal state (which ends the episode)."""
    live = ~np.asarray(game.terminal, dtype=bool)
    p_pi = np.einsum("sa,sat->st", policy, np.asarray(game.transitions, dtype=np.float64))
    p_pi[~live] = 0.0  # nothing follows a terminal state
    system = np.eye(game.num_states) - game.gamma * p_pi.T
    try:
        return np.linalg.solve(system, np.asarray(start, dtype=np.float64))
    except np.linalg.LinAlgError:
        raise SolverError(f"{game.name!r}: the occupancy of this policy is infinite (γ = 1 and it can "
                          "run forever); use γ < 1 or a model whose episodes end") from None


def feature_expectations(game: Any, features: np.ndarray, policy: np.ndarray, start: np.ndarray) -> np.ndarray:
    """μ_π `[K]` = Σ_s d(s) Σ_a π(a|s) φ(s, a), exactly (step 3)."""
    d = occupancy(game, policy, start)
    return np.einsum("s,sa,sak->k", d, policy, features)


def maxent_irl(game: Any, trajectories: Sequence[Trajectory], features: np.ndarray | None = None,
               config: MaxEntIRLConfig | None = None) -> MaxEntIRLResult:
    """Fit r_ψ = Φψ to `trajectories` of a one-player `game` by maximum entropy (module docstring).

    `features` is `[S, A, K]` (default `arrival_features`); ψ starts at zero, so the fit is
    deterministic.
    """
    config = config or MaxEntIRLConfig()
    if not trajectories:
        raise ConfigError("maxent_irl: no demonstrations")
    features = arrival_features(game) if features is None else np.asarray(features, dtype=np.float64)
    A = np.asarray(game.rewards).shape[-1]
    if features.ndim != 3 or features.shape[:2] != (game.num_states, A):
        raise ConfigError(f"maxent_irl: features need shape [S, A, K] = [{game.num_states}, {A}, K], got {features.shape}")
    features = np.where(np.asarray(game.terminal, dtype=bool)[:, None, None], 0.0, features)
    expert = expert_feature_counts(game, features, trajectories)
    start = start_distribution(game, trajectories)
    weights = torch.zeros(features.shape[-1], dtype=torch.float64, requires_grad=True)
    optimizer = torch.optim.Adam([weights], lr=config.learning_rate)
    gaps: list[float] = []
    for _ in range(config.iterations):
        # 1-2. r_ψ and its soft-optimal policy.
        rewards = features @ weights.detach().numpy()
        policy = soft_value_iteration(with_rewards(game, rewards), config.temperature, theta=config.theta).policy
        # 3-4. Exact feature expectations, the gradient of A13.230 and an ascent step.
        gap = expert - feature_expectations(game, features, policy, start)
        gaps.append(float(np.abs(gap).max()))
        weights.grad = torch.from_numpy(-(gap - config.l2 * weights.detach().numpy()))
        optimizer.step()
    rewards = features @ weights.detach().numpy()
    policy = soft_value_iteration(with_rewards(game, rewards), config.temperature, theta=config.theta).policy
    return MaxEntIRLResult(weights.detach().numpy().copy(), rewards, policy, expert, gaps)


def sample_trajectories(game: Any, policy: np.ndarray, count: int, rng: np.random.Generator, *,
                        starts: np.ndarray | None = None, max_steps: int = 200) -> list[Trajectory]:
    """`count` episodes of `policy` `[S, A]` in `game` from states drawn from `starts` (default ``game.initial``).

    An episode ends on reaching a terminal state (which is not recorded: nothing is done there) or
    after `max_steps` steps.
    """
    start = np.asarray(game.initial if starts is None else starts, dtype=np.float64)
    transitions = np.asarray(game.transitions, dtype=np.float64)
    terminal = np.asarray(game.terminal, dtype=bool)
    out: list[Trajectory] = []
    for _ in range(int(count)):
        s = int(rng.choice(game.num_states, p=start))
        states, actions = [], []
        while not terminal[s] and len(states) < max_steps:
            a = int(rng.choice(policy.shape[1], p=policy[s]))
            states.append(s)
            actions.append(a)
            s = int(rng.choice(game.num_states, p=transitions[s, a]))
        if states:
            out.append((np.asarray(states, dtype=np.int64), np.asarray(actions, dtype=np.int64)))
    return out


def optimal_action_agreement(game: Any, rewards: np.ndarray, states: np.ndarray | None = None,
                             tolerance: float = 1e-6) -> float:
    """The fraction of `states` (default: every non-terminal one) where a greedy action for `rewards` is optimal in `game`.

    Optimal: within `tolerance` of max_a Q*(s, a) under the game's own reward; the greedy action of
    the recovered reward comes from value iteration on the game with `rewards` in place of its own.
    """
    truth = value_iteration(game).q
    learned = value_iteration(with_rewards(game, rewards)).q
    live = ~np.asarray(game.terminal, dtype=bool)
    chosen = np.flatnonzero(live) if states is None else np.asarray(states, dtype=np.int64)
    greedy = np.nanargmax(learned[chosen], axis=1)
    best = np.nanmax(truth[chosen], axis=1)
    return float(np.mean(truth[chosen, greedy] >= best - tolerance))
