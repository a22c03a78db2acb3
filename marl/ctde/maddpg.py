"""Multi-Agent DDPG, MADDPG (A13.263): decentralised actors, centralised critics, one joint replay buffer.

Each agent i has an actor μ_i(o_i) and a critic Q_i(x, a_1..a_N) on the joint observation
x = (o_1..o_N) and every agent's action, each with a target copy. A13.263's steps:

1. ``policies(explore=True)`` acts a_i = μ_i(o_i) + ε_i: for Discrete actions the hard sample of
   the Gumbel-softmax of the actor's logits (an exact categorical draw from softmax(logits),
   noise from the collector's rng); for Box actions (mpe2's ``continuous_actions=True``, float32)
   tanh(μ_i) in the unit box plus Gaussian noise, mapped onto the env's box.
2. The Trainer's collector executes the joint action; `observe` aligns the agents' rows
   explicitly by (env_index, episode_id, episode_step) — never by their order — and stores joint
   rows (x, a, r, x', terminated) in one `marl.buffers.ReplayBuffer`.
3. Per agent i and gradient step, a minibatch of B joint rows; every target action
   a'_j = μ'_j(o'_j) from agent j's *target* actor (Discrete: its greedy one-hot), and
   y_i = r_i + γ (1 − terminated_i) Q'_i(x', a'_1..a'_N). MPE ends episodes by truncation only,
   which bootstraps like any other row.
4. Critic step on (Q_i(x, a) − y_i)², the gradient norm clipped.
5. Actor step on −Q_i(x, a_1..μ_i(o_i)..a_N) + λ·mean(logits²): agent i's action from its current
   actor (Discrete: straight-through Gumbel-softmax, one-hot forward and softmax gradient), every
   other agent's action as replayed (constants).
6. Soft update of every target network with τ once every agent has taken its steps.

Defaults are the original recipe (Lowe et al. 2017, paper and code): Adam lr 1e-2, γ 0.95, batch 1024, τ 0.01, 2×64
ReLU MLPs, buffer 1e6, learning from 25,600 stored rows on, one gradient step per agent every
100 env steps, gradient norm clipped at 0.5, policy regulariser 1e-3. The exploring policy acts
from the first step (no uniform-random warm-up), as in the original code. One departure: the
original's target actions are soft Gumbel-softmax samples of the target actors; here they are
the target actors' greedy one-hot actions, the same kind of input (one-hot) the critic is
trained on from the replay, since mpe2 takes integer actions and the replay stores one-hots.

Variants. ``centralized_critic: false`` gives each critic Q_i(o_i, a_i) only — the paper's DDPG
baseline (independent learners trained on the same data). ``shared_parameters: true`` gives all
agents one actor and one critic (identical spaces needed) with the agent's one-hot id appended
to both inputs. Mixed games need nothing special: every agent has its own reward and critic.

Env steps are joint rows: one step of one env copy, the unit the Trainer counts in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from marl.buffers import (
    ENV_INDEX, EPISODE_ID, EPISODE_STEP, concat_transitions, index_transitions, transitions_from_state, transitions_state,
)
from marl.core import AgentID, GameHandle, Policy, Transitions
from marl.ctde.spaces import shared_spaces
from marl.errors import CheckpointError, ConfigError
from marl.independent import AgentIdPolicy
from marl.learners.off_policy import (
    AT_LEAST_ONE, LEFT_OPEN_UNIT, NON_NEGATIVE, POSITIVE, UNIT_INTERVAL, ActionScaling, FrozenMLP, OffPolicyConfig,
    ReplaySchedule, adam, build_mlp, frozen_copy, learner_state, load_learner_state, mean_metrics, polyak_update,
    seeded_generators,
)
from marl.networks import encode_obs, obs_size
from marl.schema import validate

__all__ = ["JointRows", "MADDPG", "MADDPGConfig", "MADDPGPolicy", "align_agents", "gumbel_softmax_straight_through"]

_ALIGN_KEYS = (ENV_INDEX, EPISODE_ID, EPISODE_STEP)


# --- aligning the agents' rows (shared by MAPPO and QMIX) ------------------------------------------


def align_agents(
    parts: Mapping[AgentID, Transitions], agents: Sequence[AgentID]
) -> tuple[dict[AgentID, Transitions], dict[AgentID, Transitions]]:
    """Rows of every agent matched by (env_index, episode_id, episode_step): (aligned, left over).

    Row k of every aligned agent's Transitions is the same env step of the same copy, in the
    first agent's arrival order; rows some agent has not delivered yet are left over.
    """
    keyed: dict[AgentID, dict[tuple[int, int, int], int]] = {}
    for agent in agents:
        t = parts.get(agent)
        if t is None or not len(t):
            keyed[agent] = {}
            continue
        missing = [k for k in _ALIGN_KEYS if k not in t.info]
        if missing:
            raise ConfigError(f"{agent}: transitions lack info {missing}; a joint trainer aligns agents by them")
        cols = [np.asarray(t.info[k], dtype=np.int64) for k in _ALIGN_KEYS]
        keyed[agent] = {(int(a), int(b), int(c)): row for row, (a, b, c) in enumerate(zip(*cols))}
    first = keyed[agents[0]]
    common = [key for key in first if all(key in keyed[a] for a in agents[1:])]
    aligned: dict[AgentID, Transitions] = {}
    leftover: dict[AgentID, Transitions] = {}
    for agent in agents:
        t = parts.get(agent)
        if t is None or not len(t):
            continue
        rows = np.asarray([keyed[agent][key] for key in common], dtype=np.int64)
        aligned[agent] = index_transitions(t, rows)
        rest = np.setdiff1d(np.arange(len(t)), rows)
        if rest.size:
            leftover[agent] = index_transitions(t, rest)
    if not common:
        aligned = {}
    return aligned, leftover


class JointRows:
    """Per-agent transitions made into joint rows, holding back rows whose partners have not arrived."""

    def __init__(self, agents: Sequence[AgentID]) -> None:
        """An empty aligner for `agents`."""
        self.agents = list(agents)
        self.pending: dict[AgentID, Transitions] = {}

    def add(self, transitions: Mapping[AgentID, Transitions]) -> dict[AgentID, Transitions]:
        """Aligned rows of every agent (empty dict when none is complete yet)."""
        parts = {}
        for agent in self.agents:
            pieces = [t for t in (self.pending.get(agent), transitions.get(agent)) if t is not None and len(t)]
            if pieces:
                parts[agent] = pieces[0] if len(pieces) == 1 else concat_transitions(pieces)
        aligned, self.pending = align_agents(parts, self.agents)
        return aligned

    def state_dict(self) -> dict[str, Any]:
        """The held-back rows."""
        return {agent: transitions_state(t) for agent, t in self.pending.items()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore from `state_dict()`."""
        self.pending = {str(agent): transitions_from_state(t) for agent, t in dict(state).items()}


