"""Proximal Policy Optimization, PPO (A13.179), on the actor-critic kit `marl.learners.actor_critic`.

One iteration, the steps of A13.179 as numbered in `PPO._learn`:

1. Collect: the training loop gathers transitions with ``policy(explore=True)`` from M
   environment copies and hands them to `observe`; once the rollout holds ``rollout_steps``
   transitions (M × N), `update` learns from it and clears it.
2. TD errors δ = r + γ (1 − terminated) V(s') − V(s), with the network as it was before this
   update (it collected the rollout, so it gives π_old and V_old).
3. GAE (A13.172) backwards along each (environment copy, agent) stream (`marl.buffers.gae`): a
   terminated transition bootstraps from nothing, a truncated one (a time limit) from its own
   V(next_obs), and the last transition of a stream in the rollout from V(next_obs) too.
4. Critic targets y = Â + V_old(s).
5. The dataset (s, a, Â, y, log π_old(a|s), V_old(s)).
6. ``num_epochs`` passes in random minibatches of ``minibatch_size`` (`ppo_epochs`); per
   minibatch 6.1 the clipped value loss (A13.178), 6.2 the advantages standardised within the
   minibatch, 6.3 the clipped surrogate (A13.177) with an entropy bonus, combined into one loss
   and one Adam step with the gradient norm clipped.

Options beyond A13.179: the learning rate annealed linearly to 0 over ``lr_anneal_steps``
transitions (with ``anneal_clip`` the ratio clip ϵ too, as rl-baselines3-zoo's ``lin_0.2``), and stopping the epochs once a minibatch's approximate KL(π_old ‖ π_θ) exceeds
``target_kl``. Networks, action distributions and value normalisation are the kit's.
`ppo_epochs` is also MAPPO's update (`marl.ctde.mappo`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch

from marl.core import Transitions
from marl.errors import ConfigError
from marl.learners.actor_critic import (
    ActorCriticConfig,
    ActorCriticLearner,
    ActorCriticNetworkConfig,
    actor_critic_loss,
    clipped_surrogate_loss,
    clipped_value_loss,
    explained_variance,
    normalize_advantages,
)

__all__ = ["PPO", "PPOConfig", "PPOUpdateConfig", "ppo_epochs"]

# ``evaluate(idx)``: (log π_θ(a|s), entropy, V_θ(s)) of the minibatch `idx` under the current parameters.
Evaluate = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor, torch.Tensor]]


@dataclass
class PPOUpdateConfig(ActorCriticConfig):
    """The fields of PPO's iteration (A13.179), which PPO and MAPPO share."""

    rollout_steps: int = field(default=2048, metadata={"min": 1})  # learn once the rollout holds this many (M × N)
    num_epochs: int = field(default=10, metadata={"min": 1})  # n_epochs passes over each rollout
    minibatch_size: int = field(default=64, metadata={"min": 1})  # B
    gae_lambda: float = field(default=0.95, metadata={"min": 0.0, "max": 1.0})  # GAE trace decay λ (A13.172)
    clip_coef: float = field(default=0.2, metadata={"min": 0.0, "exclusive_min": True})  # ϵ, the ratio clip (A13.177)
    clip_value_loss: bool = True  # the clipped value loss of A13.178 (False: plain squared error)
    value_clip_coef: float = field(default=0.2, metadata={"min": 0.0, "exclusive_min": True})  # ϵ̂ (A13.178)
    target_kl: float | None = field(default=None, metadata={"min": 0.0, "exclusive_min": True})  # None: never stop
    normalize_advantages: bool = True  # standardise Â within each minibatch (A13.179 step 6.2)


