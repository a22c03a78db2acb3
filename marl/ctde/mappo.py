"""Multi-Agent PPO, MAPPO: PPO (A13.179) with a centralised value function (CTDE, A13.261).

One actor shared by every agent (parameter sharing: the agent's one-hot id appended to its
observation) acts on local observations only; one critic V(s, id_i) sees the global state
s = (o_1..o_N), the concatenation of every agent's observation, and the agent's id. Values are
normalised (`marl.normalization.ValueNormalizer`), as MAPPO does.

One iteration, PPO's steps (A13.179) with the centralised critic:

1. The Trainer's collector gathers transitions with the exploring policies; `observe` aligns the
   agents' rows by (env_index, episode_id, episode_step) (`marl.ctde.maddpg.JointRows`), so every
   row knows the global state s and s'. Once ``rollout_steps`` env steps are stored, `update`
   learns from them and drops them.
2-4. V_old(s, id_i) and V_old(s', id_i); GAE (A13.172, `marl.buffers.gae`) along each (env copy,
   agent) stream — terminated rows bootstrap from nothing, truncated ones (MPE's time limit) from
   V(s'); critic targets y = Â + V_old.
5-6. ``num_epochs`` passes over all agents' rows in minibatches of ``minibatch_size``
   (`marl.learners.ppo.ppo_epochs`, PPO's own step 6): the clipped value loss (A13.178) on
   normalised targets, the clipped surrogate (A13.177) with standardised advantages and an
   entropy bonus, one Adam step on their sum with the gradient norm clipped.

The config is PPO's iteration fields (`marl.learners.ppo.PPOUpdateConfig`) with MAPPO's
defaults; the losses are the actor-critic kit's (`marl.learners.actor_critic`), GAE is
`marl.buffers.gae`.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from marl.buffers import ENV_INDEX, EPISODE_ID, concat_transitions, gae, transitions_from_state, transitions_state
from marl.normalization import ValueNormalizer
from marl.core import AgentID, GameHandle, Policy, Transitions
from marl.ctde.spaces import shared_spaces
from marl.ctde.maddpg import JointRows
from marl.errors import CheckpointError, ConfigError
from marl.independent import AgentIdPolicy, append_agent_ids
from marl.learners.actor_critic import (
    ACTIVATIONS, ActorCriticPolicy, action_distribution, action_tensor, clipped_gradient_step,
    explained_variance,
)
from marl.learners.ppo import PPOUpdateConfig, ppo_epochs
from marl.networks import encode_obs, mlp, obs_size

__all__ = ["MAPPO", "MAPPOConfig"]


@dataclass
class MAPPOConfig(PPOUpdateConfig):
    """Hyperparameters of MAPPO (PPO, A13.179, with a centralised critic); PPO's fields with MAPPO's defaults."""

    section = "mappo"

    rollout_steps: int = field(default=1600, metadata={"min": 1})  # env steps (joint rows); each holds one row per agent
    minibatch_size: int = field(default=1600, metadata={"min": 1})  # agent rows per minibatch
    learning_rate: float = field(default=7e-4, metadata={"min": 0.0, "exclusive_min": True})
    value_coef: float = field(default=1.0, metadata={"min": 0.0})
    entropy_coef: float = 0.01
    max_grad_norm: float | None = field(default=10.0, metadata={"min": 0.0, "exclusive_min": True})
    normalize_values: bool = True
    hidden_sizes: tuple[int, ...] = field(default=(64, 64), metadata={"min": 1, "min_length": 1})


class MAPPO:
    """MAPPO for a game whose agents share observation and action spaces; a `marl.core.JointLearner`."""

    algorithm = "mappo"

    def __init__(self, config: MAPPOConfig, game: GameHandle, seed: int) -> None:
        """The shared actor and the centralised critic, initialised from `seed` (torch's global RNG untouched)."""
        self.config = config
        self.game = game
        self.agents: list[AgentID] = list(game.agents)
        self.trained_agents = list(self.agents)
        self.observation_space, self.action_space = shared_spaces(game, "mappo", "one actor")
        if not isinstance(self.action_space, (spaces.Discrete, spaces.Box)):
            raise ConfigError(f"train.trainer: mappo needs Discrete or Box actions, got {self.action_space}")
        self.discrete = isinstance(self.action_space, spaces.Discrete)
        n = len(self.agents)
        self.obs_dim = obs_size(self.observation_space)
        self.state_dim = self.obs_dim * n
        action_dim = int(self.action_space.n) if self.discrete else int(np.prod(self.action_space.shape))
        act = ACTIVATIONS[config.activation]
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(seed))
            self.actor = mlp([self.obs_dim + n, *config.hidden_sizes, action_dim], act, output_gain=0.01)
            self.critic = mlp([self.state_dim + n, *config.hidden_sizes, 1], act, output_gain=1.0)
        self.log_std = None if self.discrete else nn.Parameter(torch.full((action_dim,), float(config.initial_log_std)))
        self._parameters = [*self.actor.parameters(), *self.critic.parameters(), *([self.log_std] if self.log_std is not None else [])]
        self.optimizer = torch.optim.Adam(self._parameters, lr=config.learning_rate, eps=config.adam_eps, foreach=True)
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed)]))
        self.value_normalizer = ValueNormalizer() if config.normalize_values else None
        self.rows = JointRows(self.agents)
        self._data: list[dict[AgentID, Transitions]] = []
        self._stored = 0
        self.num_updates = 0
        self._policies: dict[bool, dict[AgentID, Policy]] = {}
        self._actor_space = spaces.Box(-np.inf, np.inf, shape=(self.obs_dim + n,), dtype=np.float32)

    # --- JointLearner protocol -----------------------------------------------------------------------

    def policies(self, explore: bool = True) -> dict[AgentID, Policy]:
        """The shared actor seen from each agent (its id appended): one batched call for all agents."""
        if explore not in self._policies:
            layers = [(m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy())
                      for m in self.actor if isinstance(m, nn.Linear)]
            log_std = None if self.log_std is None else self.log_std.detach().numpy().copy()
            inner = ActorCriticPolicy(layers, self.config.activation, self._actor_space, self.action_space, log_std, explore)
            self._policies[explore] = {a: AgentIdPolicy(inner, i, len(self.agents)) for i, a in enumerate(self.agents)}
        return dict(self._policies[explore])

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """Align the agents' rows (step 1) and keep them for the next iteration."""
        aligned = self.rows.add(transitions)
        if aligned:
            self._data.append(aligned)
            self._stored += len(aligned[self.agents[0]])

    def update(self) -> dict[str, float]:
        """One PPO iteration once ``rollout_steps`` env steps are stored (steps 2-6); {} before."""
        if self._stored < self.config.rollout_steps:
            return {}
        metrics = self._learn()
        self._data, self._stored = [], 0
        self.num_updates += 1
        self._policies = {}
        return {f"shared/{k}": v for k, v in metrics.items()}

    def state_dict(self) -> dict[str, Any]:
        """Weights, optimiser, value normaliser, RNG, stored rollout, pending rows and counters."""
        return {
            "algorithm": self.algorithm,
            "config": asdict(self.config),
            "actor": {k: v.detach().clone() for k, v in self.actor.state_dict().items()},
            "critic": {k: v.detach().clone() for k, v in self.critic.state_dict().items()},
            "log_std": None if self.log_std is None else self.log_std.detach().clone(),
            "optimizer": copy.deepcopy(self.optimizer.state_dict()),
            "rng": copy.deepcopy(self.rng.bit_generator.state),
            "value_normalizer": None if self.value_normalizer is None else self.value_normalizer.state_dict(),
            "data": [{a: transitions_state(t) for a, t in part.items()} for part in self._data],
            "pending": self.rows.state_dict(),
            "num_updates": self.num_updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()` (CheckpointError if it does not fit)."""
        try:
            if state["algorithm"] != self.algorithm:
                raise CheckpointError(f"state is from a {state['algorithm']} trainer, this is {self.algorithm}")
            self.actor.load_state_dict(state["actor"])
            self.critic.load_state_dict(state["critic"])
            if self.log_std is not None:
                with torch.no_grad():
                    self.log_std.copy_(torch.as_tensor(state["log_std"]))
            self.optimizer.load_state_dict(copy.deepcopy(state["optimizer"]))
            self.rng.bit_generator.state = copy.deepcopy(state["rng"])
            if self.value_normalizer is not None:
                self.value_normalizer.load_state_dict(state["value_normalizer"])
            self._data = [{str(a): transitions_from_state(t) for a, t in part.items()} for part in state["data"]]
            self._stored = sum(len(part[self.agents[0]]) for part in self._data)
            self.rows.load_state_dict(state["pending"])
            self.num_updates = int(state["num_updates"])
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError) as error:
            raise CheckpointError(f"mappo state does not fit this trainer: {str(error).splitlines()[0]}") from None
        self._policies = {}

    # --- the centralised critic ---------------------------------------------------------------------

    def global_state(self, obs_by_agent: Mapping[AgentID, np.ndarray]) -> np.ndarray:
        """s = (o_1..o_N): every agent's encoded observation, concatenated `[B, N·obs_dim]`."""
        return np.concatenate([encode_obs(obs_by_agent[a], self.observation_space) for a in self.agents], axis=1)

    def critic_input(self, state: np.ndarray, agent_index: int) -> torch.Tensor:
        """The critic's input (s, one-hot id) `[B, state_dim + N]`."""
        return torch.from_numpy(append_agent_ids(state, np.full(len(state), agent_index), len(self.agents)))

    def values(self, state: np.ndarray, agent_index: int) -> np.ndarray:
        """V(s, id_i) in return units `[B]` (de-standardised when values are normalised)."""
        with torch.no_grad():
            raw = self.critic(self.critic_input(state, agent_index)).squeeze(-1).double().numpy()
        return raw if self.value_normalizer is None else self.value_normalizer.denormalize(raw)

    def _learn(self) -> dict[str, float]:
        config = self.config
        n = len(self.agents)
        data = {a: concat_transitions([part[a] for part in self._data]) for a in self.agents}
        state = self.global_state({a: data[a].obs for a in self.agents})
        next_state = self.global_state({a: data[a].next_obs for a in self.agents})
        # Steps 2-4 per agent: V_old(s, id), V_old(s', id), GAE along each (env copy, agent) stream.
        actor_in, critic_in, actions, masks, advantages, returns, old_values = [], [], [], [], [], [], []
        for i, agent in enumerate(self.agents):
            t = data[agent]
            values, next_values = self.values(state, i), self.values(next_state, i)
            adv, ret = gae(t.rewards, values, next_values, t.terminated, t.truncated, gamma=config.gamma,
                           gae_lambda=config.gae_lambda, streams=np.asarray(t.info[ENV_INDEX]),
                           episodes=np.asarray(t.info[EPISODE_ID]))
            actor_in.append(append_agent_ids(encode_obs(t.obs, self.observation_space), np.full(len(t), i), n))
            critic_in.append(self.critic_input(state, i))
            actions.append(action_tensor(t.actions, self.action_space))
            masks.append(t.legal_mask)
            advantages.append(adv)
            returns.append(ret)
            old_values.append(values)
        obs_t = torch.from_numpy(np.concatenate(actor_in))
        critic_t = torch.cat(critic_in)
        actions_t = torch.cat(actions)
        mask_t = None if any(m is None for m in masks) else torch.from_numpy(np.concatenate(masks).astype(bool))
        advantages_np = np.concatenate(advantages)
        returns_np = np.concatenate(returns)
        values_np = np.concatenate(old_values)
        # Targets and V_old in the critic's units (standardised after folding this rollout in).
        if self.value_normalizer is not None:
            self.value_normalizer.update(returns_np)
            targets_np = self.value_normalizer.normalize(returns_np)
            old_raw_np = self.value_normalizer.normalize(values_np)
        else:
            targets_np, old_raw_np = returns_np, values_np
        targets = torch.from_numpy(targets_np.astype(np.float32))
        old_raw = torch.from_numpy(old_raw_np.astype(np.float32))
        adv_t = torch.from_numpy(advantages_np.astype(np.float32))
        with torch.no_grad():
            old_log_probs = action_distribution(self.actor(obs_t), mask_t, self.log_std).log_prob(actions_t)

        def evaluate(idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
            dist = action_distribution(self.actor(obs_t[idx]), None if mask_t is None else mask_t[idx], self.log_std)
            return dist.log_prob(actions_t[idx]), dist.entropy(), self.critic(critic_t[idx]).squeeze(-1)

        def gradient_step(loss: torch.Tensor) -> float:
            return clipped_gradient_step(self.optimizer, self._parameters, loss, config.max_grad_norm)

        rows = len(obs_t)
        # Step 6, PPO's.
        metrics = ppo_epochs(config, self.rng, rows, evaluate, old_log_probs, old_raw, targets, adv_t, gradient_step)
        return {
            **metrics,
            "charts/explained_variance": explained_variance(values_np, returns_np),
            "charts/rollout_rows": float(rows),
        }
