"""Soft Actor-Critic, SAC (A13.193): twin soft Q critics, a stochastic actor, automatic temperature.

One learner for both action-space kinds, chosen by the action space it is given:

- Box (continuous): π_φ is a Gaussian over pre-squash actions u with mean μ_φ(s) and log-std
  log σ_φ(s) (squeezed smoothly into [log_std_min, log_std_max]); the action is a = tanh(u) in
  the unit box, mapped affinely onto the env's Box (`marl.learners.off_policy.ActionScaling`).
  Its log-density needs the change-of-variables correction
  log π(a|s) = log N(u; μ, σ²) − Σ_j log(1 − tanh(u_j)²), computed stably by
  `squashed_gaussian_log_prob`. The density is over the unit box (as in Stable-Baselines3), so
  the default target entropy −dim(A) (A13.193) does not depend on the env's action units.
- Discrete (Haarnoja-style SAC for discrete actions, Christodoulou 2019): π_φ is a masked softmax
  over the legal actions (`marl.networks.MaskedCategorical`, zero probability on illegal ones)
  and each critic outputs Q(s, ·) for every action. Expectations over actions are then exact,
  not sampled: the target uses V(s') = Σ_a' π(a'|s') [min_i Q̄_i(s', a') − α log π(a'|s')] over
  the legal a' of s' (``next_legal_mask``; illegal entries are excluded with `torch.where`, so
  not even an infinite Q there leaks in, and a next state with no legal action has V = 0), and
  the actor minimises Σ_a π(a|s) [α log π(a|s) − min_i Q_i(s, a)] over the legal a of s.
  The target entropy is per state: H̄(s) = ``target_entropy_scale`` · log(number of legal
  actions in s) — a fraction of the largest entropy that state allows, so forced moves (one
  legal action, H̄ = 0) leave α alone. The default fraction 0.5 is lower than the 0.98 of the
  paper or CleanRL's 0.89: with few actions (CartPole has two) a target close to log|A| holds
  the policy near uniform.

The steps of A13.193 and where they happen:

1. sample a ~ π_φ(·|s): `SAC.snapshot` (uniform-random actions for the first ``learning_starts``
   env steps);
2. execute a and store the transition in D: the collector and ``observe``;
3. sample a minibatch of B transitions: ``update``;
4. target, 5. critic steps, 6. actor step, 7. temperature step, 8. soft update: `SAC.update_step`.

With ``autotune`` the temperature α = exp(log α) follows L(α) = −α E[log π(ã|s) + H̄] (step 7);
otherwise α stays at ``alpha``. ``alpha`` is also the starting value under autotune.

Randomness: actions are sampled with the rng handed to ``act`` (the collector's generator); the
reparameterised samples inside updates use the learner's own torch.Generator; both are seeded
from the ``seed`` argument. The protocol, replay schedule, bootstrapping at truncation but not
at termination and the state layout are the off-policy kit's (`marl.learners.off_policy`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from marl.errors import CheckpointError, ConfigError
from marl.learners.off_policy import (
    FINITE,
    POSITIVE,
    UNIT_INTERVAL,
    ActionScaling,
    Critic,
    FrozenMLP,
    OffPolicyConfig,
    OffPolicyLearner,
    TensorBatch,
    adam,
    build_mlp,
    frozen_copy,
    polyak_update,
)
from marl.networks import MaskedCategorical, encode_obs
from marl.schema import validate

__all__ = [
    "CategoricalPolicy",
    "GaussianActor",
    "PerActionMLP",
    "SAC",
    "SACConfig",
    "SquashedGaussianPolicy",
    "discrete_soft_value",
    "gaussian_head",
    "squashed_gaussian_log_prob",
]

_LOG_2PI = math.log(2.0 * math.pi)


@dataclass
class SACConfig(OffPolicyConfig):
    """Hyperparameters of SAC (A13.193), continuous or discrete: the off-policy fields plus the temperature's."""

    alpha_learning_rate: float = field(default=3e-4, metadata=POSITIVE)  # η_α
    alpha: float = field(default=0.2, metadata=POSITIVE)  # the temperature: fixed, or the starting value when autotune
    autotune: bool = True  # learn α towards the target entropy (A13.193 step 7)
    # H̄; None: −dim(A) (continuous), per-state scale·log|legal| (discrete).
    target_entropy: float | None = field(default=None, metadata=FINITE)
    # Discrete only, when target_entropy is None: H̄(s) = scale · log|legal(s)|.
    target_entropy_scale: float = field(default=0.5, metadata=UNIT_INTERVAL)
    log_std_min: float = field(default=-5.0, metadata=FINITE)  # continuous only: bounds of log σ_φ(s)
    log_std_max: float = field(default=2.0, metadata=FINITE)

    def __post_init__(self) -> None:
        """Check every field against its bounds (errors name ``sac.<field>``), and the log-std bounds' order."""
        validate(self, "sac")
        if self.log_std_min >= self.log_std_max:
            raise ConfigError(f"sac.log_std_min: must be below sac.log_std_max, got {self.log_std_min} >= {self.log_std_max}")