@dataclass
class PPOConfig(PPOUpdateConfig, ActorCriticNetworkConfig):
    """Hyperparameters of PPO (A13.179); every field has a default (the kit's fields: `ActorCriticConfig`)."""

    section = "ppo"

    lr_anneal_steps: int | None = field(default=None, metadata={"min": 1})  # decay lr to 0 over this many transitions
    anneal_clip: bool = False  # decay the ratio clip ϵ with the learning rate (needs lr_anneal_steps)

    def __post_init__(self) -> None:
        """The field checks, then: annealing the clip follows the learning rate's schedule."""
        super().__post_init__()
        if self.anneal_clip and self.lr_anneal_steps is None:
            raise ConfigError(f"{self.section}.anneal_clip: needs lr_anneal_steps, the schedule it follows")


class PPO(ActorCriticLearner):
    """Proximal Policy Optimization (A13.179) for Discrete (masked) and Box actions; see the module docstring.

    ``PPO(config, observation_space, action_space, seed)``: `seed` fixes the initial weights and
    the minibatch order.
    """

    algorithm = "ppo"
    config_class = PPOConfig

    def _learn(self) -> dict[str, float]:
        """One iteration of A13.179 on the stored rollout, which `ActorCriticLearner._ready` found complete."""
        config = self.config
        # 1. Collect: the rollout `observe` stored, rollout_steps transitions from M copies × N steps.
        data = self._stored()
        # 2-3. log π_old, V_old(s), V_old(s'), δ and GAE (A13.172), all from the pre-update network.
        estimates = self.estimate(data, config.gae_lambda)
        # 4-5. The dataset: s, a, Â, y = Â + V_old and log π_old as tensors. The value clip bounds how
        # far the critic's own output moves, so V_old is its raw output (standardised units when
        # values are normalised), as are the targets.
        old_log_probs = torch.from_numpy(estimates.log_probs).float()
        old_values = torch.from_numpy(estimates.raw_values).float()
        targets = torch.from_numpy(np.asarray(self.value_targets(estimates.returns))).float()
        advantages = torch.from_numpy(estimates.advantages).float()

        learning_rate, clip_coef = config.learning_rate, config.clip_coef
        if config.lr_anneal_steps is not None:
            remaining = max(0.0, 1.0 - self.num_transitions / config.lr_anneal_steps)
            learning_rate *= remaining
            if config.anneal_clip:
                clip_coef *= max(remaining, 1e-8)  # never 0: a zero clip would take no step at all
        for group in self.optimizer.param_groups:
            group["lr"] = learning_rate

        # 6. n_epochs passes over the dataset in random minibatches of B.
        units, evaluate, rows_of = self.minibatch_units(data)
        n = len(data)
        result = ppo_epochs(
            config, self.rng, units, evaluate, old_log_probs, old_values, targets, advantages, self.gradient_step, rows_of,
            clip_coef=clip_coef,
        )
        self.num_transitions += n
        self._data = []  # on-policy: the rollout is spent
        return {
            **result,
            "charts/explained_variance": explained_variance(estimates.values, estimates.returns),
            "charts/learning_rate": learning_rate,
            "charts/clip_coef": clip_coef,
            "charts/rollout_size": float(n),
            **self._std_metrics(),
        }

    def minibatch_units(self, data: Transitions) -> tuple[int, Evaluate, Callable[[torch.Tensor], torch.Tensor] | None]:
        """What step 6 draws minibatches of: (the number of units, ``evaluate(units)``, ``rows_of``; `ppo_epochs`).

        Here the units are the rollout's rows (gathered with index_select: the same rows as
        indexing, several times faster on CPU); a recurrent PPO draws sequences instead.
        """
        obs = self.encode(data.obs)
        actions = self.action_tensor(data.actions)
        masks = self.mask_tensor(data.legal_mask)

        def evaluate(idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
            return self.network.evaluate(
                obs.index_select(0, idx), actions.index_select(0, idx),
                None if masks is None else masks.index_select(0, idx),
            )

        return len(data), evaluate, None


def ppo_epochs(
    config: PPOUpdateConfig,
    rng: np.random.Generator,
    rows: int,
    evaluate: Evaluate,
    old_log_probs: torch.Tensor,
    old_values: torch.Tensor,
    targets: torch.Tensor,
    advantages: torch.Tensor,
    gradient_step: Callable[[torch.Tensor], float],
    rows_of: Callable[[torch.Tensor], torch.Tensor] | None = None,
    clip_coef: float | None = None,
) -> dict[str, float]:
    """Step 6 of A13.179: ``num_epochs`` passes over `rows` dataset rows in minibatches drawn with `rng`.

    ``evaluate(idx)`` gives (log π_θ(a|s), entropy, V_θ(s)) of the rows `idx` under the current
    parameters; ``gradient_step(loss)`` takes one optimiser step and returns the gradient norm.
    With `rows_of`, the minibatches are drawn over `rows` units of several rows each (a recurrent
    learner's sequences): ``rows_of(idx)`` names the dataset rows of units `idx`, in the order
    ``evaluate(idx)`` returns them, and `old_log_probs` ... `advantages` are indexed by those rows.
    `clip_coef` replaces ``config.clip_coef`` (an annealed ϵ).
    Metrics: the losses, approximate KL, clip fraction and gradient norm averaged over the
    minibatch steps taken, and the epochs and steps taken.
    """
    totals = {"policy": 0.0, "value": 0.0, "entropy": 0.0, "kl": 0.0, "clip": 0.0, "norm": 0.0}
    steps, epochs, stopped = 0, 0, False
    value_clip = config.value_clip_coef if config.clip_value_loss else None
    ratio_clip = config.clip_coef if clip_coef is None else clip_coef
    for _ in range(config.num_epochs):
        order = torch.from_numpy(rng.permutation(rows))
        for start in range(0, rows, config.minibatch_size):
            units = order[start : start + config.minibatch_size]
            log_probs, entropy, values = evaluate(units)
            idx = units if rows_of is None else rows_of(units)
            batch_old_log_probs = old_log_probs.index_select(0, idx)
            log_ratio = log_probs - batch_old_log_probs
            with torch.no_grad():
                # k3 estimator of KL(π_old ‖ π_θ): unbiased and never negative.
                approx_kl = float(((log_ratio.exp() - 1.0) - log_ratio).mean())
            if config.target_kl is not None and approx_kl > config.target_kl:
                stopped = True  # this minibatch would take the policy too far: no step from it or after it
                break
            # 6.1 critic: the clipped value loss (A13.178).
            value_loss = clipped_value_loss(values, old_values.index_select(0, idx), targets.index_select(0, idx), value_clip)
            # 6.2 advantages standardised within the minibatch.
            batch_advantages = advantages.index_select(0, idx)
            if config.normalize_advantages:
                batch_advantages = normalize_advantages(batch_advantages)
            # 6.3 actor: the clipped surrogate (A13.177), with the entropy bonus; one combined step.
            policy_loss, clip_fraction = clipped_surrogate_loss(log_probs, batch_old_log_probs, batch_advantages, ratio_clip)
            entropy_mean = entropy.mean()
            totals["norm"] += gradient_step(actor_critic_loss(policy_loss, value_loss, entropy_mean, config))
            totals["policy"] += float(policy_loss.detach())
            totals["value"] += float(value_loss.detach())
            totals["entropy"] += float(entropy_mean.detach())
            totals["kl"] += approx_kl
            totals["clip"] += float(clip_fraction)
            steps += 1
        if stopped:
            break
        epochs += 1
    mean = {key: value / max(steps, 1) for key, value in totals.items()}
    return {
        "losses/policy": mean["policy"],
        "losses/value": mean["value"],
        "losses/entropy": mean["entropy"],
        "charts/approx_kl": mean["kl"],
        "charts/clip_fraction": mean["clip"],
        "charts/grad_norm": mean["norm"],
        "charts/epochs": float(epochs),
        "charts/minibatch_steps": float(steps),
        "charts/early_stopped": float(stopped),
    }
