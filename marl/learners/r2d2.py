"""R2D2, recurrent replay DQN (A13.257; Kapturowski et al. 2019), for one agent with a Discrete action space.

A13.257's notation: L the stored sequence length, B the burn-in, T = L − B the training window.
One `R2D2` learner (a `marl.core.Learner`) per agent; `marl train` builds one per trained agent,
so independent learners on partially observed marl games use it as they use DQN. A shared
learner (``parameter_sharing``) works with or without agent ids: `marl.collector.VectorCollector`
appends the ids itself and keeps each agent's memory.

  1. Q(o≤t, ·; θ) is a recurrent network (`RecurrentQNetwork`): a ReLU MLP encoder of o_t, a
     recurrent core h_t = f_θ(enc(o_t), h_{t−1}) and a linear head on h_t, or dueling value and
     advantage heads (A13.152). The core is an LSTM by default, the paper's (and A13.257's
     "typically an LSTM"): its gated cell state c_t holds information over long spans, and the
     stored state is the pair (h, c). ``core: gru`` is the cheaper GRU (one state vector; the
     core of QMIX's agents and of popgym's baselines). The target network θ⁻ starts equal to θ.
  2. Acting (`R2D2Policy`, a `marl.core.RecurrentPolicy`) is ε-greedy over the legal actions of
     Q(o≤t, ·; θ): the collector carries each (episode, agent)'s state h_{t−1} between moves and
     starts every episode from zeros. ε decays linearly over env steps, as DQN's.
  3. `observe` cuts each stream's steps into sequences of L steps starting every L/2 steps
     (overlapping by L/2, never crossing an episode boundary: padded and masked at the end) and
     stores each with the recurrent state at its first step, the "stored state" strategy
     (`marl.sequence_replay`). That state is the acting network's: `observe` steps the network
     of the latest exploring snapshot (`policy(explore=True)`) over each stream's observations in
     time order, from zeros at each episode's start, which reproduces the states acting had as
     long as each batch is observed before the next exploring snapshot is taken (the order of
     `marl.train`'s collect → observe → update; turn-based games hand a move over once the agent
     moves again, so a move observed after a new snapshot gets that snapshot's state).
  4. A minibatch of sequences is drawn ∝ p^α (A13.154; `marl.buffers.PrioritizedReplayBuffer`: sum-tree,
     stratified draws, importance weights w = (N P(i))^−β over the largest weight), each
     sequence's priority p = η max_t |δ_t| + (1 − η) mean_t |δ_t| over its trained steps;
     new sequences enter at the largest priority seen. ``prioritized: false`` samples uniformly.
  5. Both networks unroll from the stored state over the sequence's L + 1 observation slots. The
     online network's first B steps are burn-in: unrolled with no gradient, they only refresh
     the state (``burn_in_at_episode_start: false`` skips it for sequences that start an
     episode, whose stored zero state is exact). On the T steps after it (real ones only: the
     padding is masked) the loss is the mean squared (or Huber) error against the n-step (A13.155)
     double-Q (A13.151) target with the invertible value rescaling h(x) = sign(x)(sqrt(|x| + 1) − 1) + εx:
         y_t = h( Σ_{k<j} γ^k r_{t+k} + γ^j (1 − terminated) h⁻¹(Q(o≤t+j, a*; θ⁻)) ),
         a* = argmax_{a legal at t+j} Q(o≤t+j, a; θ),
     j = min(n, the steps left in the sequence's episode part). A terminated last step ends the
     return; a truncated or cut one bootstraps from its next observation (the slot after it); a
     slot with no legal action bootstraps 0. ``value_rescaling: false`` drops h and h⁻¹.
     Per sequence the step losses are averaged, then weighted by w and averaged over the batch;
     θ takes one Adam step with the gradient norm clipped.
  6. Every ``target_update_interval`` gradient steps θ⁻ ← τθ + (1 − τ)θ⁻ (A13.148; τ = 1: a hard copy).

Timing is DQN's (`marl.learners.dqn`): ε, ``learning_starts`` and ``train_frequency`` count env
steps (observed one-step transitions), ``target_update_interval`` gradient steps; rounds run
once the replay holds a sequence (minibatches are drawn with replacement). R2D2's per-actor ε
ladder and its previous-action / reward inputs are not used: the policy protocol sees
observations only. ``buffer_size`` and ``batch_size`` count sequences. The state dict holds the
replay and the sequences still being written, as DQN's holds its replay.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from marl.buffers import EPISODE_ID, PrioritizedReplayBuffer, ReplayBuffer, index_transitions, stream_ids
from marl.core import Transitions
from marl.errors import ConfigError
from marl.learners.discrete_value import DiscreteValueLearner
from marl.learners.dqn import dueling_q, epsilon_greedy_probabilities
from marl.learners.off_policy import (
    AT_LEAST_ONE, LEFT_OPEN_UNIT, NON_NEGATIVE, POSITIVE, UNIT_INTERVAL, build_mlp, torch_generator,
)
from marl.networks import encode_obs, stack_states
from marl.play import NeedsEpisodes
from marl.schema import validate
from marl.sequence_replay import MASK, START, STATE, SequenceWriter, sequence_priorities, sequence_slots, stream_waves

__all__ = [
    "R2D2", "R2D2Config", "R2D2Policy", "RecurrentQNetwork", "inverse_value_rescale", "n_step_targets", "value_rescale",
]

CORES = ("lstm", "gru")


# --- configuration -----------------------------------------------------------------------------


@dataclass
class R2D2Config:
    """Hyperparameters of R2D2 (defaults: the paper's, scaled to one CPU actor)."""

    hidden_sizes: tuple[int, ...] = field(default=(64,), metadata=AT_LEAST_ONE)  # ReLU encoder; () feeds o_t to the core
    core: str = field(default="lstm", metadata={"choices": CORES})  # the recurrent core f_θ
    recurrent_size: int = field(default=64, metadata=AT_LEAST_ONE)  # width of h (and of c for the LSTM)
    dueling: bool = True  # dueling value / advantage heads (A13.152), as in R2D2
    learning_rate: float = field(default=1e-4, metadata=POSITIVE)  # Adam step size
    adam_eps: float = field(default=1e-3, metadata=POSITIVE)  # Adam's ε (R2D2: 1e-3)
    gamma: float = field(default=0.997, metadata=UNIT_INTERVAL)  # discount γ
    buffer_size: int = field(default=10_000, metadata=AT_LEAST_ONE)  # replay capacity, in sequences
    batch_size: int = field(default=32, metadata=AT_LEAST_ONE)  # sequences per gradient step
    sequence_length: int = field(default=80, metadata=AT_LEAST_ONE)  # L: even; sequences start every L/2 steps
    burn_in: int = field(default=40, metadata=NON_NEGATIVE)  # B <= L/2: steps unrolled without loss or gradient
    burn_in_at_episode_start: bool = True  # burn in sequences that start an episode too (R2D2); false trains all their steps
    n_step: int = field(default=5, metadata=AT_LEAST_ONE)  # rewards summed before bootstrapping
    learning_starts: int = field(default=1_000, metadata=NON_NEGATIVE)  # env steps before the first gradient step
    train_frequency: int = field(default=4, metadata=AT_LEAST_ONE)  # env steps between training rounds
    gradient_steps: int = field(default=1, metadata=AT_LEAST_ONE)  # gradient steps per training round
    target_update_interval: int = field(default=2_500, metadata=AT_LEAST_ONE)  # gradient steps between target updates
    tau: float = field(default=1.0, metadata=LEFT_OPEN_UNIT)  # θ⁻ ← τθ + (1 − τ)θ⁻: 1 = hard copy
    loss: str = field(default="mse", metadata={"choices": ("mse", "huber")})  # on the TD error; Huber with δ = 1
    max_grad_norm: float | None = field(default=40.0, metadata=POSITIVE)  # clip the global gradient norm; None = no clipping
    epsilon_start: float = field(default=1.0, metadata=UNIT_INTERVAL)  # ε at env step 0
    epsilon_end: float = field(default=0.01, metadata=UNIT_INTERVAL)  # ε after the decay
    epsilon_decay_steps: int = field(default=10_000, metadata=NON_NEGATIVE)  # env steps of the linear decay
    value_rescaling: bool = True  # targets through h and h⁻¹ (step 5)
    rescaling_epsilon: float = field(default=1e-3, metadata=POSITIVE)  # ε of h(x)
    prioritized: bool = True  # sequence priorities (step 4); false: uniform sequences
    prioritized_alpha: float = field(default=0.9, metadata=UNIT_INTERVAL)  # priority exponent α (R2D2: 0.9)
    prioritized_beta: float = field(default=0.6, metadata=UNIT_INTERVAL)  # importance-weight exponent β (R2D2: 0.6, fixed)
    priority_eta: float = field(default=0.9, metadata=UNIT_INTERVAL)  # η of the max / mean mix
    prioritized_epsilon: float = field(default=1e-6, metadata=POSITIVE)  # ε in p + ε

    def __post_init__(self) -> None:
        """Check every field against its bounds and the sequence shape (errors name ``r2d2.<field>``)."""
        validate(self, "r2d2")
        if self.sequence_length < 2 or self.sequence_length % 2:
            raise ConfigError(f"r2d2.sequence_length: must be even and at least 2 (sequences overlap by half), "
                              f"got {self.sequence_length}")
        if self.burn_in > self.sequence_length // 2:
            raise ConfigError(f"r2d2.burn_in: at most sequence_length / 2 = {self.sequence_length // 2} (so every step "
                              f"is trained by some sequence), got {self.burn_in}")


# Fields that fix the shapes of what a state dict holds: a checkpoint must agree on them.
_STATE_SHAPING_FIELDS = ("hidden_sizes", "core", "recurrent_size", "dueling", "buffer_size", "prioritized",
                         "prioritized_alpha", "sequence_length")


# --- value rescaling and targets ---------------------------------------------------------------


def value_rescale(x: torch.Tensor, epsilon: float) -> torch.Tensor:
    """h(x) = sign(x)(sqrt(|x| + 1) − 1) + εx (Pohlen et al. 2018): squashes large returns, invertible."""
    return torch.sign(x) * (torch.sqrt(x.abs() + 1.0) - 1.0) + epsilon * x


def inverse_value_rescale(x: torch.Tensor, epsilon: float) -> torch.Tensor:
    """h⁻¹(x) = sign(x)(((sqrt(1 + 4ε(|x| + 1 + ε)) − 1) / (2ε))² − 1), the root of h(y) = x."""
    root = (torch.sqrt(1.0 + 4.0 * epsilon * (x.abs() + 1.0 + epsilon)) - 1.0) / (2.0 * epsilon)
    return torch.sign(x) * (root.pow(2) - 1.0)


def n_step_targets(
    rewards: torch.Tensor, terminated: torch.Tensor, mask: torch.Tensor, q_select: torch.Tensor, q_eval: torch.Tensor,
    legal: torch.Tensor, gamma: float, n: int, rescaling_epsilon: float | None,
) -> torch.Tensor:
    """The n-step double-Q targets y_t `[B, L]` of step 5 over stored sequences.

    `rewards`, `terminated` and `mask` (bool, real steps: a prefix) are `[B, L]`; `q_select`
    (online: picks a*), `q_eval` (target: values a*) and `legal` (bool) are `[B, L+1, A]` over
    the observation slots. `rescaling_epsilon` None: no value rescaling. Entries on padding are
    finite and meaningless.
    """
    batch, length = rewards.shape
    steps = torch.arange(length)
    real = mask.sum(dim=1, keepdim=True)
    j = (real - steps[None]).clamp(min=1, max=n)  # rewards summed: up to n, never past the episode part
    padded = torch.cat([torch.where(mask, rewards, torch.zeros_like(rewards)), rewards.new_zeros(batch, n)], dim=1)
    ret = torch.zeros_like(rewards)
    for k in range(n):
        ret = ret + (gamma**k) * padded[:, k : k + length] * (k < j)
    slot = (steps[None] + j).clamp(max=length)  # the bootstrap slot t + j
    index = slot[..., None].expand(batch, length, q_select.shape[-1])
    legal_next = legal.gather(1, index)
    best = torch.where(legal_next, q_select.gather(1, index), torch.full(index.shape, -math.inf, dtype=q_select.dtype))
    a_star = best.argmax(dim=2, keepdim=True)
    value = q_eval.gather(1, index).gather(2, a_star).squeeze(2)
    value = torch.where(legal_next.any(dim=2), value, torch.zeros_like(value))  # no legal action: nothing continues
    if rescaling_epsilon is not None:
        value = inverse_value_rescale(value, rescaling_epsilon)
    ended = terminated.gather(1, slot - 1)  # the window's last step: terminated only at the episode's end
    y = ret + torch.pow(torch.full_like(ret, gamma), j.to(ret.dtype)) * torch.where(ended, torch.zeros_like(value), value)
    return y if rescaling_epsilon is None else value_rescale(y, rescaling_epsilon)


# --- the network and the policy ----------------------------------------------------------------


class RecurrentQNetwork(nn.Module):
    """Q(o≤t, ·) of step 1: ReLU MLP encoder, an LSTM or GRU core, a linear or dueling head."""

    def __init__(
        self, obs_dim: int, num_actions: int, hidden_sizes: tuple[int, ...], core: str, recurrent_size: int, *,
        dueling: bool, generator: torch.Generator,
    ) -> None:
        """Layers initialised from `generator` (torch's default U(±1/sqrt(fan_in)) schemes) in order encoder, core, heads."""
        super().__init__()
        if hidden_sizes:
            self.encoder: nn.Module = nn.Sequential(
                *build_mlp(obs_dim, hidden_sizes[-1], hidden_sizes[:-1], generator), nn.ReLU())
        else:
            self.encoder = nn.Identity()
        width = hidden_sizes[-1] if hidden_sizes else obs_dim
        self.lstm = core == "lstm"
        self.recurrent_size = int(recurrent_size)
        with torch.random.fork_rng(devices=[]):  # the module's own init would draw from torch's global generator
            self.core = (nn.LSTM if self.lstm else nn.GRU)(width, self.recurrent_size, batch_first=True)
        bound = 1.0 / math.sqrt(self.recurrent_size)
        with torch.no_grad():
            for parameter in self.core.parameters():
                parameter.uniform_(-bound, bound, generator=generator)
        self.value = build_mlp(self.recurrent_size, 1, (), generator) if dueling else None
        self.head = build_mlp(self.recurrent_size, num_actions, (), generator)  # Q, or A when dueling
        self.num_actions = int(num_actions)

    @property
    def state_size(self) -> int:
        """Floats in a recurrent state: (h, c) for the LSTM, h for the GRU."""
        return 2 * self.recurrent_size if self.lstm else self.recurrent_size

    def unroll(self, obs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(Q `[B, T, A]` after each step, the state after the last step `[B, S]`) over `obs` `[B, T, D]` from `state` `[B, S]`."""
        x = self.encoder(obs)
        size = self.recurrent_size
        if self.lstm:
            h0 = state[:, :size].unsqueeze(0).contiguous()
            c0 = state[:, size:].unsqueeze(0).contiguous()
            out, (h, c) = self.core(x, (h0, c0))
            final = torch.cat([h[0], c[0]], dim=1)
        else:
            out, h = self.core(x, state.unsqueeze(0).contiguous())
            final = h[0]
        advantages = self.head(out)
        q = advantages if self.value is None else dueling_q(self.value(out), advantages)
        return q, final


def _legal(legal_mask: np.ndarray | None, batch: int, num_actions: int) -> np.ndarray:
    if legal_mask is None:
        return np.ones((batch, num_actions), dtype=bool)
    legal = np.asarray(legal_mask).reshape(batch, -1).astype(bool)
    if legal.shape[1] != num_actions:
        raise ConfigError(f"r2d2: action mask has {legal.shape[1]} entries, the Q-network {num_actions} actions")
    return legal


class R2D2Policy(NeedsEpisodes):
    """ε-greedy (ε = 0: greedy) over a frozen recurrent Q-network; a `marl.core.RecurrentPolicy` (state: h, or (h, c))."""

    needs_episodes = "its per-episode memory"

    def __init__(self, net: RecurrentQNetwork, epsilon: float, observation_space: Any, action_start: int) -> None:
        """Wrap a frozen copy of the network (never trained; the learner steps it in `observe` too)."""
        self.net = net
        self.epsilon = float(epsilon)
        self.observation_space = observation_space
        self.action_start = int(action_start)
        self.num_actions = net.num_actions

    def q_values_recurrent(self, obs: np.ndarray, states: list[Any]) -> tuple[np.ndarray, np.ndarray]:
        """(Q `[B, A]` float64, next states `[B, S]` float32) of one step from `states` (None: an episode's start)."""
        stacked = stack_states(states, len(obs), self.net.state_size, "r2d2")
        x = torch.from_numpy(encode_obs(np.asarray(obs), self.observation_space))[:, None]
        with torch.no_grad():
            q, state = self.net.unroll(x, torch.from_numpy(stacked))
        return q[:, 0].numpy().astype(np.float64), state.numpy()

    def act_recurrent(self, obs: np.ndarray, legal_mask: np.ndarray | None, states: list[Any], *,
                      rng: np.random.Generator) -> tuple[np.ndarray, list[Any]]:
        """One legal action per row, drawn with `rng` from the ε-greedy probabilities (no draw at ε = 0), and each row's next state."""
        q, next_states = self.q_values_recurrent(obs, states)
        probs = epsilon_greedy_probabilities(q, _legal(legal_mask, len(q), self.num_actions), self.epsilon)
        if self.epsilon == 0.0:
            choice = probs.argmax(axis=1)
        else:
            cumulative = probs.cumsum(axis=1)
            draws = rng.random((len(probs), 1)) * cumulative[:, -1:]
            choice = (draws < cumulative).argmax(axis=1)
        return choice.astype(np.int64) + self.action_start, list(next_states)


# --- the learner -------------------------------------------------------------------------------


class R2D2(DiscreteValueLearner):
    """Recurrent replay DQN (module docstring); a `marl.core.Learner` for a Discrete action space."""

    algorithm = "r2d2"
    _state_shaping_fields = _STATE_SHAPING_FIELDS

    def __init__(self, config: R2D2Config, observation_space: spaces.Space, action_space: spaces.Space, seed: int) -> None:
        """Networks, optimiser, sequence replay and generators for one agent (the uniform learner constructor)."""
        self._init_spaces(config, R2D2Config, observation_space, action_space, seed)

        init_seq, replay_seq = np.random.SeedSequence([self.seed]).spawn(2)
        self._rng = np.random.default_rng(replay_seq)  # replay sampling
        # Step 1: online network θ and target network θ⁻ = θ.
        self.online = RecurrentQNetwork(
            self.obs_dim, self.num_actions, config.hidden_sizes, config.core, config.recurrent_size,
            dueling=config.dueling, generator=torch_generator(init_seq),
        )
        self.target = copy.deepcopy(self.online).requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=config.learning_rate, eps=config.adam_eps, fused=True)
        self._acting = self._snapshot()  # the network of the latest exploring snapshot (step 3)

        self.buffer: ReplayBuffer = (
            PrioritizedReplayBuffer(config.buffer_size, config.prioritized_alpha, config.prioritized_epsilon)
            if config.prioritized else ReplayBuffer(config.buffer_size)
        )
        self.writer = SequenceWriter(config.sequence_length, self.online.state_size, config.burn_in,
                                     config.burn_in_at_episode_start)
        self.num_env_steps = 0
        self.num_gradient_steps = 0
        self.num_target_updates = 0
        self._trained_until = 0  # env step up to which training rounds have been accounted for

    def _snapshot(self) -> RecurrentQNetwork:
        return copy.deepcopy(self.online).requires_grad_(False)

    # --- Learner protocol --------------------------------------------------------------------

    def policy(self, explore: bool = True) -> R2D2Policy:
        """A frozen snapshot: ε-greedy with the current ε if `explore` (its network then steps `observe`), else greedy."""
        net = self._snapshot()
        if explore:
            self._acting = net
        return R2D2Policy(net, self.epsilon if explore else 0.0, self.observation_space, self.action_start)

    def observe(self, transitions: Transitions) -> None:
        """Count the env steps and write the batch into sequences with their stored states (step 3)."""
        n = self._count_steps(transitions)
        if n == 0:
            return
        steps = self._stored_rows(transitions)
        streams = stream_ids(transitions)
        episodes = transitions.info.get(EPISODE_ID)
        episodes = None if episodes is None else np.asarray(episodes, dtype=np.int64)
        for rows in stream_waves(streams):
            states_in = self.writer.begin(streams[rows], None if episodes is None else episodes[rows])
            with torch.no_grad():
                _, states_out = self._acting.unroll(torch.from_numpy(steps.obs[rows][:, None]), torch.from_numpy(states_in))
            self.writer.append(streams[rows], index_transitions(steps, rows), states_in, states_out.numpy())
        sequences = self.writer.take()
        if sequences is not None:
            self.buffer.add(sequences)

    def update(self) -> dict[str, float]:
        """The training rounds due since the last call (steps 4-6 each gradient step); ``{}`` if none was due."""
        steps = self._due_gradient_steps()
        if steps == 0 or len(self.buffer) == 0:
            return {}
        metrics = self._round_metrics([self._gradient_step() for _ in range(steps)])
        metrics["charts/replay_sequences"] = float(len(self.buffer))
        return metrics

    # --- the update --------------------------------------------------------------------------

    def _gradient_step(self) -> dict[str, float]:
        """Steps 4-6: sample sequences, one Adam step on the masked loss, new priorities, maybe a target update."""
        c = self.config
        batch, weights = self._sample_minibatch(c.prioritized_beta)
        loss, abs_td, trained, q_taken = self.sequence_loss(batch, weights)
        grad_norm = self._clip_and_step(self.optimizer, self.online, loss)
        self.num_gradient_steps += 1
        if isinstance(self.buffer, PrioritizedReplayBuffer):
            self.buffer.update_priorities(batch.info["indices"], sequence_priorities(abs_td, trained, c.priority_eta))
        if self.num_gradient_steps % c.target_update_interval == 0:
            self._update_target()
        count = max(int(trained.sum()), 1)
        return {
            "losses/td": float(loss.detach()),
            "losses/td_error": float(abs_td.sum() / count),
            "charts/q_mean": float(q_taken[trained].mean()) if trained.any() else 0.0,
            "charts/grad_norm": float(grad_norm),
        }

    def burn_in_rows(self, batch: Transitions) -> np.ndarray:
        """bool `[B]`: the stored sequences that get the burn-in (all, or those not starting an episode)."""
        starts = np.asarray(batch.info[START])
        return np.ones(len(starts), dtype=bool) if self.config.burn_in_at_episode_start else starts > 0

    def unroll_online(self, obs: torch.Tensor, state: torch.Tensor, burn: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(Q `[B, T, A]` of θ over slots `obs` from the stored `state`, the state after the burn-in `[B, S]`).

        Rows `burn` (bool `[B]`) get no gradient through their first B steps: the state they
        leave is detached (and without any other row, those steps run without autograd).
        """
        b = self.config.burn_in
        if b == 0:
            q, _ = self.online.unroll(obs, state)
            return q, state
        with torch.set_grad_enabled(torch.is_grad_enabled() and not bool(burn.all())):
            q_burn, after = self.online.unroll(obs[:, :b], state)
        after = torch.where(burn[:, None], after.detach(), after)
        q_rest, _ = self.online.unroll(obs[:, b:], after)
        return torch.cat([q_burn, q_rest], dim=1), after

    def sequence_loss(
        self, batch: Transitions, weights: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, np.ndarray, np.ndarray, np.ndarray]:
        """Step 5 on stored sequences: (loss, |δ| `[B, L]`, trained-step mask `[B, L]`, Q(o≤t, a_t) `[B, L]`).

        |δ| and Q are zero off the trained steps (burn-in and padding), which add nothing to the loss.
        """
        c = self.config
        slots, legal = sequence_slots(batch)
        obs = torch.from_numpy(np.ascontiguousarray(slots, dtype=np.float32))
        legal_t = torch.from_numpy(legal.astype(bool))
        state = torch.from_numpy(np.asarray(batch.info[STATE], dtype=np.float32))
        mask = torch.from_numpy(np.asarray(batch.info[MASK]).astype(bool))
        burn = torch.from_numpy(self.burn_in_rows(batch))
        length = mask.shape[1]
        q_online, _ = self.unroll_online(obs, state, burn)
        with torch.no_grad():
            q_target, _ = self.target.unroll(obs, state)
            targets = n_step_targets(
                torch.as_tensor(batch.rewards, dtype=torch.float32), torch.as_tensor(batch.terminated).bool(), mask,
                q_online.detach(), q_target, legal_t, c.gamma, c.n_step,
                c.rescaling_epsilon if c.value_rescaling else None,
            )
        first = burn.long() * c.burn_in
        trained = mask & (torch.arange(length)[None] >= first[:, None])
        actions = torch.as_tensor(batch.actions, dtype=torch.int64)
        q = q_online[:, :length].gather(2, actions[..., None]).squeeze(2)
        if c.loss == "huber":
            losses = F.huber_loss(q, targets, reduction="none", delta=1.0)
        else:
            losses = (targets - q).pow(2)
        losses = torch.where(trained, losses, torch.zeros_like(losses))
        per_sequence = losses.sum(dim=1) / trained.sum(dim=1).clamp(min=1)
        if weights is None:
            weights = torch.ones(len(per_sequence))
        loss = (weights * per_sequence).mean()
        zero = torch.zeros_like(q)
        abs_td = torch.where(trained, (targets - q.detach()).abs(), zero)
        return loss, abs_td.numpy().astype(np.float64), trained.numpy(), torch.where(trained, q.detach(), zero).numpy()

    # --- state -------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Config, online / target / acting networks, Adam state, replay, the sequences in writing, generator, counters."""
        def weights(net: nn.Module) -> dict[str, torch.Tensor]:
            return {k: v.clone() for k, v in net.state_dict().items()}

        return {
            "algorithm": self.algorithm,
            "config": asdict(self.config),
            "online": weights(self.online),
            "target": weights(self.target),
            "acting": weights(self._acting),
            "optimizer": copy.deepcopy(self.optimizer.state_dict()),
            "buffer": self.buffer.state_dict(),
            "writer": self.writer.state_dict(),
            "rng": copy.deepcopy(self._rng.bit_generator.state),
            **self._counter_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`; the fields that shape the state (networks, replay, sequences) must match this config."""
        with self._restoring(state):
            self.online.load_state_dict(state["online"])
            self.target.load_state_dict(state["target"])
            acting = self._snapshot()
            acting.load_state_dict(state["acting"])
            self._acting = acting
            self.optimizer.load_state_dict(copy.deepcopy(state["optimizer"]))
            self.buffer.load_state_dict(state["buffer"])
            self.writer.load_state_dict(state["writer"])
            self._rng.bit_generator.state = state["rng"]
            self._load_counters(state)
        self._resume_optimizer_settings()