# --- Gumbel-softmax --------------------------------------------------------------------------------


def gumbel_softmax_straight_through(logits: torch.Tensor, temperature: float, generator: torch.Generator) -> torch.Tensor:
    """A hard one-hot sample of Gumbel-softmax(logits / τ) forward, the soft sample's gradient backward."""
    # torch.nn.functional.gumbel_softmax draws from the global RNG; the learner's noise must come
    # from its own generator (same seed, same run; exact resume).
    uniform = torch.rand(logits.shape, generator=generator, dtype=logits.dtype).clamp_(1e-10, 1.0 - 1e-7)
    gumbel = -torch.log(-torch.log(uniform))
    soft = torch.softmax((logits + gumbel) / temperature, dim=-1)
    hard = F.one_hot(soft.argmax(dim=-1), logits.shape[-1]).to(soft.dtype)
    return hard - soft.detach() + soft


# --- configuration -----------------------------------------------------------------------------------


@dataclass
class MADDPGConfig(OffPolicyConfig):
    """Hyperparameters of MADDPG (A13.263); the defaults are the original recipe (Lowe et al. 2017, paper and code)."""

    # The off-policy fields (`marl.learners.off_policy.OffPolicyConfig`) with the recipe's values.
    batch_size: int = field(default=1024, metadata=AT_LEAST_ONE)  # joint rows per gradient step
    learning_starts: int = field(default=25_600, metadata=NON_NEGATIVE)  # joint rows stored before the first gradient step
    train_frequency: int = field(default=100, metadata=AT_LEAST_ONE)  # env steps per training round
    gamma: float = field(default=0.95, metadata=UNIT_INTERVAL)
    tau: float = field(default=0.01, metadata=LEFT_OPEN_UNIT)
    actor_learning_rate: float = field(default=1e-2, metadata=POSITIVE)
    critic_learning_rate: float = field(default=1e-2, metadata=POSITIVE)
    hidden_sizes: tuple[int, ...] = field(default=(64, 64), metadata=AT_LEAST_ONE)
    # MADDPG's own.
    max_grad_norm: float | None = field(default=0.5, metadata=POSITIVE)  # None: no clipping
    policy_regularizer: float = field(default=1e-3, metadata=NON_NEGATIVE)  # λ · mean(actor output²) in the actor loss
    gumbel_temperature: float = field(default=1.0, metadata=POSITIVE)  # τ of the actor step's straight-through Gumbel-softmax
    exploration_noise: float = field(default=0.1, metadata=NON_NEGATIVE)  # Box actions: Gaussian σ, a fraction of the half-range
    centralized_critic: bool = True  # False: Q_i(o_i, a_i), the DDPG baseline
    shared_parameters: bool = False  # one actor and one critic for all agents, agent id appended

    def __post_init__(self) -> None:
        """Check every field against its bounds (errors name ``maddpg.<field>``)."""
        validate(self, "maddpg")


