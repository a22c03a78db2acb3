"""Recurrent PPO: PPO (A13.179) over a GRU or LSTM actor-critic, the recurrent policy gradient of A13.256.

In a POMDP (A13.254) the observation o_t does not fix the state; A13.256's policy π_θ(a_t | o≤t)
conditions on the history through a recurrent state h_t = f_θ(o_t, h_{t−1}), which stands in for
the belief (A13.255) without a model, and is trained by backpropagation through time over
truncated sequences; the state is carried across updates, not reset. The steps of one iteration,
as `marl.learners.ppo` numbers them:

1. Collect. The policy (`RecurrentActorCriticPolicy`, a `marl.core.RecurrentPolicy`) samples
   a ~ π(· | o≤t) and carries h_t; `marl.collector.VectorCollector` hands every (episode, agent)
   its state from the previous move and None at an episode's first move (zeros), so memory
   restarts with each episode. `observe` stores each transition with its *stored states*: the
   recurrent state before the step and after it. They are recomputed by stepping the network of
   the latest exploring snapshot over each (env copy, agent) stream in time order from the state
   the stream carried (zeros when an episode begins), which reproduces acting's states exactly
   as long as a batch is observed before the next exploring snapshot is taken (`marl.train`'s
   collect → observe → update; R2D2 does the same, `marl.learners.r2d2` step 3).
2-3. log π_old(a_t | o≤t), V_old(o≤t) and V_old(o≤t+1) come from one step of the pre-update
   network from each row's stored states (before the step for s, after it for s′), so the
   TD errors and GAE (A13.172) are PPO's, along each stream.
4-5. Targets and the dataset as in PPO.
6. The rollout is cut into sequences: each stream's rows in time order, split at episode
   boundaries and every ``sequence_length`` (L) steps, the short ones padded and masked. Each
   minibatch holds ``minibatch_size`` sequences; each is unrolled with gradients from the stored
   state at its first step (truncated backpropagation through time over at most L steps), and
   the clipped surrogate, clipped value loss and entropy bonus are PPO's (`ppo_epochs`) over the
   real (unpadded) steps.

The network (`RecurrentActorCritic`): an MLP encoder of o_t (the kit's ``hidden_sizes`` and
``activation``, optionally after a `ConvTorso`), a ``core`` (LSTM, state (h, c); or GRU, state h)
of width ``recurrent_size``, and linear heads for the policy and the value. With
``shared_network`` the actor and critic share encoder and core; otherwise each has its own (the
stored state then holds both paths', actor first). Discrete actions are masked categoricals, Box
actions diagonal Gaussians with a learned log-std, as in the kit.

Recurrent A2C (A13.174 with these networks) is this learner with ``num_epochs: 1``,
``minibatch_size`` at least the rollout's number of sequences (``rollout_steps`` always is),
``clip_value_loss: false`` and ``normalize_advantages: false``: at the first and only step the
ratio is 1, so the clipped surrogate's gradient is A2C's policy gradient Â ∇ log π.

Several agents: one learner per agent (``marl train``'s default), or one learner shared by a group
(``parameter_sharing``; `marl.collector.VectorCollector` appends each agent's id when asked and
keeps each agent's memory apart, as the learner's streams do). In a league, the RL best-response
oracle (`league.rl_oracle`) plays the policy with its memory, and `games.extensive.tabularize`
turns it into a member table by stepping it along the game tree (`action_probabilities_recurrent`).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from marl.buffers import EPISODE_ID, stream_ids
from marl.core import Transitions
from marl.errors import CheckpointError
from marl.learners.actor_critic import (
    ACTIVATIONS, ActorCriticPolicy, ConvTorso, DiagonalGaussian, Estimates, action_distribution,
)
from marl.learners.ppo import PPO, Evaluate, PPOConfig
from marl.networks import MaskedCategorical, encode_obs, mlp, stack_states
from marl.play import NeedsEpisodes
from marl.sequence_replay import stream_waves

__all__ = ["RecurrentActorCritic", "RecurrentActorCriticPolicy", "RecurrentPPO", "RecurrentPPOConfig"]

CORES = ("lstm", "gru")
STATE_IN = "recurrent_state"  # info key: the stored state before a row's step
STATE_OUT = "next_recurrent_state"  # info key: the stored state after it


@dataclass
class RecurrentPPOConfig(PPOConfig):
    """PPO's fields (`PPOConfig`) plus the recurrent core and the sequences of truncated BPTT."""

    section = "recurrent_ppo"

    minibatch_size: int = field(default=8, metadata={"min": 1})  # sequences per minibatch (not rows)
    core: str = field(default="lstm", metadata={"choices": CORES})  # the recurrent core
    recurrent_size: int = field(default=64, metadata={"min": 1})  # width of h (and of the LSTM's c)
    sequence_length: int = field(default=32, metadata={"min": 1})  # L: the longest sequence BPTT runs over


