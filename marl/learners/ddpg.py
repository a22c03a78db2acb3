"""Deep Deterministic Policy Gradient, DDPG (A13.184), with Gaussian or Ornstein–Uhlenbeck noise (A13.183).

DDPG learns a deterministic actor π_ω(s) and a critic Q_θ(s, a) off-policy from a replay buffer,
with Polyak-averaged target networks. The steps of A13.184 and where they happen:

1. update the exploration noise ε and 2. act a = clip(π_ω(s) + ε): `DDPG.snapshot`, a
   `DeterministicPolicy` with the learner's `ExplorationNoise` (uniform-random actions for the
   first ``learning_starts`` env steps);
3. execute a: the collector; 4. store the transition in D: ``observe``;
5. sample a minibatch of B transitions: ``update`` (``train_frequency`` / ``gradient_steps``);
6. target, 7. critic step, 8. actor step, 9. soft update every K steps: `DDPG.update_step`.

Everything around these steps is the off-policy kit's (`marl.learners.off_policy`): the learner
protocol, the replay schedule, unit-box actions, OU noise per env stream, bootstrapping at
truncation but not at termination, and the state layout.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch

from marl.learners.off_policy import (
    AT_LEAST_ONE, ActionScaling, Critic, DeterministicActor, DeterministicPolicy, ExplorationConfig, ExplorationNoise,
    OffPolicyLearner, TensorBatch, adam, frozen_copy, polyak_update,
)
from marl.schema import validate

__all__ = ["DDPG", "DDPGConfig"]


@dataclass
class DDPGConfig(ExplorationConfig):
    """Hyperparameters of DDPG (A13.184): the off-policy fields, the exploration noise and K."""

    target_network_frequency: int = field(default=1, metadata=AT_LEAST_ONE)  # K: soft-update the targets every K steps

    def __post_init__(self) -> None:
        """Check every field against its bounds (errors name ``ddpg.<field>``)."""
        validate(self, "ddpg")


class DDPG(OffPolicyLearner):
    """Deep Deterministic Policy Gradient (A13.184) for one agent with a Box action space (a `marl.core.Learner`)."""

    algorithm = "ddpg"
    config_class = DDPGConfig
    state_modules = ("actor", "critic", "actor_target", "critic_target")
    state_optimizers = ("actor", "critic")

    def __init__(self, config: DDPGConfig, observation_space: Any, action_space: Any, seed: int) -> None:
        """Initialization: actor π_ω, critic Q_θ, targets ω' ← ω and θ' ← θ, optimisers, replay D and noise ε = 0."""
        super().__init__(config, observation_space, action_space, seed)
        self.scaling = ActionScaling(action_space)
        d, hidden, init = self.scaling.dim, config.hidden_sizes, self.init_generator
        self.actor = DeterministicActor(self.obs_dim, d, hidden, init)
        self.critic = Critic(self.obs_dim, d, hidden, init)
        self.actor_target = frozen_copy(self.actor)
        self.critic_target = frozen_copy(self.critic)
        self.actor_optimizer = adam(self.actor.parameters(), config.actor_learning_rate)
        self.critic_optimizer = adam(self.critic.parameters(), config.critic_learning_rate)
        self.noise = ExplorationNoise(config.noise_type, config.exploration_noise, config.ou_theta, d)

    def snapshot(self, explore: bool) -> DeterministicPolicy:
        """Steps 1–2: π_ω(s) plus the next noise ε, clipped to the box (explore), or the greedy π_ω(s)."""
        return DeterministicPolicy(self.actor, self.observation_space, self.scaling, self.noise if explore else None)

    def target(self, batch: TensorBatch) -> torch.Tensor:
        """Step 6: y = r + γ (1 − terminated) Q_θ'(s', π_ω'(s'))."""
        with torch.no_grad():
            next_q = self.critic_target(batch.next_obs, self.actor_target(batch.next_obs))
            return batch.rewards + batch.bootstrap * next_q

    def update_step(self, batch: TensorBatch) -> dict[str, float]:
        """Steps 6–9 on one minibatch (step 5, sampling it, is ``update``'s)."""
        # 6. The target y.
        y = self.target(batch)
        # 7. One gradient step on the critic's mean squared Bellman error (1/B) Σ (Q_θ(s, a) − y)².
        q = self.critic(batch.obs, batch.actions)
        critic_loss = torch.mean((q - y) ** 2)
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        # 8. The deterministic policy gradient: ascend Q_θ(s, π_ω(s)) through the critic. The critic's
        #    parameters collect gradients here too; its zero_grad above clears them before its next step.
        actor_loss = -self.critic(batch.obs, self.actor(batch.obs)).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()
        # 9. Every K gradient steps, soft-update both targets.
        self.num_gradient_steps += 1
        if self.num_gradient_steps % self.config.target_network_frequency == 0:
            polyak_update(self.critic, self.critic_target, self.config.tau)
            polyak_update(self.actor, self.actor_target, self.config.tau)
        return {
            "losses/critic": float(critic_loss.item()),
            "losses/actor": float(actor_loss.item()),
            "charts/q_mean": float(q.mean().item()),
        }