# --- the policy snapshot -----------------------------------------------------------------------------


class MADDPGPolicy:
    """A frozen actor as a Policy: Gumbel-sampled / greedy one-hot index (Discrete) or noisy / plain tanh box action."""

    def __init__(self, net: nn.Sequential, observation_space: Any, action_space: Any, explore: bool,
                 noise: float, extra_inputs: int = 0) -> None:
        """Snapshot `net`; `extra_inputs` is the size of an appended agent id (then the input is already flat)."""
        self.net = FrozenMLP(net)
        self.observation_space = observation_space
        self.action_space = action_space
        self.explore = bool(explore)
        self.noise = float(noise)
        self.extra_inputs = int(extra_inputs)
        self.discrete = isinstance(action_space, spaces.Discrete)
        if not self.discrete:
            self.scaling = ActionScaling(action_space)

    def _outputs(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32) if self.extra_inputs else encode_obs(obs, self.observation_space)
        return self.net(torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))).numpy().astype(np.float64)

    def _logits(self, obs: np.ndarray, legal_mask: np.ndarray | None) -> np.ndarray:
        logits = self._outputs(obs)
        if legal_mask is not None:
            legal = np.asarray(legal_mask).reshape(logits.shape).astype(bool)
            logits = np.where(legal, logits, -np.inf)
        return logits

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """softmax(logits) when exploring (the law of the Gumbel-max sample), the greedy one-hot otherwise."""
        if not self.discrete:
            raise TypeError("action_probabilities is defined for Discrete action spaces only")
        logits = self._logits(obs, legal_mask)
        if not self.explore:
            out = np.zeros_like(logits)
            out[np.arange(len(logits)), logits.argmax(axis=1)] = 1.0
            return out
        shifted = np.exp(logits - logits.max(axis=1, keepdims=True))
        return shifted / shifted.sum(axis=1, keepdims=True)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """One action per row (A13.263 step 1), noise from `rng`."""
        if self.discrete:
            logits = self._logits(obs, legal_mask)
            if self.explore:
                # argmax(logits + Gumbel) is the hard sample of the Gumbel-softmax at any temperature.
                logits = logits - np.log(-np.log(rng.uniform(1e-10, 1.0 - 1e-7, size=logits.shape)))
            return logits.argmax(axis=1).astype(np.int64) + int(self.action_space.start)
        if legal_mask is not None:
            raise ConfigError("a continuous-action policy takes no action mask")
        unit = np.tanh(self._outputs(obs))
        if self.explore and self.noise > 0:
            unit = np.clip(unit + self.noise * rng.standard_normal(unit.shape), -1.0, 1.0)
        return self.scaling.to_env(unit)


# --- the trainer -------------------------------------------------------------------------------------