# --- the network and the policy ------------------------------------------------------------------


class RecurrentActorCritic(nn.Module):
    """Encoder, recurrent core and heads (module docstring): π(a | o≤t) and V(o≤t) from stored states."""

    def __init__(self, obs_dim: int, action_space: spaces.Space, config: RecurrentPPOConfig) -> None:
        """Layers for flat observations of `obs_dim` and a Discrete or Box `action_space` (init from torch's generator)."""
        super().__init__()
        self.discrete = isinstance(action_space, spaces.Discrete)
        self.action_dim = int(action_space.n) if self.discrete else int(np.prod(action_space.shape))
        self.activation = config.activation
        self.shared = bool(config.shared_network)
        self.convolutional = bool(config.conv_channels)
        self.lstm = config.core == "lstm"
        self.recurrent_size = int(config.recurrent_size)
        act = ACTIVATIONS[config.activation]

        def encoder() -> tuple[nn.Module, int]:
            front: list[nn.Module] = []
            width = obs_dim
            if self.convolutional:
                torso = ConvTorso(obs_dim, config.conv_input_shape, config.conv_channels, config.activation)  # type: ignore[arg-type]
                front, width = [torso], torso.out_dim
            if config.hidden_sizes:
                front.append(mlp([width, *config.hidden_sizes], act, output_activation=act))
                width = config.hidden_sizes[-1]
            return (nn.Sequential(*front) if front else nn.Identity()), width

        paths = 1 if self.shared else 2
        built = [encoder() for _ in range(paths)]
        self.encoders = nn.ModuleList([module for module, _ in built])
        core = nn.LSTM if self.lstm else nn.GRU
        self.cores = nn.ModuleList([core(width, self.recurrent_size, batch_first=True) for _, width in built])
        self.actor = mlp([self.recurrent_size, self.action_dim], output_gain=0.01)
        self.critic = mlp([self.recurrent_size, 1], output_gain=1.0)
        if not self.discrete:
            self.log_std = nn.Parameter(torch.full((self.action_dim,), float(config.initial_log_std)))
        self.path_size = (2 if self.lstm else 1) * self.recurrent_size

    @property
    def state_size(self) -> int:
        """Floats in a stored state: per path (h, c) for the LSTM, h for the GRU."""
        return len(self.cores) * self.path_size

    def unroll(self, obs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(actor outputs `[B, T, A]`, V `[B, T]`, the state after the last step `[B, S]`) over `obs` `[B, T, D]` from `state`."""
        batch, steps = obs.shape[:2]
        outputs, finals = [], []
        for encoder, core, start in zip(self.encoders, self.cores, range(0, self.state_size, self.path_size)):
            x = encoder(obs.reshape(batch * steps, -1)).reshape(batch, steps, -1)
            piece = state[:, start : start + self.path_size]
            size = self.recurrent_size
            if self.lstm:
                out, (h, c) = core(x, (piece[:, :size][None].contiguous(), piece[:, size:][None].contiguous()))
                finals.append(torch.cat([h[0], c[0]], dim=1))
            else:
                out, h = core(x, piece[None].contiguous())
                finals.append(h[0])
            outputs.append(out)
        return self.actor(outputs[0]), self.critic(outputs[-1]).squeeze(-1), torch.cat(finals, dim=1)

    def distribution(self, outputs: torch.Tensor, mask: torch.Tensor | None) -> MaskedCategorical | DiagonalGaussian:
        """The action distribution at actor outputs `[N, A]` (mask: legal actions, Discrete only)."""
        return action_distribution(outputs, mask, None if self.discrete else self.log_std)


class RecurrentActorCriticPolicy(NeedsEpisodes):
    """A frozen `RecurrentActorCritic` acting from per-(episode, agent) states; a `marl.core.RecurrentPolicy`.

    Exploring it samples; greedy it takes the most likely legal action or the clipped mean — the
    choice of `ActorCriticPolicy`, applied to the recurrent actor's outputs.
    """

    needs_episodes = "its per-episode memory"

    def __init__(self, network: RecurrentActorCritic, observation_space: spaces.Space, action_space: spaces.Space,
                 explore: bool) -> None:
        """Wrap `network`, a frozen copy nobody trains."""
        self.network = network
        self.observation_space = observation_space
        self.explore = bool(explore)
        log_std = None if network.discrete else network.log_std.detach().numpy().copy()
        self._choose = ActorCriticPolicy([], network.activation, observation_space, action_space, log_std, explore)

    def step(self, obs: np.ndarray, states: list[Any]) -> tuple[np.ndarray, np.ndarray]:
        """(actor outputs `[B, A]`, next states `[B, S]` float32) of one step from `states` (None: an episode's start)."""
        stacked = stack_states(states, len(obs), self.network.state_size, "recurrent_ppo")
        x = torch.from_numpy(np.ascontiguousarray(encode_obs(np.asarray(obs), self.observation_space), dtype=np.float32))
        with torch.no_grad():
            outputs, _, state = self.network.unroll(x[:, None], torch.from_numpy(stacked))
        return outputs[:, 0].numpy(), state.numpy()

    def act_recurrent(self, obs: np.ndarray, legal_mask: np.ndarray | None, states: list[Any], *,
                      rng: np.random.Generator) -> tuple[np.ndarray, list[Any]]:
        """One action per row (sampled with `rng` when exploring) and each row's next state."""
        outputs, next_states = self.step(obs, states)
        return self._choose.act_on_outputs(outputs, legal_mask, rng=rng), list(next_states)

    def action_probabilities_recurrent(self, obs: np.ndarray, legal_mask: np.ndarray | None,
                                       states: list[Any]) -> tuple[np.ndarray, list[Any]]:
        """(probabilities `[B, A]` of the actions `act_recurrent` takes, each row's next state); Discrete actions only.

        What `games.extensive.tabularize` walks a game tree with, to turn this policy into a table.
        """
        if not self.network.discrete:
            raise TypeError("action probabilities are defined for Discrete action spaces only")
        outputs, next_states = self.step(obs, states)
        return self._choose.probabilities_of_outputs(np.asarray(outputs, dtype=np.float64), legal_mask), list(next_states)


# --- the learner ---------------------------------------------------------------------------------


class RecurrentPPO(PPO):
    """PPO over a recurrent actor-critic (module docstring); a `marl.core.Learner` for Discrete or Box actions."""

    algorithm = "recurrent_ppo"
    config_class = RecurrentPPOConfig

    def __init__(self, config: RecurrentPPOConfig, observation_space: spaces.Space, action_space: spaces.Space,
                 seed: int) -> None:
        """PPO's learner with the recurrent network; each stream's carried state starts empty."""
        super().__init__(config, observation_space, action_space, seed)
        self._acting = self._snapshot()  # the network of the latest exploring snapshot (step 1)
        self._carry: dict[int, tuple[int | None, np.ndarray]] = {}  # stream -> (episode id, state after its last step)

    def _build_network(self) -> nn.Module:
        return RecurrentActorCritic(self.obs_dim, self.action_space, self.config)

    def _snapshot(self) -> RecurrentActorCritic:
        return copy.deepcopy(self.network).requires_grad_(False)

    def policy(self, explore: bool = True) -> RecurrentActorCriticPolicy:
        """A frozen snapshot: sampling if `explore` (its network then steps `observe`), else the mode / clipped mean."""
        network = self._snapshot()
        if explore:
            self._acting = network
        return RecurrentActorCriticPolicy(network, self.observation_space, self.action_space, explore)

    def observe(self, transitions: Transitions) -> None:
        """Store a batch with each row's stored states before and after its step (step 1)."""
        n = len(transitions)
        if n == 0:
            return
        self.check_transitions(transitions)  # before the network meets the observations
        streams = stream_ids(transitions)
        episodes = transitions.info.get(EPISODE_ID)
        done = np.asarray(transitions.terminated, dtype=bool) | np.asarray(transitions.truncated, dtype=bool)
        obs = self.encode(transitions.obs)
        size = self.network.state_size
        states_in = np.zeros((n, size), dtype=np.float32)
        states_out = np.zeros((n, size), dtype=np.float32)
        for rows in stream_waves(streams):
            for i in rows:
                episode = None if episodes is None else int(episodes[i])
                carried = self._carry.get(int(streams[i]))
                if carried is not None and carried[0] == episode:
                    states_in[i] = carried[1]
            with torch.no_grad():
                _, _, after = self._acting.unroll(obs[rows][:, None], torch.from_numpy(states_in[rows]))
            states_out[rows] = after.numpy()
            for i in rows:
                if done[i]:
                    self._carry.pop(int(streams[i]), None)
                else:
                    self._carry[int(streams[i])] = (None if episodes is None else int(episodes[i]), states_out[i])
        super().observe(dataclasses.replace(transitions, info={**transitions.info, STATE_IN: states_in,
                                                                STATE_OUT: states_out}))

    # --- the update: PPO's `_learn`, with these estimates and sequence minibatches -------------------

    def estimate(self, transitions: Transitions, gae_lambda: float) -> Estimates:
        """Steps 2-3: log π(a|o≤t), V(o≤t) and V(o≤t+1), one step of the current network from the stored states; GAE."""
        states_in = torch.from_numpy(np.asarray(transitions.info[STATE_IN], dtype=np.float32))
        states_out = torch.from_numpy(np.asarray(transitions.info[STATE_OUT], dtype=np.float32))
        with torch.no_grad():
            outputs, values, _ = self.network.unroll(self.encode(transitions.obs)[:, None], states_in)
            _, next_values, _ = self.network.unroll(self.encode(transitions.next_obs)[:, None], states_out)
            dist = self.network.distribution(outputs[:, 0], self.mask_tensor(transitions.legal_mask))
            log_probs = dist.log_prob(self.action_tensor(transitions.actions))
        return self.estimates_from(transitions, log_probs, values[:, 0], next_values[:, 0], gae_lambda)

    def sequences(self, data: Transitions) -> np.ndarray:
        """Row indices `[K, L]` of the rollout's sequences (step 6), −1 on padding; each a stream's consecutive steps."""
        length = self.config.sequence_length
        streams = stream_ids(data).tolist()
        episodes = data.info.get(EPISODE_ID)
        done = np.asarray(data.terminated, dtype=bool) | np.asarray(data.truncated, dtype=bool)
        closed: list[list[int]] = []
        open_: dict[int, list[int]] = {}
        for i, stream in enumerate(streams):
            current = open_.get(stream)
            if current is not None and (len(current) == length or (
                    episodes is not None and int(episodes[current[-1]]) != int(episodes[i]))):
                closed.append(open_.pop(stream))
            open_.setdefault(stream, []).append(i)
            if done[i]:
                closed.append(open_.pop(stream))
        closed.extend(open_.values())
        table = np.full((len(closed), length), -1, dtype=np.int64)
        for k, rows in enumerate(closed):
            table[k, : len(rows)] = rows
        return table

    def minibatch_units(self, data: Transitions) -> tuple[int, Evaluate, Callable[[torch.Tensor], torch.Tensor]]:
        """Sequences as step 6's units: ``evaluate`` unrolls a minibatch of them from their stored states."""
        table = torch.from_numpy(self.sequences(data))
        obs = self.encode(data.obs)
        actions = self.action_tensor(data.actions)
        masks = self.mask_tensor(data.legal_mask)
        starts = torch.from_numpy(np.asarray(data.info[STATE_IN], dtype=np.float32))

        def rows_of(units: torch.Tensor) -> torch.Tensor:
            rows = table.index_select(0, units)
            return rows[rows >= 0]  # row-major: each sequence's real steps in time order

        def evaluate(units: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
            rows = table.index_select(0, units)
            real = rows >= 0
            outputs, values, _ = self.network.unroll(obs[rows.clamp(min=0)], starts.index_select(0, rows[:, 0]))
            taken = rows[real]
            dist = self.network.distribution(outputs[real], None if masks is None else masks.index_select(0, taken))
            return dist.log_prob(actions.index_select(0, taken)), dist.entropy(), values[real]

        return len(table), evaluate, rows_of

    # --- state -----------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """PPO's state plus the acting snapshot and each stream's carried state."""
        state = super().state_dict()
        state["acting"] = self._acting.state_dict()
        state["carry"] = [[stream, episode, carried] for stream, (episode, carried) in self._carry.items()]
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`."""
        super().load_state_dict(state)
        try:
            self._acting.load_state_dict(state["acting"])
            carry = {}
            for stream, episode, carried in state["carry"]:
                carried = np.asarray(carried, dtype=np.float32)
                if carried.shape != (self.network.state_size,):
                    raise ValueError(f"a carried state has shape {carried.shape}, the network {self.network.state_size}")
                carry[int(stream)] = (None if episode is None else int(episode), carried)
            self._carry = carry
        except (KeyError, TypeError, ValueError, RuntimeError) as error:
            first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise CheckpointError(f"{self.algorithm} learner state does not fit this learner: {first}") from None