class SAC(OffPolicyLearner):
    """Soft Actor-Critic (A13.193) for one agent, continuous (Box) or discrete (Discrete, with masks); a `marl.core.Learner`."""

    algorithm = "sac"
    config_class = SACConfig
    state_modules = ("actor", "critic1", "critic2", "critic1_target", "critic2_target")
    state_optimizers = ("actor", "critic", "alpha")

    def __init__(self, config: SACConfig, observation_space: Any, action_space: Any, seed: int) -> None:
        """Initialization: actor φ, critics θ1, θ2 and targets θ̄_i ← θ_i, temperature log α, optimisers, replay D."""
        super().__init__(config, observation_space, action_space, seed)
        self.discrete = isinstance(action_space, spaces.Discrete)
        hidden, init = config.hidden_sizes, self.init_generator
        if self.discrete:
            self.num_actions = int(action_space.n)
            self.actor: nn.Module = PerActionMLP(self.obs_dim, self.num_actions, hidden, init)
            self.critic1: nn.Module = PerActionMLP(self.obs_dim, self.num_actions, hidden, init)
            self.critic2: nn.Module = PerActionMLP(self.obs_dim, self.num_actions, hidden, init)
        else:
            self.scaling = ActionScaling(action_space)  # ConfigError for anything but a bounded Box
            d = self.scaling.dim
            self.actor = GaussianActor(self.obs_dim, d, hidden, config.log_std_min, config.log_std_max, init)
            self.critic1 = Critic(self.obs_dim, d, hidden, init)
            self.critic2 = Critic(self.obs_dim, d, hidden, init)
        self.critic1_target = frozen_copy(self.critic1)
        self.critic2_target = frozen_copy(self.critic2)
        self.log_alpha = torch.tensor(math.log(config.alpha), requires_grad=config.autotune)
        self.actor_optimizer = adam(self.actor.parameters(), config.actor_learning_rate)
        self.critic_optimizer = adam([*self.critic1.parameters(), *self.critic2.parameters()], config.critic_learning_rate)
        self.alpha_optimizer = adam([self.log_alpha], config.alpha_learning_rate)

    @property
    def alpha(self) -> float:
        """The current temperature α."""
        return float(self.log_alpha.exp().item())

    def target_entropy(self, legal_mask: torch.Tensor | None, batch: int) -> torch.Tensor:
        """H̄ per row `[B]`: ``target_entropy`` if set, else −dim(A) (continuous) or scale · log|legal(s)| (discrete)."""
        if self.config.target_entropy is not None:
            return torch.full((batch,), self.config.target_entropy)
        if not self.discrete:
            assert self.scaling is not None
            return torch.full((batch,), -float(self.scaling.dim))
        legal = torch.full((batch,), float(self.num_actions)) if legal_mask is None else legal_mask.sum(dim=-1).float()
        return self.config.target_entropy_scale * torch.log(legal.clamp(min=1.0))

    def snapshot(self, explore: bool) -> SquashedGaussianPolicy | CategoricalPolicy:
        """Step 1: a ~ π_φ(·|s) (explore), or the greedy action: tanh(μ_φ(s)), or the most probable legal one."""
        if self.discrete:
            return CategoricalPolicy(self.actor, self.observation_space, self.action_space, explore)  # type: ignore[arg-type]
        assert self.scaling is not None
        return SquashedGaussianPolicy(self.actor, self.observation_space, self.scaling, explore)  # type: ignore[arg-type]

    def target(self, batch: TensorBatch) -> torch.Tensor:
        """Step 4: y = r + γ (1 − terminated) (min_i Q̄_i(s', ã) − α log π(ã|s')), ã ~ π(·|s') (discrete: exact E)."""
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():
            if self.discrete:
                q_next = torch.minimum(self.critic1_target(batch.next_obs), self.critic2_target(batch.next_obs))
                next_value = discrete_soft_value(q_next, self.actor(batch.next_obs), batch.next_legal_mask, alpha)
            else:
                next_action, next_log_prob = self.actor.sample(batch.next_obs, self.generator)
                q_next = torch.minimum(
                    self.critic1_target(batch.next_obs, next_action), self.critic2_target(batch.next_obs, next_action)
                )
                next_value = q_next - alpha * next_log_prob
            return batch.rewards + batch.bootstrap * next_value

    def update_step(self, batch: TensorBatch) -> dict[str, float]:
        """Steps 4–8 on one minibatch (step 3, sampling it, is ``update``'s)."""
        # 4. The target y.
        y = self.target(batch)
        # 5. Both critics descend their mean squared soft Bellman error (one optimiser, disjoint
        #    parameters: a separate gradient step for each).
        q1, q2 = self._critic_values(batch)
        loss1, loss2 = torch.mean((q1 - y) ** 2), torch.mean((q2 - y) ** 2)
        self.critic_optimizer.zero_grad(set_to_none=True)
        (loss1 + loss2).backward()
        self.critic_optimizer.step()
        # 6. The policy descends E[α log π(ã|s) − min_i Q_i(s, ã)] at the current α.
        alpha = self.log_alpha.detach().exp()
        actor_loss, entropy = self._actor_loss(batch, alpha)
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()
        metrics = {
            "losses/critic": float((loss1.item() + loss2.item()) / 2.0),
            "losses/actor": float(actor_loss.item()),
            "charts/q_mean": float(q1.mean().item()),
            "charts/entropy": float(entropy.mean().item()),
        }
        # 7. L(α) = −α E[log π(ã|s) + H̄] = α E[entropy − H̄]: α falls while the policy is more random than H̄.
        if self.config.autotune:
            gap = (entropy - self.target_entropy(batch.legal_mask, len(entropy))).detach()
            alpha_loss = (self.log_alpha.exp() * gap).mean()
            self.alpha_optimizer.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_optimizer.step()
            metrics["losses/alpha"] = float(alpha_loss.item())
        # 8. Soft-update both target critics.
        polyak_update(self.critic1, self.critic1_target, self.config.tau)
        polyak_update(self.critic2, self.critic2_target, self.config.tau)
        self.num_gradient_steps += 1
        metrics["charts/alpha"] = self.alpha
        return metrics

    def _critic_values(self, batch: TensorBatch) -> tuple[torch.Tensor, torch.Tensor]:
        """Q_θ1(s, a), Q_θ2(s, a) `[B]` of the stored actions."""
        if self.discrete:
            index = batch.actions.long().unsqueeze(-1)
            return self.critic1(batch.obs).gather(-1, index).squeeze(-1), self.critic2(batch.obs).gather(-1, index).squeeze(-1)
        return self.critic1(batch.obs, batch.actions), self.critic2(batch.obs, batch.actions)

    def _actor_loss(self, batch: TensorBatch, alpha: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Step 6's loss, and the policy's entropy estimate per row `[B]` (−log π(ã|s), or the exact entropy)."""
        if self.discrete:
            with torch.no_grad():  # the critics are not updated in this step
                q = torch.minimum(self.critic1(batch.obs), self.critic2(batch.obs))
            dist = MaskedCategorical(self.actor(batch.obs), batch.legal_mask)
            terms = dist.probs * (alpha * dist.log_probs - q)
            if batch.legal_mask is not None:
                terms = torch.where(batch.legal_mask, terms, torch.zeros_like(terms))
            return terms.sum(dim=-1).mean(), dist.entropy()
        action, log_prob = self.actor.sample(batch.obs, self.generator)
        # The gradient flows through the critics into ã (reparameterisation); their own
        # gradients are cleared by the critic optimiser's zero_grad before their next step.
        q = torch.minimum(self.critic1(batch.obs, action), self.critic2(batch.obs, action))
        return (alpha * log_prob - q).mean(), -log_prob

    # --- state: the kit's layout plus log α and the action-space kind ----------------------------------

    def extra_state(self) -> dict[str, Any]:
        """The counters, log α and whether this SAC is discrete."""
        return {**super().extra_state(), "log_alpha": self.log_alpha.detach().clone(), "discrete": self.discrete}

    def load_extra_state(self, extra: dict[str, Any]) -> None:
        """Restore what `extra_state` saved."""
        super().load_extra_state(extra)
        with torch.no_grad():
            self.log_alpha.copy_(torch.as_tensor(extra["log_alpha"], dtype=self.log_alpha.dtype))

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()` (CheckpointError if it was saved by another kind of SAC or learner)."""
        discrete = state.get("extra", {}).get("discrete") if isinstance(state, dict) else None
        if discrete is not None and bool(discrete) != self.discrete:
            kind = "discrete" if discrete else "continuous"
            raise CheckpointError(f"state is from a {kind} SAC, this one is {'discrete' if self.discrete else 'continuous'}")
        super().load_state_dict(state)


# --- continuous: the squashed Gaussian -------------------------------------------------------------


def squashed_gaussian_log_prob(u: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """log π(tanh(u)) `[B]` for u ~ N(mean, exp(log_std)²) per dimension: Gaussian log-density minus Σ log(1 − tanh(u)²)."""
    gaussian = -0.5 * ((u - mean) / log_std.exp()) ** 2 - log_std - 0.5 * _LOG_2PI
    # log(1 − tanh(u)²) = 2 (log 2 − u − softplus(−2u)): exact, and finite where tanh(u) rounds to ±1.
    log_jacobian = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
    return (gaussian - log_jacobian).sum(dim=-1)


def gaussian_head(raw: torch.Tensor, log_std_min: float, log_std_max: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and log-std `[B, d]` from the actor network's raw output `[B, 2d]`, log-std squeezed into [min, max]."""
    mean, free = raw.chunk(2, dim=-1)
    # A smooth squeeze rather than a clamp, so the log-std never stops receiving gradient.
    return mean, log_std_min + 0.5 * (log_std_max - log_std_min) * (torch.tanh(free) + 1.0)


class GaussianActor(nn.Module):
    """π_φ(·|s) for Box actions: an MLP giving the mean and log-std of the pre-tanh Gaussian (A13.193)."""

    def __init__(
        self, obs_dim: int, action_dim: int, hidden_sizes: Sequence[int], log_std_min: float, log_std_max: float,
        generator: torch.Generator,
    ) -> None:
        """An actor for `obs_dim` observations and `action_dim` actions, log σ kept in [log_std_min, log_std_max]."""
        super().__init__()
        self.net = build_mlp(obs_dim, 2 * action_dim, hidden_sizes, generator)
        self.log_std_min = float(log_std_min)
        self.log_std_max = float(log_std_max)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and log-std `[B, d]` of u."""
        return gaussian_head(self.net(obs), self.log_std_min, self.log_std_max)

    def sample(self, obs: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised ã = tanh(μ + σ ⊙ ε), ε ~ N(0, I) from `generator`, in the unit box, and log π(ã|s) `[B]`."""
        mean, log_std = self(obs)
        u = mean + log_std.exp() * torch.randn(mean.shape, generator=generator)
        return torch.tanh(u), squashed_gaussian_log_prob(u, mean, log_std)


class SquashedGaussianPolicy:
    """A frozen GaussianActor as a Policy: tanh(μ + σ ε) with ε from the act rng (explore), or tanh(μ) (greedy)."""

    def __init__(self, actor: GaussianActor, observation_space: Any, scaling: ActionScaling, explore: bool) -> None:
        """Snapshot `actor`'s weights."""
        self.net = FrozenMLP(actor.net)
        self.log_std_bounds = (actor.log_std_min, actor.log_std_max)
        self.observation_space = observation_space
        self.scaling = scaling
        self.explore = bool(explore)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """Env-space actions `[B, *shape]` (A13.193 step 1)."""
        if legal_mask is not None:
            raise ConfigError("a continuous-action policy takes no action mask")
        raw = self.net(torch.from_numpy(encode_obs(obs, self.observation_space)))
        mean, log_std = gaussian_head(raw, *self.log_std_bounds)
        u = mean.numpy().astype(np.float64)
        if self.explore:
            u = u + np.exp(log_std.numpy().astype(np.float64)) * rng.standard_normal(u.shape)
        return self.scaling.to_env(np.tanh(u))


# --- discrete: the masked softmax -------------------------------------------------------------------


class PerActionMLP(nn.Module):
    """An MLP with one output per Discrete action: π_φ's logits (the actor, masked by the caller) or Q_θ(s, ·) (a critic)."""

    def __init__(self, obs_dim: int, num_actions: int, hidden_sizes: Sequence[int], generator: torch.Generator) -> None:
        """A network for `obs_dim` observations and `num_actions` actions."""
        super().__init__()
        self.net = build_mlp(obs_dim, num_actions, hidden_sizes, generator)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Outputs `[B, A]`."""
        return self.net(obs)


def _usable_mask(mask: torch.Tensor | None, shape: torch.Size) -> tuple[torch.Tensor | None, torch.Tensor | None]:
    """(mask with all-illegal rows made all-legal so softmax is defined, which rows had a legal action); (None, None) without a mask."""
    if mask is None:
        return None, None
    has_legal = mask.any(dim=-1)
    return torch.where(has_legal.unsqueeze(-1), mask, torch.ones(shape, dtype=torch.bool)), has_legal


def discrete_soft_value(q: torch.Tensor, logits: torch.Tensor, mask: torch.Tensor | None, alpha: torch.Tensor | float) -> torch.Tensor:
    """V(s) = Σ_{legal a} π(a|s) [Q(s, a) − α log π(a|s)] `[B]`, π the masked softmax of `logits`; 0 where nothing is legal."""
    usable, has_legal = _usable_mask(mask, logits.shape)
    dist = MaskedCategorical(logits, usable)
    terms = dist.probs * (q - alpha * dist.log_probs)
    if usable is not None:
        terms = torch.where(usable, terms, torch.zeros_like(terms))  # illegal Q (even ±inf, NaN) never enters
    value = terms.sum(dim=-1)
    return value if has_legal is None else torch.where(has_legal, value, torch.zeros_like(value))


class CategoricalPolicy:
    """A frozen discrete actor (`PerActionMLP`) as a DiscretePolicy: the masked softmax (explore) or its argmax (greedy)."""

    def __init__(self, actor: PerActionMLP, observation_space: Any, action_space: spaces.Discrete, explore: bool) -> None:
        """Snapshot `actor`'s weights; actions are offset by the space's ``start``."""
        self.net = FrozenMLP(actor.net)
        self.observation_space = observation_space
        self.num_actions = int(action_space.n)
        self.start = int(action_space.start)
        self.explore = bool(explore)

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """Probabilities `[B, A]`, exactly zero on illegal actions (greedy: one-hot on the best legal action)."""
        with torch.no_grad():
            logits = self.net(torch.from_numpy(encode_obs(obs, self.observation_space)))
            mask = None if legal_mask is None else torch.from_numpy(np.asarray(legal_mask).reshape(logits.shape).astype(bool))
            dist = MaskedCategorical(logits, mask)
            probs = dist.probs.numpy().astype(np.float64)
            if mask is not None:
                probs = np.where(mask.numpy(), probs, 0.0)  # exp of the masked logit underflows to 0; say so exactly
            if not self.explore:
                return np.eye(self.num_actions)[dist.mode().numpy()]
        return probs / probs.sum(axis=1, keepdims=True)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """One legal action per row, drawn from `action_probabilities` with `rng` (greedy: the argmax)."""
        probs = self.action_probabilities(obs, legal_mask)
        if not self.explore:
            return probs.argmax(axis=1).astype(np.int64) + self.start
        cumulative = probs.cumsum(axis=1)
        # Scaling the draw by each row's total keeps rounding from landing past the last legal action.
        draws = rng.random((len(probs), 1)) * cumulative[:, -1:]
        return (draws < cumulative).argmax(axis=1).astype(np.int64) + self.start