class MADDPG:
    """MADDPG (A13.263) for a game's agents, a `marl.core.JointLearner` fed by the Trainer's collector."""

    algorithm = "maddpg"

    def __init__(self, config: MADDPGConfig, game: GameHandle, seed: int) -> None:
        """Actors, critics and their targets for every agent of `game`, initialised from `seed`."""
        self.config = config
        self.game = game
        self.agents: list[AgentID] = list(game.agents)
        self.trained_agents: list[AgentID] = list(self.agents)
        n = len(self.agents)
        self.obs_spaces = {a: game.observation_spaces[a] for a in self.agents}
        self.action_spaces = {a: game.action_spaces[a] for a in self.agents}
        for agent, space in self.action_spaces.items():
            if not isinstance(space, (spaces.Discrete, spaces.Box)):
                raise ConfigError(f"train.trainer_config: maddpg needs Discrete or Box actions; {agent} has {space}")
        self.discrete = {a: isinstance(s, spaces.Discrete) for a, s in self.action_spaces.items()}
        self.scaling = {a: ActionScaling(s) for a, s in self.action_spaces.items() if not self.discrete[a]}
        self.obs_dims = [obs_size(self.obs_spaces[a]) for a in self.agents]
        self.act_dims = [int(s.n) if self.discrete[a] else int(np.prod(s.shape)) for a, s in self.action_spaces.items()]
        self.obs_offsets = np.concatenate([[0], np.cumsum(self.obs_dims)]).astype(int)
        self.act_offsets = np.concatenate([[0], np.cumsum(self.act_dims)]).astype(int)
        shared = config.shared_parameters
        if shared:
            shared_spaces(game, "maddpg", "one actor and one critic", key="train.trainer_config.shared_parameters")
        self.id_size = n if shared else 0
        init, self.generator, replay_rng = seeded_generators(seed)
        # One actor / critic per agent, or one object shared by every agent.
        actors: list[nn.Module] = []
        critics: list[nn.Module] = []
        for i, agent in enumerate(self.agents):
            if shared and i > 0:
                actors.append(actors[0])
                critics.append(critics[0])
                continue
            actors.append(build_mlp(self.obs_dims[i] + self.id_size, self.act_dims[i], config.hidden_sizes, init))
            critic_in = (int(self.obs_offsets[-1] + self.act_offsets[-1]) if config.centralized_critic
                         else self.obs_dims[i] + self.act_dims[i]) + self.id_size
            critics.append(build_mlp(critic_in, 1, config.hidden_sizes, init))
        self.actors, self.critics = actors, critics
        self.unique = 1 if shared else n
        self.target_actors = [frozen_copy(actors[i]) for i in range(self.unique)]
        self.target_critics = [frozen_copy(critics[i]) for i in range(self.unique)]
        if shared:
            self.target_actors *= n
            self.target_critics *= n
        self.actor_optimizers = [adam(actors[i].parameters(), config.actor_learning_rate) for i in range(self.unique)]
        self.critic_optimizers = [adam(critics[i].parameters(), config.critic_learning_rate) for i in range(self.unique)]
        self.replay = ReplaySchedule(config, replay_rng)
        self.rows = JointRows(self.agents)
        self.num_gradient_steps = 0
        self._policies: dict[bool, dict[AgentID, Policy]] = {}

    # --- JointLearner protocol -----------------------------------------------------------------------

    def policies(self, explore: bool = True) -> dict[AgentID, Policy]:
        """Every agent's actor snapshot (cached until the next gradient step)."""
        if explore not in self._policies:
            table: dict[AgentID, Policy] = {}
            if self.config.shared_parameters:
                a = self.agents[0]
                inner = MADDPGPolicy(self.actors[0], self.obs_spaces[a], self.action_spaces[a], explore,
                                     self.config.exploration_noise, self.id_size)
                for i, agent in enumerate(self.agents):
                    table[agent] = AgentIdPolicy(inner, i, len(self.agents))
            else:
                for i, agent in enumerate(self.agents):
                    table[agent] = MADDPGPolicy(self.actors[i], self.obs_spaces[agent], self.action_spaces[agent],
                                                explore, self.config.exploration_noise)
            self._policies[explore] = table
        return dict(self._policies[explore])

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """Align the agents' rows and store them as joint rows (A13.263 step 2)."""
        aligned = self.rows.add(transitions)
        if aligned:
            self.replay.add(self.joint_transitions(aligned))

    def update(self) -> dict[str, float]:
        """The gradient steps earned since the last call (A13.263 steps 3-6); {} when none."""
        rounds = self.replay.due()
        if not rounds:
            return {}
        steps = []
        for _ in range(rounds):
            metrics: dict[str, float] = {}
            for i, agent in enumerate(self.agents):
                metrics.update(self._gradient_step(i, agent))
            for k in range(self.unique):  # step 6
                polyak_update(self.actors[k], self.target_actors[k], self.config.tau)
                polyak_update(self.critics[k], self.target_critics[k], self.config.tau)
            self.num_gradient_steps += 1
            steps.append(metrics)
        self._policies = {}
        return mean_metrics(steps)

    def state_dict(self) -> dict[str, Any]:
        """Weights, targets, optimisers, replay (and its RNG), the update generator, pending rows and counters."""
        return learner_state(self.algorithm, self.config, self._modules(), self._optimizers(), self.replay, self.generator,
                             {"num_gradient_steps": self.num_gradient_steps, "pending": self.rows.state_dict()})

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()` (CheckpointError if it was written for another setup)."""
        extra = load_learner_state(state, self.algorithm, self._modules(), self._optimizers(), self.replay, self.generator)
        try:
            self.num_gradient_steps = int(extra["num_gradient_steps"])
            self.rows.load_state_dict(extra["pending"])
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"maddpg state is malformed: {error}") from None
        self._policies = {}

    # --- data ----------------------------------------------------------------------------------------

    def action_features(self, agent: AgentID, actions: np.ndarray) -> np.ndarray:
        """Stored env actions as critic inputs: one-hot rows (Discrete) or unit-box rows (Box), float32."""
        actions = np.asarray(actions)
        if self.discrete[agent]:
            space = self.action_spaces[agent]
            index = actions.reshape(-1).astype(np.int64) - int(space.start)
            out = np.zeros((len(index), int(space.n)), dtype=np.float32)
            out[np.arange(len(index)), index] = 1.0
            return out
        return self.scaling[agent].to_unit(actions)

    def joint_transitions(self, aligned: Mapping[AgentID, Transitions]) -> Transitions:
        """Aligned per-agent rows as joint rows: concatenated observations and actions, `[B, N]` rewards and flags."""
        first = aligned[self.agents[0]]
        return Transitions(
            obs=np.concatenate([encode_obs(aligned[a].obs, self.obs_spaces[a]) for a in self.agents], axis=1),
            actions=np.concatenate([self.action_features(a, aligned[a].actions) for a in self.agents], axis=1),
            rewards=np.stack([np.asarray(aligned[a].rewards, dtype=np.float32) for a in self.agents], axis=1),
            next_obs=np.concatenate([encode_obs(aligned[a].next_obs, self.obs_spaces[a]) for a in self.agents], axis=1),
            terminated=np.stack([np.asarray(aligned[a].terminated, dtype=bool) for a in self.agents], axis=1),
            truncated=np.stack([np.asarray(aligned[a].truncated, dtype=bool) for a in self.agents], axis=1),
            info={k: np.asarray(first.info[k], dtype=np.int64) for k in _ALIGN_KEYS},
        )

    # --- the update ----------------------------------------------------------------------------------

    def _split(self, x: torch.Tensor, offsets: np.ndarray) -> list[torch.Tensor]:
        return [x[:, int(offsets[j]):int(offsets[j + 1])] for j in range(len(self.agents))]

    def _with_id(self, x: torch.Tensor, i: int) -> torch.Tensor:
        if not self.id_size:
            return x
        ids = torch.zeros(len(x), self.id_size, dtype=x.dtype)
        ids[:, i] = 1.0
        return torch.cat([x, ids], dim=1)

    def critic_input(self, i: int, obs: list[torch.Tensor], actions: list[torch.Tensor]) -> torch.Tensor:
        """Q_i's input: (x, a_1..a_N) when centralised, (o_i, a_i) for the DDPG baseline; agent id when shared."""
        if self.config.centralized_critic:
            x = torch.cat([*obs, *actions], dim=1)
        else:
            x = torch.cat([obs[i], actions[i]], dim=1)
        return self._with_id(x, i)

    def q_values(self, i: int, obs: torch.Tensor, actions: torch.Tensor, target: bool = False) -> torch.Tensor:
        """Q_i (or Q'_i) `[B]` at joint observations `[B, Σ obs]` and joint action features `[B, Σ act]`."""
        critic = self.target_critics[i] if target else self.critics[i]
        return critic(self.critic_input(i, self._split(obs, self.obs_offsets), self._split(actions, self.act_offsets))).squeeze(-1)

    def target_actions(self, next_obs: torch.Tensor) -> list[torch.Tensor]:
        """a'_j = μ'_j(o'_j) for every agent j from its target actor: greedy one-hot (Discrete) or tanh (Box)."""
        out = []
        for j, (agent, o) in enumerate(zip(self.agents, self._split(next_obs, self.obs_offsets))):
            raw = self.target_actors[j](self._with_id(o, j))
            if self.discrete[agent]:
                out.append(F.one_hot(raw.argmax(dim=-1), raw.shape[-1]).to(raw.dtype))
            else:
                out.append(torch.tanh(raw))
        return out

    def td_targets(self, i: int, batch: Transitions) -> torch.Tensor:
        """y_i = r_i + γ (1 − terminated_i) Q'_i(x', a'_1..a'_N), every a'_j from a target actor (A13.263 step 3)."""
        next_obs = torch.from_numpy(np.asarray(batch.next_obs, dtype=np.float32))
        rewards = torch.from_numpy(np.asarray(batch.rewards, dtype=np.float32)[:, i])
        alive = torch.from_numpy(1.0 - np.asarray(batch.terminated, dtype=np.float32)[:, i])
        with torch.no_grad():
            q_next = self.q_values(i, next_obs, torch.cat(self.target_actions(next_obs), dim=1), target=True)
        return rewards + self.config.gamma * alive * q_next

    def _step(self, loss: torch.Tensor, module: nn.Module, optimizer: torch.optim.Optimizer) -> float:
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        limit = self.config.max_grad_norm
        norm = nn.utils.clip_grad_norm_(module.parameters(), math.inf if limit is None else limit)
        optimizer.step()
        return float(norm)

    def _gradient_step(self, i: int, agent: AgentID) -> dict[str, float]:
        config = self.config
        k = 0 if config.shared_parameters else i
        batch = self.replay.sample()
        obs = torch.from_numpy(np.asarray(batch.obs, dtype=np.float32))
        actions = torch.from_numpy(np.asarray(batch.actions, dtype=np.float32))
        # Steps 3-4: the critic.
        y = self.td_targets(i, batch)
        q = self.q_values(i, obs, actions)
        critic_loss = F.mse_loss(q, y)
        critic_norm = self._step(critic_loss, self.critics[k], self.critic_optimizers[k])
        # Step 5: the actor, through agent i's own current action; the others' replayed actions are constants.
        obs_parts = self._split(obs, self.obs_offsets)
        act_parts = [a.detach() for a in self._split(actions, self.act_offsets)]
        raw = self.actors[i](self._with_id(obs_parts[i], i))
        if self.discrete[agent]:
            act_parts[i] = gumbel_softmax_straight_through(raw, config.gumbel_temperature, self.generator)
        else:
            act_parts[i] = torch.tanh(raw)
        q_actor = self.critics[i](self.critic_input(i, obs_parts, act_parts)).squeeze(-1)
        actor_loss = -q_actor.mean() + config.policy_regularizer * raw.pow(2).mean()
        actor_norm = self._step(actor_loss, self.actors[k], self.actor_optimizers[k])
        return {
            f"{agent}/losses/critic": float(critic_loss.detach()),
            f"{agent}/losses/actor": float(actor_loss.detach()),
            f"{agent}/charts/q_mean": float(q.detach().mean()),
            f"{agent}/charts/critic_grad_norm": critic_norm,
            f"{agent}/charts/actor_grad_norm": actor_norm,
        }

    def _modules(self) -> dict[str, nn.Module]:
        names = ["shared"] if self.config.shared_parameters else self.agents
        modules: dict[str, nn.Module] = {}
        for k, name in enumerate(names):
            modules[f"actor/{name}"] = self.actors[k]
            modules[f"critic/{name}"] = self.critics[k]
            modules[f"target_actor/{name}"] = self.target_actors[k]
            modules[f"target_critic/{name}"] = self.target_critics[k]
        return modules

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        names = ["shared"] if self.config.shared_parameters else self.agents
        out: dict[str, torch.optim.Optimizer] = {}
        for k, name in enumerate(names):
            out[f"actor/{name}"] = self.actor_optimizers[k]
            out[f"critic/{name}"] = self.critic_optimizers[k]
        return out
