"""Twin Delayed DDPG, TD3 (A13.185): clipped double Q, target policy smoothing, delayed actor updates.

TD3 is DDPG (`marl.learners.ddpg`, A13.184) with three changes against overestimation: two
critics whose minimum makes the target, clipped noise on the target action, and an actor (and
targets) updated only every ``policy_delay`` critic updates. The steps of A13.185 and where they
happen:

1. act a = clip(π_ω(s) + ε) with Gaussian or OU noise (A13.183): `TD3.snapshot` (uniform-random
   actions for the first ``learning_starts`` env steps);
2. execute a and store the transition in D: the collector and ``observe``;
3. sample a minibatch of B transitions: ``update``;
4. the smoothed target action and 5. the clipped double-Q target: `TD3.target`;
6. both critic steps and 7. every d steps the actor step and the three soft updates: `TD3.update_step`.

The off-policy kit (`marl.learners.off_policy`) provides the rest, as for DDPG: unit-box actions
and noise scales, OU streams, the learning schedule, bootstrapping and the state layout.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch

from marl.learners.off_policy import (
    AT_LEAST_ONE, NON_NEGATIVE, ActionScaling, Critic, DeterministicActor, DeterministicPolicy, ExplorationConfig,
    ExplorationNoise, OffPolicyLearner, TensorBatch, adam, frozen_copy, polyak_update,
)
from marl.schema import validate

__all__ = ["TD3", "TD3Config"]


@dataclass
class TD3Config(ExplorationConfig):
    """Hyperparameters of TD3 (A13.185): the off-policy fields, the exploration noise, d, σ_target and c."""

    policy_delay: int = field(default=2, metadata=AT_LEAST_ONE)  # d: actor and target updates every d critic updates
    target_policy_noise: float = field(default=0.2, metadata=NON_NEGATIVE)  # σ_target of the smoothing noise ξ
    noise_clip: float = field(default=0.5, metadata=NON_NEGATIVE)  # c: ξ is clipped to [-c, c]

    def __post_init__(self) -> None:
        """Check every field against its bounds (errors name ``td3.<field>``)."""
        validate(self, "td3")


class TD3(OffPolicyLearner):
    """Twin Delayed DDPG (A13.185) for one agent with a Box action space (a `marl.core.Learner`).

    ``num_gradient_steps`` counts critic updates; the actor moves on every d-th.
    """

    algorithm = "td3"
    config_class = TD3Config
    state_modules = ("actor", "critic1", "critic2", "actor_target", "critic1_target", "critic2_target")
    state_optimizers = ("actor", "critic")

    def __init__(self, config: TD3Config, observation_space: Any, action_space: Any, seed: int) -> None:
        """Initialization: actor π_ω, critics Q_θ1 and Q_θ2, targets ω' ← ω and θ'_i ← θ_i, optimisers, replay D."""
        super().__init__(config, observation_space, action_space, seed)
        self.scaling = ActionScaling(action_space)
        d, hidden, init = self.scaling.dim, config.hidden_sizes, self.init_generator
        self.actor = DeterministicActor(self.obs_dim, d, hidden, init)
        self.critic1 = Critic(self.obs_dim, d, hidden, init)
        self.critic2 = Critic(self.obs_dim, d, hidden, init)
        self.actor_target = frozen_copy(self.actor)
        self.critic1_target = frozen_copy(self.critic1)
        self.critic2_target = frozen_copy(self.critic2)
        self.actor_optimizer = adam(self.actor.parameters(), config.actor_learning_rate)
        self.critic_optimizer = adam([*self.critic1.parameters(), *self.critic2.parameters()], config.critic_learning_rate)
        self.noise = ExplorationNoise(config.noise_type, config.exploration_noise, config.ou_theta, d)

    def snapshot(self, explore: bool) -> DeterministicPolicy:
        """Step 1: clip(π_ω(s) + ε) (explore), or the greedy π_ω(s)."""
        return DeterministicPolicy(self.actor, self.observation_space, self.scaling, self.noise if explore else None)

    def target(self, batch: TensorBatch) -> torch.Tensor:
        """Steps 4–5: ã = clip(π_ω'(s') + clip(ξ, −c, c)), y = r + γ (1 − terminated) min_i Q_θ'i(s', ã)."""
        with torch.no_grad():
            # 4. The target action, smoothed by clipped noise ξ ~ N(0, σ_target²) and clipped to the box.
            next_action = self.actor_target(batch.next_obs)
            xi = torch.randn(next_action.shape, generator=self.generator) * self.config.target_policy_noise
            smoothed = (next_action + xi.clamp(-self.config.noise_clip, self.config.noise_clip)).clamp(-1.0, 1.0)
            # 5. The smaller of the two target critics' values makes the target.
            next_q = torch.minimum(
                self.critic1_target(batch.next_obs, smoothed), self.critic2_target(batch.next_obs, smoothed)
            )
            return batch.rewards + batch.bootstrap * next_q

    def update_step(self, batch: TensorBatch) -> dict[str, float]:
        """Steps 4–7 on one minibatch (step 3, sampling it, is ``update``'s)."""
        # 4–5. The target y.
        y = self.target(batch)
        # 6. Both critics regress on the same target; one optimiser steps the summed loss, which is a
        #    separate gradient step per critic since they share no parameters.
        q1 = self.critic1(batch.obs, batch.actions)
        q2 = self.critic2(batch.obs, batch.actions)
        loss1, loss2 = torch.mean((q1 - y) ** 2), torch.mean((q2 - y) ** 2)
        self.critic_optimizer.zero_grad(set_to_none=True)
        (loss1 + loss2).backward()
        self.critic_optimizer.step()
        self.num_gradient_steps += 1
        metrics = {
            "losses/critic": float((loss1.item() + loss2.item()) / 2.0),
            "charts/q_mean": float(q1.mean().item()),
        }
        # 7. Every d critic updates, the actor ascends Q_θ1(s, π_ω(s)), then the three targets move.
        if self.num_gradient_steps % self.config.policy_delay == 0:
            actor_loss = -self.critic1(batch.obs, self.actor(batch.obs)).mean()
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_optimizer.step()
            polyak_update(self.critic1, self.critic1_target, self.config.tau)
            polyak_update(self.critic2, self.critic2_target, self.config.tau)
            polyak_update(self.actor, self.actor_target, self.config.tau)
            metrics["losses/actor"] = float(actor_loss.item())
        return metrics
