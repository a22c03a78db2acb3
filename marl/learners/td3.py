"""Twin Delayed DDPG, TD3 (A13.185): clipped double Q, target policy smoothing, delayed actor updates.

TD3 is DDPG (`marl.learners.ddpg`) with three changes against overestimation: two critics whose
minimum makes the target, clipped noise on the target action, and an actor (and targets) updated
only every ``policy_delay`` critic updates. A13.185's steps 1–2 (act with noise, store) are
``policy(explore=True)``, the collector and `TD3.observe`; step 3 (sample) is `TD3.update`, and
steps 4–7 (smoothed target action, clipped double-Q target, critic steps, delayed actor step and
soft updates) are `TD3._gradient_step`, in order. Everything else — unit-box actions, Gaussian
or OU exploration noise (A13.183) and how OU follows env streams, learning_starts /
train_frequency / gradient_steps, bootstrapping at truncation but not at termination, state
dicts — is DDPG's, imported from there and described in its module docstring.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import nn

from marl.core import Transitions, UniformRandomPolicy
from marl.errors import CheckpointError, ConfigError
from marl.learners.ddpg import (
    ActionScaling,
    Critic,
    DeterministicActor,
    DeterministicPolicy,
    ExplorationNoise,
    ReplaySchedule,
    TensorBatch,
    adam,
    check_actions,
    check_noise_config,
    check_off_policy_config,
    frozen_copy,
    learner_state,
    load_learner_state,
    mean_metrics,
    polyak_update,
    require_float,
    require_int,
    seeded_generators,
    tensor_batch,
)
from marl.networks import obs_size

__all__ = ["TD3", "TD3Config"]


@dataclass
class TD3Config:
    """Hyperparameters of TD3 (A13.185); noise scales are fractions of the action half-range."""

    buffer_size: int = 1_000_000  # replay capacity |D|
    batch_size: int = 256  # B
    learning_starts: int = 1_000  # env steps of uniform-random actions before the first update
    train_frequency: int = 1  # env steps per training round
    gradient_steps: int = 1  # critic gradient steps per training round
    gamma: float = 0.99  # discount γ
    tau: float = 0.005  # soft update coefficient β
    policy_delay: int = 2  # d: actor and target updates every d critic updates
    target_policy_noise: float = 0.2  # σ_target of the smoothing noise ξ
    noise_clip: float = 0.5  # c: ξ is clipped to [-c, c]
    actor_learning_rate: float = 3e-4
    critic_learning_rate: float = 3e-4  # one Adam over both critics
    hidden_sizes: tuple[int, ...] = (256, 256)  # of the actor and of each critic
    noise_type: str = "gaussian"  # exploration: "gaussian" or "ou" (A13.183)
    exploration_noise: float = 0.1  # σ
    ou_theta: float = 0.15  # θ, OU mean reversion per step (only for noise_type="ou")

    def __post_init__(self) -> None:
        """Reject values TD3 cannot use, naming the field."""
        check_off_policy_config(self, "td3")
        self.policy_delay = require_int("td3", "policy_delay", self.policy_delay, 1)
        self.target_policy_noise = require_float("td3", "target_policy_noise", self.target_policy_noise, 0.0)
        self.noise_clip = require_float("td3", "noise_clip", self.noise_clip, 0.0)
        check_noise_config(self, "td3")


class TD3:
    """Twin Delayed DDPG (A13.185) for one agent with a Box action space (a `marl.core.Learner`)."""

    algorithm = "td3"

    def __init__(self, config: TD3Config, observation_space: Any, action_space: Any, seed: int) -> None:
        """Actor, twin critics, the three targets (θ'_i ← θ_i, ω' ← ω), optimisers and replay buffer (A13.185 init)."""
        if not isinstance(config, TD3Config):
            raise ConfigError(f"TD3 needs a TD3Config, got {type(config).__name__}")
        self.config = config
        self.observation_space = observation_space
        self.action_space = action_space
        self.scaling = ActionScaling(action_space)
        self.obs_dim = obs_size(observation_space)
        init, self.generator, replay_rng = seeded_generators(seed)
        d, hidden = self.scaling.dim, config.hidden_sizes
        self.actor = DeterministicActor(self.obs_dim, d, hidden, init)
        self.critic1 = Critic(self.obs_dim, d, hidden, init)
        self.critic2 = Critic(self.obs_dim, d, hidden, init)
        self.actor_target = frozen_copy(self.actor)
        self.critic1_target = frozen_copy(self.critic1)
        self.critic2_target = frozen_copy(self.critic2)
        self.actor_optimizer = adam(self.actor.parameters(), config.actor_learning_rate)
        self.critic_optimizer = adam([*self.critic1.parameters(), *self.critic2.parameters()], config.critic_learning_rate)
        self.noise = ExplorationNoise(config.noise_type, config.exploration_noise, config.ou_theta, d)
        self.replay = ReplaySchedule(config, replay_rng)
        self.num_gradient_steps = 0  # critic updates so far; the actor moves on every d-th

    # --- Learner protocol --------------------------------------------------------------------

    def policy(self, explore: bool = True) -> DeterministicPolicy | UniformRandomPolicy:
        """clip(π(s) + ε) (explore; uniform random before ``learning_starts``) or the greedy π(s), as a frozen snapshot."""
        if explore and self.replay.warming_up:
            return UniformRandomPolicy(self.action_space)
        return DeterministicPolicy(self.actor, self.observation_space, self.scaling, self.noise if explore else None)

    def observe(self, transitions: Transitions) -> None:
        """Store a batch in the replay buffer (A13.185 step 2) and restart the noise of streams that ended."""
        check_actions(transitions, self.action_space)
        self.replay.add(transitions)
        self.noise.end_streams(transitions)

    def update(self) -> dict[str, float]:
        """Run the gradient steps due now; metrics averaged over them (the actor's over its delayed steps), {} if none."""
        steps = self.replay.due()
        return mean_metrics([self._gradient_step(self._batch(self.replay.sample())) for _ in range(steps)])

    # --- the algorithm -----------------------------------------------------------------------

    def _batch(self, transitions: Transitions) -> TensorBatch:
        unit = self.scaling.to_unit(transitions.actions)
        return tensor_batch(transitions, self.observation_space, self.obs_dim, self.config.gamma, unit)

    def target(self, batch: TensorBatch) -> torch.Tensor:
        """A13.185 steps 4–5: ã = clip(π_ω'(s') + clip(ξ, −c, c)), y = r + γ (1 − terminated) min_i Q_θ'i(s', ã)."""
        with torch.no_grad():
            next_action = self.actor_target(batch.next_obs)
            xi = torch.randn(next_action.shape, generator=self.generator) * self.config.target_policy_noise
            smoothed = (next_action + xi.clamp(-self.config.noise_clip, self.config.noise_clip)).clamp(-1.0, 1.0)
            next_q = torch.minimum(
                self.critic1_target(batch.next_obs, smoothed), self.critic2_target(batch.next_obs, smoothed)
            )
            return batch.rewards + batch.bootstrap * next_q

    def _gradient_step(self, batch: TensorBatch) -> dict[str, float]:
        """A13.185 steps 4–7 on one minibatch (step 3, sampling, is the caller's)."""
        y = self.target(batch)  # steps 4–5
        # Step 6: both critics regress on the same target; one optimiser steps the summed loss,
        # which is a separate gradient step per critic since they share no parameters.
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
        # Step 7: every d critic updates, the actor ascends Q_θ1(s, π(s)), then the three targets move.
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

    # --- state -------------------------------------------------------------------------------

    def _parts(self) -> tuple[dict[str, nn.Module], dict[str, torch.optim.Optimizer]]:
        modules = {
            "actor": self.actor, "critic1": self.critic1, "critic2": self.critic2,
            "actor_target": self.actor_target, "critic1_target": self.critic1_target, "critic2_target": self.critic2_target,
        }
        return modules, {"actor": self.actor_optimizer, "critic": self.critic_optimizer}

    def state_dict(self) -> dict[str, Any]:
        """Networks, targets, optimisers, replay buffer, RNG states, OU noise state and counters."""
        modules, optimizers = self._parts()
        extra = {"num_gradient_steps": self.num_gradient_steps, "noise": self.noise.state_dict()}
        return learner_state(self.algorithm, self.config, modules, optimizers, self.replay, self.generator, extra)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()` (CheckpointError if it was saved by a different kind or shape of learner)."""
        modules, optimizers = self._parts()
        extra = load_learner_state(state, self.algorithm, modules, optimizers, self.replay, self.generator)
        try:
            self.num_gradient_steps = int(extra["num_gradient_steps"])
            self.noise.load_state_dict(extra["noise"])
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"td3 learner state is malformed: {error}") from None
