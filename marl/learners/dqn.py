"""Deep Q-networks (A13.144) with target networks (A13.148), double DQN (A13.151), dueling heads
(A13.152), noisy nets (A13.153), prioritised replay (A13.154) and n-step returns (A13.155).

One `DQN` learner (a `marl.core.Learner`) for one agent with a Discrete action space; every
option is a field of `DQNConfig` and off by default, so the defaults are the plain DQN of
A13.144. The update follows A13.144's sketch:

  1. the online network Q(·,·; θ) and the target network Q(·,·; θ⁻) start equal (θ⁻ = θ);
  2. acting is ε-greedy in Q(s,·; θ) (`DQNPolicy`); `observe` stores transitions in the
     replay buffer D — through an n-step accumulator when ``n_step > 1`` (A13.155);
  3. a minibatch is sampled from D — uniformly (A13.128) or ∝ p^α with importance weights
     w = (N·P(i))^-β, β annealed to 1 (A13.154);
  4. θ takes one Adam step on the (weighted) Huber or squared TD error against
         y = R + γ^m (1 − terminated) · max_{a' legal} Q(s', a'; θ⁻)
     or, with ``double``, Q(s', argmax_{a' legal} Q(s', a'; θ); θ⁻) (A13.151); R is the
     (m-step) reward and γ^m is the transition's ``info["discount"]`` (γ for one-step data);
     with ``retrace_lambda`` the target is instead the Retrace(λ) return over the m steps
     (A13.142–A13.143, Munos et al. 2016; below);
  5. every ``target_update_interval`` gradient steps θ⁻ ← τ θ + (1 − τ) θ⁻ (A13.148: τ = 1 is
     the hard copy, τ < 1 Polyak averaging).

Retrace targets (``retrace_lambda`` = λ, over the window of ``n_step`` steps): replay keeps each
step of the window (`marl.buffers.NStepAccumulator` with ``window=True``) with μ(a_k|s_k), the
probability the ε-greedy behaviour gave the action taken, and the target is

    y = Q(s_0, a_0; θ⁻) + Σ_{k<m} γ^k (Π_{j=1}^k c_j) δ_k,
    δ_k = r_k + γ E_{a∼π} Q(s_{k+1}, a; θ⁻) − Q(s_k, a_k; θ⁻),   c_j = λ min(1, π(a_j|s_j) / μ(a_j|s_j)),

with π ε'-greedy (``retrace_target_epsilon``) in Q(·; θ⁻), or in Q(·; θ) with ``double``. μ is
read off the online network and the current ε when the step is observed — the policy that acted,
up to the gradient steps since its snapshot was taken (noisy nets have no such probability and
are refused). With c ≡ 1 the sum telescopes to the n-step target above; with λ = 0 it is the
one-step expected-SARSA target under π (Q-learning's for ε' = 0). A greedy π cuts the traces at
the first non-greedy action whatever μ is (Watkins's Q(λ)); ε' > 0 keeps them alive in
proportion to π/μ.

Termination ends the bootstrap; truncation (a time limit) does not: a truncated transition
bootstraps from its next observation. Illegal actions (mask 0) get −inf before every argmax —
when acting, and in the bootstrap max over ``next_legal_mask``; a non-terminal next state with
no legal action has no continuation and bootstraps 0.

Timing, all counted here so a loop can call `update()` after every `observe()`: ε, β and
``learning_starts`` run on env steps (one per observed one-step transition); a training round
of ``gradient_steps`` gradient steps happens at every multiple of ``train_frequency`` env steps
from ``learning_starts`` on (several rounds at once when one observe brings several env steps,
so the ratio of gradient steps to env steps does not depend on how many envs feed the
learner); ``target_update_interval`` counts gradient steps. `update()` returns ``{}`` when no
round was due; rounds that fall due while replay holds fewer than ``batch_size`` transitions
are skipped, not saved up.

Randomness: the seed argument seeds the weight initialisation, the replay sampling (numpy
Generator), the noisy-net noise of gradient steps and, separately, the noise of acting
snapshots (torch Generators), so asking for extra policies never changes what is learned.

Extension points (`marl.learners.distributional` builds C51, QR-DQN, IQN and Rainbow on them,
keeping the replay, n-step, prioritisation, schedules, target updates, masks and state above):
``_make_network`` builds θ (θ⁻ is its copy), ``_q_values`` reads Q(s, ·) off a network,
``_frozen_q`` is the Q-function a policy snapshot acts on, ``_sample_losses`` gives the per-row
losses of step 4 with their new priorities, ``_greedy_next_actions`` and ``_continues`` are the
bootstrap's a* and its "does the return go on past s'" rows; ``_loss_key`` names the logged
loss and ``_state_shaping_fields`` the config fields a checkpoint must agree on.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from marl.buffers import (
    AGENT_INDEX, BEHAVIOUR, DISCOUNT, ENV_INDEX, EPISODE_ID, WINDOW_ACTIONS, WINDOW_BEHAVIOUR, WINDOW_KEYS, WINDOW_NEXT_LEGAL,
    WINDOW_NEXT_OBS, WINDOW_REWARDS, WINDOW_TERMINATED, WINDOW_VALID, NStepAccumulator, PrioritizedReplayBuffer, ReplayBuffer,
)
from marl.core import Transitions
from marl.errors import ConfigError
from marl.learners.discrete_value import DiscreteValueLearner
from marl.learners.off_policy import (
    AT_LEAST_ONE, LEFT_OPEN_UNIT, NON_NEGATIVE, POSITIVE, UNIT_INTERVAL, torch_generator,
)
from marl.networks import encode_obs
from marl.schema import validate

__all__ = [
    "DQN", "DQNConfig", "DQNPolicy", "FrozenQ", "NoisyLinear", "QNetwork", "dueling_q", "epsilon_greedy_probabilities",
    "linear_layer", "mlp_torso", "reset_noise",
]


STREAM_KEYS = (ENV_INDEX, AGENT_INDEX, EPISODE_ID)  # the info entries that say which stream and episode a step belongs to

# --- configuration -----------------------------------------------------------------------------


@dataclass
class DQNConfig:
    """Hyperparameters of DQN and its options (all off by default: plain DQN, A13.144)."""

    hidden_sizes: tuple[int, ...] = field(default=(128, 128), metadata=AT_LEAST_ONE)  # ReLU torso; () is a linear Q
    learning_rate: float = field(default=2.5e-4, metadata=POSITIVE)  # Adam step size
    adam_eps: float = field(default=1e-8, metadata=POSITIVE)  # Adam's ε (Rainbow uses 1.5e-4)
    gamma: float = field(default=0.99, metadata=UNIT_INTERVAL)  # discount γ
    buffer_size: int = field(default=100_000, metadata=AT_LEAST_ONE)  # replay capacity N
    batch_size: int = field(default=64, metadata=AT_LEAST_ONE)  # transitions per gradient step
    learning_starts: int = field(default=1_000, metadata=NON_NEGATIVE)  # env steps before the first gradient step
    train_frequency: int = field(default=4, metadata=AT_LEAST_ONE)  # env steps between training rounds
    gradient_steps: int = field(default=1, metadata=AT_LEAST_ONE)  # gradient steps per training round
    target_update_interval: int = field(default=1_000, metadata=AT_LEAST_ONE)  # gradient steps between target updates (C)
    tau: float = field(default=1.0, metadata=LEFT_OPEN_UNIT)  # θ⁻ ← τθ + (1 − τ)θ⁻: 1 = hard copy, < 1 = Polyak (A13.148)
    loss: str = field(default="huber", metadata={"choices": ("huber", "mse")})  # on the TD error; Huber with δ = 1
    max_grad_norm: float | None = field(default=10.0, metadata=POSITIVE)  # clip the global gradient norm; None = no clipping
    epsilon_start: float = field(default=1.0, metadata=UNIT_INTERVAL)  # ε at env step 0
    epsilon_end: float = field(default=0.05, metadata=UNIT_INTERVAL)  # ε after the decay
    epsilon_decay_steps: int = field(default=10_000, metadata=NON_NEGATIVE)  # env steps of the linear decay
    double: bool = False  # double-DQN target (A13.151)
    dueling: bool = False  # dueling value / advantage heads (A13.152)
    noisy: bool = False  # factorised Gaussian noisy linear layers (A13.153); set ε to 0 for noise-only exploration
    noisy_sigma0: float = field(default=0.5, metadata=POSITIVE)  # initial σ scale: σ = σ0 / sqrt(fan_in)
    prioritized: bool = False  # proportional prioritised replay (A13.154)
    prioritized_alpha: float = field(default=0.6, metadata=UNIT_INTERVAL)  # prioritisation exponent α
    prioritized_beta_start: float = field(default=0.4, metadata=UNIT_INTERVAL)  # importance-weight exponent β at step 0
    prioritized_beta_steps: int = field(default=100_000, metadata=NON_NEGATIVE)  # env steps over which β anneals to 1
    prioritized_epsilon: float = field(default=1e-6, metadata=POSITIVE)  # ε in p = |δ| + ε
    n_step: int = field(default=1, metadata=AT_LEAST_ONE)  # rewards summed before bootstrapping (A13.155)
    retrace_lambda: float | None = field(default=None, metadata=UNIT_INTERVAL)  # Retrace(λ) over the n-step window; None = n-step returns
    retrace_target_epsilon: float = field(default=0.0, metadata=UNIT_INTERVAL)  # ε' of the target policy π of the traces; 0 = greedy

    def __post_init__(self) -> None:
        """Check every field against its bounds (errors name ``dqn.<field>``)."""
        validate(self, "dqn")


# Fields that fix the shapes of what a state dict holds: a checkpoint must agree on them.
_STATE_SHAPING_FIELDS = (
    "hidden_sizes", "dueling", "noisy", "buffer_size", "prioritized", "prioritized_alpha", "n_step", "gamma", "retrace_lambda",
)


# --- networks ----------------------------------------------------------------------------------


class NoisyLinear(nn.Module):
    """Factorised Gaussian noisy linear layer (A13.153): y = (μ_W + σ_W ⊙ ε_W) x + μ_b + σ_b ⊙ ε_b.

    ε_W = f(ε_out) f(ε_in)ᵀ and ε_b = f(ε_out) with f(x) = sgn(x)·sqrt|x| and ε_in, ε_out standard
    normal (Fortunato et al.'s factorised noise: p + q draws per layer instead of p·q). The noise
    lives in buffers; zero noise gives the mean network, A13.153's "σ = 0" deterministic policy.
    """

    def __init__(self, in_features: int, out_features: int, sigma0: float, generator: torch.Generator) -> None:
        """μ ~ U(±1/sqrt(in)), σ = σ0/sqrt(in), drawn from `generator`; noise starts at zero."""
        super().__init__()
        self.in_features, self.out_features = int(in_features), int(out_features)
        bound = 1.0 / math.sqrt(in_features)
        self.weight_mu = nn.Parameter(torch.empty(out_features, in_features).uniform_(-bound, bound, generator=generator))
        self.bias_mu = nn.Parameter(torch.empty(out_features).uniform_(-bound, bound, generator=generator))
        self.weight_sigma = nn.Parameter(torch.full((out_features, in_features), sigma0 * bound))
        self.bias_sigma = nn.Parameter(torch.full((out_features,), sigma0 * bound))
        self.register_buffer("weight_epsilon", torch.zeros(out_features, in_features))
        self.register_buffer("bias_epsilon", torch.zeros(out_features))

    def draw_noise(self, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """A fresh factorised sample (ε_W, ε_b) from `generator` (not stored)."""
        def f(x: torch.Tensor) -> torch.Tensor:
            """sgn(x)·sqrt|x|, the factorised-noise transform."""
            return x.sign() * x.abs().sqrt()

        eps_in = f(torch.randn(self.in_features, generator=generator))
        eps_out = f(torch.randn(self.out_features, generator=generator))
        return torch.outer(eps_out, eps_in), eps_out

    def reset_noise(self, generator: torch.Generator) -> None:
        """Store a fresh noise sample in the layer's buffers."""
        weight, bias = self.draw_noise(generator)
        self.weight_epsilon.copy_(weight)
        self.bias_epsilon.copy_(bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The noisy affine map with the stored noise."""
        weight = self.weight_mu + self.weight_sigma * self.weight_epsilon
        bias = self.bias_mu + self.bias_sigma * self.bias_epsilon
        return F.linear(x, weight, bias)


def linear_layer(fan_in: int, fan_out: int, noisy: bool, sigma0: float, generator: torch.Generator) -> nn.Module:
    """A linear layer initialised from `generator`: noisy, or plain with PyTorch's default U(±1/sqrt(fan_in))."""
    if noisy:
        return NoisyLinear(fan_in, fan_out, sigma0, generator)
    # skip_init: nn.Linear's own initialisation would draw from torch's global generator.
    layer = torch.nn.utils.skip_init(nn.Linear, fan_in, fan_out)
    bound = 1.0 / math.sqrt(fan_in)
    with torch.no_grad():
        layer.weight.uniform_(-bound, bound, generator=generator)
        layer.bias.uniform_(-bound, bound, generator=generator)
    return layer


def mlp_torso(
    obs_dim: int, hidden_sizes: tuple[int, ...], noisy: bool, sigma0: float, generator: torch.Generator
) -> tuple[nn.Sequential, int]:
    """A ReLU MLP through `hidden_sizes` (layers initialised from `generator` in order) and its output width."""
    layers: list[nn.Module] = []
    width = obs_dim
    for size in hidden_sizes:
        layers += [linear_layer(width, size, noisy, sigma0, generator), nn.ReLU()]
        width = size
    return nn.Sequential(*layers), width


def reset_noise(module: nn.Module, generator: torch.Generator) -> None:
    """Resample the noise of every noisy layer of `module`, in module order (nothing to do without noisy layers)."""
    for layer in module.modules():
        if isinstance(layer, NoisyLinear):
            layer.reset_noise(generator)


class QNetwork(nn.Module):
    """Q(s, ·; θ) `[B, A]`: a ReLU MLP torso and a linear Q head, or dueling heads V(s) and A(s, ·) (A13.152)."""

    def __init__(
        self, obs_dim: int, num_actions: int, hidden_sizes: tuple[int, ...], *, dueling: bool, noisy: bool,
        sigma0: float, generator: torch.Generator,
    ) -> None:
        """Layers initialised from `generator` in order torso, (value), advantage/Q head."""
        super().__init__()
        self.torso, width = mlp_torso(obs_dim, hidden_sizes, noisy, sigma0, generator)
        self.dueling = dueling
        self.value = linear_layer(width, 1, noisy, sigma0, generator) if dueling else None
        self.head = linear_layer(width, num_actions, noisy, sigma0, generator)  # Q(s,·), or A(s,·) when dueling

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Q-values of a batch of flattened observations."""
        features = self.torso(obs)
        out = self.head(features)
        return out if self.value is None else dueling_q(self.value(features), out)

    def reset_noise(self, generator: torch.Generator) -> None:
        """Resample the noise of every noisy layer, in module order (nothing to do without noisy layers)."""
        reset_noise(self, generator)

    def frozen(self, generator: torch.Generator | None) -> "FrozenQ":
        """Copies of the weights as a `FrozenQ`: noisy layers with a fresh noise sample from `generator`, or their mean if None."""
        def weights(layer: nn.Module) -> tuple[torch.Tensor, torch.Tensor]:
            """Detached (weight, bias) copies of one layer."""
            with torch.no_grad():
                if not isinstance(layer, NoisyLinear):
                    return layer.weight.detach().clone(), layer.bias.detach().clone()
                if generator is None:  # A13.153: σ-noise off gives the deterministic mean network
                    return layer.weight_mu.detach().clone(), layer.bias_mu.detach().clone()
                eps_w, eps_b = layer.draw_noise(generator)
                return layer.weight_mu + layer.weight_sigma * eps_w, layer.bias_mu + layer.bias_sigma * eps_b

        torso = [weights(layer) for layer in self.torso if not isinstance(layer, nn.ReLU)]
        return FrozenQ(torso, weights(self.head), None if self.value is None else weights(self.value))


def dueling_q(value: torch.Tensor, advantages: torch.Tensor) -> torch.Tensor:
    """Q = V + A − mean_a A (A13.152): subtracting the mean advantage makes V and A identifiable."""
    return value + advantages - advantages.mean(dim=-1, keepdim=True)


class FrozenQ:
    """A Q-network's weights frozen as plain tensors (noise already applied): the forward pass of a policy snapshot."""

    def __init__(
        self,
        torso: list[tuple[torch.Tensor, torch.Tensor]],
        head: tuple[torch.Tensor, torch.Tensor],
        value: tuple[torch.Tensor, torch.Tensor] | None,
    ) -> None:
        """(weight, bias) of each torso layer, of the Q (or advantage) head and of the value head (dueling only)."""
        self.torso, self.head, self.value = torso, head, value
        self.num_actions = int(head[0].shape[0])

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        """The same function as `QNetwork.forward`, on the frozen weights."""
        with torch.no_grad():
            x = obs
            for weight, bias in self.torso:
                x = torch.relu(F.linear(x, weight, bias))
            out = F.linear(x, *self.head)
            return out if self.value is None else dueling_q(F.linear(x, *self.value), out)


def _masked(q: torch.Tensor, legal: torch.Tensor) -> torch.Tensor:
    """Q with illegal actions at −inf, so no argmax or max can pick them."""
    return torch.where(legal, q, torch.full_like(q, -math.inf))


# --- the policy --------------------------------------------------------------------------------


def epsilon_greedy_probabilities(q: np.ndarray, legal: np.ndarray, epsilon: float) -> np.ndarray:
    """ε-greedy `[B, A]`: ε spread over the legal actions, 1 − ε on the first legal maximiser (ties → lowest index)."""
    counts = legal.sum(axis=1, keepdims=True)
    if np.any(counts == 0):
        raise ConfigError("a row of the action mask has no legal action")
    greedy = np.where(legal, q, -np.inf).argmax(axis=1)
    probs = epsilon * legal / counts
    probs[np.arange(len(q)), greedy] += 1.0 - epsilon
    return probs


class DQNPolicy:
    """A frozen ε-greedy (or greedy, ε = 0) policy over copies of the Q-network's weights (a `DiscretePolicy`).

    The `FrozenQ` holds copies taken when the policy was made (for noisy nets: with the noise
    sample drawn for it, or the mean weights for the greedy policy), so later updates of the
    learner never change this policy.
    """

    def __init__(self, q_function: FrozenQ, epsilon: float, observation_space: Any, action_start: int) -> None:
        """Wrap the frozen Q-function and the exploration rate."""
        self._q = q_function
        self.epsilon = float(epsilon)
        self.observation_space = observation_space
        self.action_start = int(action_start)
        self.num_actions = q_function.num_actions

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q-values `[B, A]` (float64) of a batch of observations."""
        x = torch.as_tensor(encode_obs(np.asarray(obs), self.observation_space))
        return self._q(x).numpy().astype(np.float64)

    def _legal(self, legal_mask: np.ndarray | None, batch: int) -> np.ndarray:
        if legal_mask is None:
            return np.ones((batch, self.num_actions), dtype=bool)
        legal = np.asarray(legal_mask).reshape(batch, -1).astype(bool)
        if legal.shape[1] != self.num_actions:
            raise ConfigError(f"action mask has {legal.shape[1]} entries, the Q-network {self.num_actions} actions")
        return legal

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """ε-greedy probabilities `[B, A]` over the legal actions (greedy, one-hot, when ε = 0)."""
        q = self.q_values(obs)
        return epsilon_greedy_probabilities(q, self._legal(legal_mask, len(q)), self.epsilon)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """One legal action per observation: drawn with `rng` from the ε-greedy probabilities (no draw when ε = 0)."""
        probs = self.action_probabilities(obs, legal_mask)
        if self.epsilon == 0.0:
            choice = probs.argmax(axis=1)
        else:
            cumulative = probs.cumsum(axis=1)
            # Scaling the draw by each row's total keeps rounding from landing past the last legal action.
            draws = rng.random((len(probs), 1)) * cumulative[:, -1:]
            choice = (draws < cumulative).argmax(axis=1)
        return choice.astype(np.int64) + self.action_start


# --- the learner -------------------------------------------------------------------------------


class DQN(DiscreteValueLearner):
    """Deep Q-learning (A13.144) with the options of `DQNConfig`; a `marl.core.Learner` for a Discrete action space."""

    algorithm = "dqn"
    _loss_key = "losses/td"  # the metric that logs the weighted loss of step 4
    _state_shaping_fields: tuple[str, ...] = _STATE_SHAPING_FIELDS

    def __init__(self, config: DQNConfig, observation_space: spaces.Space, action_space: spaces.Space, seed: int) -> None:
        """Networks, optimiser, replay buffer and generators for one agent (the uniform learner constructor)."""
        self._init_spaces(config, DQNConfig, observation_space, action_space, seed)

        init_seq, replay_seq, train_seq, act_seq = np.random.SeedSequence([self.seed]).spawn(4)
        init_generator = torch_generator(init_seq)
        self._rng = np.random.default_rng(replay_seq)  # replay sampling
        self._train_generator = torch_generator(train_seq)  # noise of gradient steps
        self._act_generator = torch_generator(act_seq)  # noise of acting snapshots

        # Step 1 of A13.144: online network θ and target network θ⁻ = θ.
        self.online = self._make_network(init_generator)
        self.target = copy.deepcopy(self.online).requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=config.learning_rate, eps=config.adam_eps, fused=True)

        self.buffer: ReplayBuffer = (
            PrioritizedReplayBuffer(config.buffer_size, config.prioritized_alpha, config.prioritized_epsilon)
            if config.prioritized
            else ReplayBuffer(config.buffer_size)
        )
        if config.retrace_lambda is not None and config.noisy:
            raise ConfigError("dqn.retrace_lambda: Retrace needs the behaviour's action probabilities, which noisy nets do not have")
        self.retrace = config.retrace_lambda is not None
        self.nstep = (
            NStepAccumulator(config.n_step, config.gamma, window=self.retrace)
            if config.n_step > 1 or self.retrace else None
        )

        self.num_env_steps = 0  # one-step transitions observed: the clock of ε, β and training
        self.num_gradient_steps = 0
        self.num_target_updates = 0
        self._trained_until = 0  # env step up to which training rounds have been accounted for
        # Hooks for a trainer that rewrites replayed rows (HIRO's goal relabelling, marl.hierarchy.hdqn):
        # info keys stored with every row, and a function applied to each sampled minibatch.
        self.kept_info: tuple[str, ...] = ()
        self.minibatch_transform: Callable[[Transitions], Transitions] | None = None

    def _make_network(self, generator: torch.Generator) -> nn.Module:
        """The online network θ, initialised from `generator` (the target θ⁻ is a copy of it)."""
        c = self.config
        return QNetwork(
            self.obs_dim, self.num_actions, c.hidden_sizes, dueling=c.dueling, noisy=c.noisy, sigma0=c.noisy_sigma0,
            generator=generator,
        )

    def _q_values(self, network: nn.Module, obs: torch.Tensor) -> torch.Tensor:
        """Q(s, ·) `[B, A]` of encoded observations under `network` (the online or the target network)."""
        return network(obs)

    def _frozen_q(self, explore: bool) -> Any:
        """The Q-function of a policy snapshot: weight copies, with a fresh noise sample for exploring noisy nets."""
        # Noisy nets explore with a fresh noise sample per snapshot (A13.153); greedy uses the mean weights.
        return self.online.frozen(self._act_generator if explore and self.config.noisy else None)

    # --- schedules ---------------------------------------------------------------------------

    @property
    def beta(self) -> float:
        """Importance-weight exponent β now: linear from prioritized_beta_start to 1 (A13.154)."""
        c = self.config
        if c.prioritized_beta_steps == 0:
            return 1.0
        fraction = min(1.0, self.num_env_steps / c.prioritized_beta_steps)
        return float(c.prioritized_beta_start + fraction * (1.0 - c.prioritized_beta_start))

    # --- Learner protocol --------------------------------------------------------------------

    def policy(self, explore: bool = True) -> DQNPolicy:
        """A frozen snapshot: ε-greedy with the current ε (and fresh noise, for noisy nets) if `explore`, else greedy."""
        return DQNPolicy(self._frozen_q(explore), self.epsilon if explore else 0.0, self.observation_space, self.action_start)

    def observe(self, transitions: Transitions) -> None:
        """Count the env steps and store the batch in replay (step 2), via the n-step accumulator when n > 1."""
        epsilon = self.epsilon  # the behaviour's ε for these steps, before they are counted
        if not self._count_steps(transitions):
            return
        if self.retrace:
            self._observe_windows(transitions, epsilon)
            return
        if self.nstep is not None:
            transitions = self.nstep.add(transitions)
            if len(transitions) == 0:
                return
        self.buffer.add(self._encode(transitions))

    def observe_relabeled(self, transitions: Transitions) -> None:
        """Store rows that are not env steps (hindsight goals, `marl.learners.her`): ε, β and the training clock stay.

        One-step rows only: the n-step accumulator and Retrace's windows follow the live streams.
        """
        if self.nstep is not None or self.retrace:
            raise ConfigError(f"{self.algorithm}: relabelled rows need n_step 1 and no retrace")
        if self._check_actions(transitions):
            self.buffer.add(self._encode(transitions))

    def _observe_windows(self, transitions: Transitions, epsilon: float) -> None:
        """Retrace's replay rows: encoded steps with μ(a|s), cut into windows of n steps per stream."""
        rows = self._stored_rows(transitions)
        with torch.no_grad():
            q = self._q_values(self.online, torch.as_tensor(rows.obs)).numpy()
        mu = epsilon_greedy_probabilities(q, rows.legal_mask.astype(bool), epsilon)[np.arange(len(rows)), rows.actions]
        rows.info = {key: np.asarray(transitions.info[key]) for key in STREAM_KEYS if key in transitions.info}
        rows.info[BEHAVIOUR] = mu.astype(np.float32)
        windows = self.nstep.add(rows)
        if len(windows):
            windows.info = {key: windows.info[key] for key in (DISCOUNT, *WINDOW_KEYS)}
            self.buffer.add(windows)

    def update(self) -> dict[str, float]:
        """The training rounds due since the last call (steps 3-5 each gradient step); ``{}`` if none was due."""
        c = self.config
        steps = self._due_gradient_steps()
        if steps == 0 or len(self.buffer) < c.batch_size:
            return {}
        metrics = self._round_metrics([self._gradient_step() for _ in range(steps)])
        if c.prioritized:
            metrics["charts/beta"] = self.beta
        return metrics

    # --- the update --------------------------------------------------------------------------

    def _gradient_step(self) -> dict[str, float]:
        """Steps 3-5 of A13.144: sample a minibatch, one Adam step on the TD loss, maybe update the target."""
        c = self.config
        # Step 3: a minibatch from D — uniform, or prioritised with importance weights (A13.154).
        batch, weights = self._sample_minibatch(self.beta)
        if self.minibatch_transform is not None:
            batch = self.minibatch_transform(batch)
        if c.noisy:  # A13.153: independent noise for the online and the target network at every step
            reset_noise(self.online, self._train_generator)
            reset_noise(self.target, self._train_generator)

        # Step 4: one Adam step on the importance-weighted mean of the per-row losses.
        losses, priorities, logs = self._sample_losses(batch)
        loss = (weights * losses).mean()
        grad_norm = self._clip_and_step(self.optimizer, self.online, loss)
        self.num_gradient_steps += 1
        if isinstance(self.buffer, PrioritizedReplayBuffer):  # new priorities go back to the buffer, not onto the batch
            self.buffer.update_priorities(batch.info["indices"], priorities)

        # Step 5: every C gradient steps, θ⁻ ← τθ + (1 − τ)θ⁻ (A13.148).
        if self.num_gradient_steps % c.target_update_interval == 0:
            self._update_target()
        return {self._loss_key: float(loss.detach()), **logs, "charts/grad_norm": float(grad_norm)}

    def _sample_losses(self, batch: Transitions) -> tuple[torch.Tensor, np.ndarray, dict[str, float]]:
        """Per-row losses `[B]` (with gradient), their new priorities |δ| and logs: the Huber or squared TD error."""
        targets = self._targets(batch)
        q = self.online(torch.as_tensor(batch.obs)).gather(1, torch.as_tensor(batch.actions).long().unsqueeze(1)).squeeze(1)
        td = targets - q
        if self.config.loss == "huber":
            losses = F.huber_loss(q, targets, reduction="none", delta=1.0)
        else:
            losses = td.pow(2)
        abs_td = td.detach().abs()
        return losses, abs_td.numpy(), {"losses/td_error": float(abs_td.mean()), "charts/q_mean": float(q.detach().mean())}

    def _greedy_next_actions(
        self, next_obs: torch.Tensor, next_legal: torch.Tensor, next_q_target: torch.Tensor | None
    ) -> torch.Tensor:
        """a* `[B]`: the legal argmax of Q(s', ·; θ⁻) — or, with ``double``, of Q(s', ·; θ) (A13.151).

        `next_q_target` may be None with ``double`` (it is not looked at). A row with no legal
        action gets action 0; `_continues` says it bootstraps nothing.
        """
        select = self._q_values(self.online, next_obs) if self.config.double else next_q_target
        return _masked(select, next_legal).argmax(dim=1)

    @staticmethod
    def _continues(batch: Transitions) -> torch.Tensor:
        """`[B]` bool: rows whose return goes on past next_obs — not terminated, and with a legal next action.

        Termination ends the return; truncation still bootstraps from next_obs. A next state with
        no legal action has no continuation, so nothing to bootstrap.
        """
        terminated = torch.as_tensor(batch.terminated).bool()
        return torch.as_tensor(batch.next_legal_mask).bool().any(dim=1) & ~terminated

    def _targets(self, batch: Transitions) -> torch.Tensor:
        """y = R + γ^m (1 − terminated) · Q(s', a*; θ⁻) with a* from `_greedy_next_actions`; batch as stored (encoded)."""
        if self.retrace:
            return self._retrace_targets(batch)
        next_obs = torch.as_tensor(batch.next_obs)
        next_legal = torch.as_tensor(batch.next_legal_mask).bool()
        with torch.no_grad():
            next_q_target = self.target(next_obs)
            best = self._greedy_next_actions(next_obs, next_legal, next_q_target)
            next_value = next_q_target.gather(1, best.unsqueeze(1)).squeeze(1)
            # Rows that do not continue bootstrap 0 (and an all-illegal row no −inf in the sum).
            bootstrap = torch.where(self._continues(batch), next_value, torch.zeros_like(next_value))
            discount = torch.as_tensor(batch.info[DISCOUNT], dtype=torch.float32)
            return torch.as_tensor(batch.rewards, dtype=torch.float32) + discount * bootstrap

    def _retrace_targets(self, batch: Transitions) -> torch.Tensor:
        """Retrace(λ) targets `[B]` of stored windows (the module docstring's y), steps k = 0..n−1."""
        c = self.config
        info = batch.info
        rewards = torch.as_tensor(info[WINDOW_REWARDS], dtype=torch.float32)  # [B, n]
        actions = torch.as_tensor(info[WINDOW_ACTIONS]).long()
        behaviour = torch.as_tensor(info[WINDOW_BEHAVIOUR], dtype=torch.float32)
        valid = torch.as_tensor(info[WINDOW_VALID]).bool()
        terminated = torch.as_tensor(info[WINDOW_TERMINATED]).bool()
        next_obs = torch.as_tensor(info[WINDOW_NEXT_OBS])  # [B, n, D]
        B, n = rewards.shape
        next_legal = torch.as_tensor(info[WINDOW_NEXT_LEGAL]).bool()  # [B, n, A]
        with torch.no_grad():
            flat = next_obs.reshape(B * n, -1)
            q_first = self.target(torch.as_tensor(batch.obs))  # Q(s_0, ·; θ⁻)
            q_next = self.target(flat).reshape(B, n, -1)  # Q(s_{k+1}, ·; θ⁻)
            select = self._q_values(self.online, flat).reshape(B, n, -1) if c.double else q_next
            # π(·|s_{k+1}): ε'-greedy over the legal actions (a state with none gets all-zero π and no bootstrap).
            greedy = F.one_hot(_masked(select, next_legal).argmax(dim=-1), select.shape[-1]).float()
            counts = next_legal.sum(dim=-1, keepdim=True).clamp(min=1)
            eps = c.retrace_target_epsilon
            pi = (eps * next_legal.float() / counts + (1.0 - eps) * greedy) * next_legal.any(dim=-1, keepdim=True)
            expected = (pi * torch.where(next_legal, q_next, torch.zeros_like(q_next))).sum(dim=-1)  # E_π Q(s_{k+1}, ·)
            q_taken = torch.cat([q_first.gather(1, actions[:, :1]), q_next[:, :-1].gather(2, actions[:, 1:, None]).squeeze(2)], dim=1)
            delta = rewards + c.gamma * torch.where(terminated, torch.zeros_like(expected), expected) - q_taken
            delta = torch.where(valid, delta, torch.zeros_like(delta))
            # c_j for j = 1..n−1 at s_j = window_next_obs[j − 1]; weights γ^k Π_{j≤k} c_j.
            pi_taken = pi[:, :-1].gather(2, actions[:, 1:, None]).squeeze(2)
            ratio = torch.where(behaviour[:, 1:] > 0, pi_taken / behaviour[:, 1:].clamp(min=1e-12), torch.zeros_like(pi_taken))
            traces = c.retrace_lambda * torch.minimum(torch.ones_like(ratio), ratio)
            weights = torch.cumprod(torch.cat([torch.ones(B, 1), c.gamma * traces], dim=1), dim=1)
            return q_taken[:, 0] + (weights * delta).sum(dim=1)

    def td_targets(self, transitions: Transitions) -> np.ndarray:
        """The TD targets y `[B]` this learner would regress on for raw one-step (or n-step, with ``info["discount"]``) transitions."""
        if self.retrace:
            raise ConfigError("dqn.td_targets: Retrace targets need stored windows; use replay_targets")
        return self._targets(self._encode(transitions)).numpy().astype(np.float64)

    def replay_targets(self, indices: np.ndarray) -> np.ndarray:
        """The targets y `[B]` of the replay rows at `indices`, as a gradient step would compute them now."""
        return self._targets(self.buffer.get(np.asarray(indices))).numpy().astype(np.float64)

    def _encode(self, transitions: Transitions) -> Transitions:
        """The rows as replay stores them (`_stored_rows`), with γ^m (γ for one-step rows) under DISCOUNT."""
        discount = transitions.info.get(DISCOUNT)
        if discount is None:
            discount = np.full(len(transitions), self.config.gamma, dtype=np.float32)
        kept = {key: np.asarray(transitions.info[key]) for key in self.kept_info}
        return self._stored_rows(transitions, {DISCOUNT: np.asarray(discount, dtype=np.float32), **kept})

    # --- state -------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Config, online + target networks, Adam state, replay (and n-step) contents, generator states and counters."""
        return {
            "algorithm": self.algorithm,
            "config": asdict(self.config),
            "online": {k: v.clone() for k, v in self.online.state_dict().items()},
            "target": {k: v.clone() for k, v in self.target.state_dict().items()},
            "optimizer": copy.deepcopy(self.optimizer.state_dict()),
            "buffer": self.buffer.state_dict(),
            "nstep": None if self.nstep is None else self.nstep.state_dict(),
            "rng": copy.deepcopy(self._rng.bit_generator.state),
            "train_generator": self._train_generator.get_state(),
            "act_generator": self._act_generator.get_state(),
            **self._counter_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`; the fields that shape the state (network, buffer, n-step) must match this config."""
        with self._restoring(state):
            self.online.load_state_dict(state["online"])
            self.target.load_state_dict(state["target"])
            # A copy: Adam keeps the loaded moment tensors and updates them in place.
            self.optimizer.load_state_dict(copy.deepcopy(state["optimizer"]))
            self.buffer.load_state_dict(state["buffer"])
            if self.nstep is not None:
                self.nstep.load_state_dict(state["nstep"])
            self._rng.bit_generator.state = state["rng"]
            self._train_generator.set_state(torch.as_tensor(state["train_generator"], dtype=torch.uint8))
            self._act_generator.set_state(torch.as_tensor(state["act_generator"], dtype=torch.uint8))
            self._load_counters(state)
        self._resume_optimizer_settings()
