"""The actor-critic kit (A13.171) that PPO, A2C, REINFORCE and MAPPO are written on.

- `ActorCriticConfig` / `ActorCriticNetworkConfig`: the config fields every actor-critic method
  has (optimiser, loss weights, networks), checked by `marl.schema.validate` from their field
  metadata; a method's config subclasses one, adds its fields and names its ``section``.
- Networks: `ActorCritic` (separate actor and critic MLPs, or one trunk with two heads when
  ``shared_network``; a `ConvTorso` first with ``conv_channels``); actions from a masked
  categorical (Discrete: `marl.networks.MaskedCategorical`, illegal actions never sampled) or a
  `DiagonalGaussian` with a state-independent, learned log-std (Box).
- `ActorCriticPolicy`, the numpy snapshot of the actor the collector calls. Exploring, it
  returns the *unclipped* Gaussian sample, so the transition records the action whose
  log-probability the update needs; the environment clips it to the box (gymnasium's Pendulum
  and MountainCarContinuous do so themselves; wrap any other Box-action environment with
  ``gymnasium.wrappers.ClipAction``). Greedy: the most likely legal action, or the clipped mean.
- The losses: clipped surrogate (A13.177), clipped value loss (A13.178), advantage
  standardisation, explained variance.
- `ActorCriticLearner`, the `marl.core.Learner` plumbing: spaces, network, Adam with the
  gradient norm clipped, RNG, stored rollout, GAE estimates (A13.172), value normalisation
  (``normalize_values``: the critic predicts returns standardised by running statistics, GAE
  works on de-standardised values), state dicts. A method implements `_learn`.

log π_old(a|s) and V_old(s) are computed at update time: the policy does not change while a
rollout is collected, so the pre-update network gives exactly what collection would have
recorded. In turn-based games a transition still unfinished inside the collector when an update
runs (a move awaiting the agent's next turn) was chosen before that update; its ratio starts
slightly off 1, which PPO's clipping bounds.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, ClassVar

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from marl.buffers import EPISODE_ID, concat_transitions, gae, stream_ids, transitions_from_state, transitions_state
from marl.core import Transitions
from marl.errors import CheckpointError, ConfigError
from marl.networks import MaskedCategorical, encode_obs, mlp, obs_size
from marl.normalization import ValueNormalizer
from marl.schema import validate

__all__ = [
    "ACTIVATIONS", "ActorCritic", "ActorCriticConfig", "ActorCriticLearner", "ActorCriticNetworkConfig",
    "ActorCriticPolicy", "ConvTorso", "DiagonalGaussian", "Estimates", "action_distribution", "action_tensor",
    "actor_critic_loss", "clipped_gradient_step", "clipped_surrogate_loss", "clipped_value_loss",
    "explained_variance", "normalize_advantages",
]

ACTIVATIONS: dict[str, Callable[[], nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}
_NUMPY_ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0.0),
}


# --- configuration ---------------------------------------------------------------------------


@dataclass
class ActorCriticConfig:
    """The fields every actor-critic config has: optimiser, loss weights, networks (defaults: PPO's)."""

    section: ClassVar[str] = "actor_critic"  # the key path that errors name, e.g. "ppo"

    learning_rate: float = field(default=3e-4, metadata={"min": 0.0, "exclusive_min": True})
    adam_eps: float = field(default=1e-5, metadata={"min": 0.0, "exclusive_min": True})
    gamma: float = field(default=0.99, metadata={"min": 0.0, "max": 1.0})  # discount γ
    value_coef: float = field(default=0.5, metadata={"min": 0.0})  # α, weight of the critic loss
    entropy_coef: float = 0.0  # weight of the entropy bonus
    max_grad_norm: float | None = field(default=0.5, metadata={"min": 0.0, "exclusive_min": True})  # None: no clipping
    normalize_advantages: bool = False  # standardise the advantages of each batch the loss sees
    normalize_values: bool = False  # the critic predicts returns standardised by running statistics
    hidden_sizes: tuple[int, ...] = field(default=(64, 64), metadata={"min": 1})
    activation: str = field(default="tanh", metadata={"choices": tuple(ACTIVATIONS)})
    initial_log_std: float = 0.0  # Box actions: the Gaussian's initial log standard deviation

    def __post_init__(self) -> None:
        """Check every field against its annotation and metadata; errors name ``section.field``."""
        validate(self, self.section)


@dataclass
class ActorCriticNetworkConfig(ActorCriticConfig):
    """`ActorCriticConfig` plus the `ActorCritic` network's options: a shared trunk, a convolutional torso."""

    shared_network: bool = False  # one trunk for actor and critic instead of two networks
    conv_channels: tuple[int, ...] = field(default=(), metadata={"min": 1})  # 3×3 convolutions before the MLP
    conv_input_shape: tuple[int, int, int] | None = field(default=None, metadata={"min": 1})  # (C, H, W) they read

    def __post_init__(self) -> None:
        """The field checks, then the cross-field ones."""
        super().__post_init__()
        s = self.section
        if self.shared_network and not self.hidden_sizes:
            raise ConfigError(f"{s}.hidden_sizes: must name at least one layer when shared_network is true")
        if self.conv_channels and self.conv_input_shape is None:
            raise ConfigError(f"{s}.conv_input_shape: [C, H, W] is required with conv_channels")
        if self.conv_input_shape is not None and not self.conv_channels:
            raise ConfigError(f"{s}.conv_channels: a non-empty list is required with conv_input_shape")


# --- networks --------------------------------------------------------------------------------


class DiagonalGaussian:
    """A Gaussian over Box actions `[B, D]` with independent coordinates (mean per state, std shared)."""

    def __init__(self, mean: torch.Tensor, log_std: torch.Tensor) -> None:
        """Build from means `[B, D]` and log standard deviations `[D]` (broadcast over the batch)."""
        self.mean = mean
        self.log_std = log_std.expand_as(mean)

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        """Log-densities `[B]` of the (unclipped) actions `[B, D]`: the sum over coordinates."""
        z = (actions - self.mean) * torch.exp(-self.log_std)
        return (-0.5 * z.pow(2) - self.log_std - 0.5 * math.log(2.0 * math.pi)).sum(dim=-1)

    def entropy(self) -> torch.Tensor:
        """Differential entropies `[B]`."""
        return (self.log_std + 0.5 * (1.0 + math.log(2.0 * math.pi))).sum(dim=-1)

    def mode(self) -> torch.Tensor:
        """The means `[B, D]`."""
        return self.mean


def action_distribution(
    outputs: torch.Tensor, mask: torch.Tensor | None, log_std: torch.Tensor | None
) -> MaskedCategorical | DiagonalGaussian:
    """The policy at actor outputs `[B, ·]`: a masked categorical over logits (`log_std` None) or a diagonal Gaussian."""
    if log_std is None:
        return MaskedCategorical(outputs, mask)
    return DiagonalGaussian(outputs, log_std)


def action_tensor(actions: np.ndarray, space: spaces.Space) -> torch.Tensor:
    """Actions as the distributions take them: indices from 0 `[B]` (Discrete), or flat floats `[B, D]` (Box)."""
    actions = np.asarray(actions)
    if isinstance(space, spaces.Discrete):
        return torch.from_numpy(actions.astype(np.int64) - int(space.start))
    return torch.from_numpy(np.ascontiguousarray(actions.reshape(len(actions), -1), dtype=np.float32))


class ConvTorso(nn.Module):
    """3×3 convolutions (padding 1, activation after each) over the leading C·H·W observation features.

    The first ``C·H·W`` features of a flat observation are read as a (C, H, W) image (board
    games: one plane per piece kind); the convolution output is flattened and any remaining
    features (e.g. a seat one-hot) are appended unchanged, so an MLP can follow. Orthogonal
    initialisation with gain √2 and zero biases, as the MLPs.
    """

    def __init__(self, obs_dim: int, shape: tuple[int, int, int], channels: tuple[int, ...], activation: str) -> None:
        """Convolutions `channels` over inputs of `shape` taken from observations of size `obs_dim`."""
        super().__init__()
        self.shape = tuple(int(d) for d in shape)
        self.image_size = int(np.prod(self.shape))
        if self.image_size > obs_dim:
            raise ConfigError(f"conv_input_shape {list(self.shape)} needs {self.image_size} observation features, there are {obs_dim}")
        self.extra = obs_dim - self.image_size
        layers: list[nn.Module] = []
        fan_in = self.shape[0]
        for width in channels:
            conv = nn.Conv2d(fan_in, int(width), kernel_size=3, padding=1)
            nn.init.orthogonal_(conv.weight, gain=math.sqrt(2.0))
            nn.init.zeros_(conv.bias)
            layers += [conv, ACTIVATIONS[activation]()]
            fan_in = int(width)
        self.conv = nn.Sequential(*layers)
        self.out_dim = fan_in * self.shape[1] * self.shape[2] + self.extra

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Features `[B, out_dim]` of observations `[B, obs_dim]`."""
        features = self.conv(obs[:, : self.image_size].reshape(-1, *self.shape)).flatten(1)
        return torch.cat([features, obs[:, self.image_size :]], dim=1) if self.extra else features


class ActorCritic(nn.Module):
    """π_θ(a|s) and V_φ(s): separate actor and critic MLPs, or one trunk with two heads (``shared``).

    With ``conv_channels``, each network (or the shared trunk) starts with a `ConvTorso`.
    """

    def __init__(
        self,
        obs_dim: int,
        action_space: spaces.Space,
        hidden_sizes: tuple[int, ...],
        activation: str,
        shared: bool,
        initial_log_std: float,
        conv_channels: tuple[int, ...] = (),
        conv_input_shape: tuple[int, int, int] | None = None,
    ) -> None:
        """Networks for flattened observations of size `obs_dim` and a Discrete or Box `action_space`."""
        super().__init__()
        self.discrete = isinstance(action_space, spaces.Discrete)
        self.action_dim = int(action_space.n) if self.discrete else int(np.prod(action_space.shape))
        self.activation = activation
        self.shared = bool(shared)
        self.convolutional = bool(conv_channels)
        act = ACTIVATIONS[activation]
        hidden = list(hidden_sizes)

        def torso() -> tuple[list[nn.Module], int]:
            if not self.convolutional:
                return [], obs_dim
            module = ConvTorso(obs_dim, conv_input_shape, conv_channels, activation)  # type: ignore[arg-type]
            return [module], module.out_dim

        # Small policy-output gain: initial action distributions near uniform / near the mean 0.
        if self.shared:
            front, width = torso()
            body = mlp([width, *hidden], act, output_activation=act, output_gain=math.sqrt(2.0))
            self.trunk: nn.Module = nn.Sequential(*front, *body) if front else body
            self.actor = mlp([hidden[-1], self.action_dim], output_gain=0.01)
            self.critic = mlp([hidden[-1], 1], output_gain=1.0)
        else:
            self.trunk = nn.Identity()
            front, width = torso()
            head = mlp([width, *hidden, self.action_dim], act, output_gain=0.01)
            self.actor = nn.Sequential(*front, *head) if front else head
            front, width = torso()
            head = mlp([width, *hidden, 1], act, output_gain=1.0)
            self.critic = nn.Sequential(*front, *head) if front else head
        if not self.discrete:
            self.log_std = nn.Parameter(torch.full((self.action_dim,), float(initial_log_std)))

    def distribution(self, obs: torch.Tensor, mask: torch.Tensor | None = None) -> MaskedCategorical | DiagonalGaussian:
        """The action distribution at encoded observations `[B, obs_dim]` (mask: legal actions, Discrete only)."""
        return action_distribution(self.actor(self.trunk(obs)), mask, None if self.discrete else self.log_std)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """V(s) `[B]` (standardised when the learner normalises values)."""
        return self.critic(self.trunk(obs)).squeeze(-1)

    def evaluate(
        self, obs: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(log π(a|s), entropy, V(s)), each `[B]`, with one trunk pass."""
        features = self.trunk(obs)
        dist = action_distribution(self.actor(features), mask, None if self.discrete else self.log_std)
        return dist.log_prob(actions), dist.entropy(), self.critic(features).squeeze(-1)

    def actor_module(self) -> nn.Module:
        """A frozen copy (no gradients) of the whole path from observation to policy output."""
        module = copy.deepcopy(nn.Sequential(self.trunk, self.actor) if self.shared else self.actor)
        module.requires_grad_(False)
        return module.eval()

    def actor_layers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Copies of the (weight, bias) of every linear layer from observation to policy output, in order (MLPs only)."""
        if self.convolutional:
            raise TypeError("actor_layers describes MLP actors; a convolutional actor is copied with actor_module")
        modules = (list(self.trunk) if self.shared else []) + list(self.actor)  # type: ignore[arg-type]
        return [
            (m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy()) for m in modules if isinstance(m, nn.Linear)
        ]


class ActorCriticPolicy:
    """A frozen numpy snapshot of an `ActorCritic`'s actor (a `marl.core.DiscretePolicy` for Discrete actions).

    Exploring: samples from the categorical (illegal actions have probability 0) or the
    Gaussian (unclipped; see the module docstring). Greedy: the most likely legal action, or
    the mean clipped to the box.
    """

    def __init__(
        self, layers: list[tuple[np.ndarray, np.ndarray]], activation: str, observation_space: spaces.Space,
        action_space: spaces.Space, log_std: np.ndarray | None, explore: bool, module: nn.Module | None = None,
    ) -> None:
        """A policy computing `layers` (activation between them) on encoded observations, in float64.

        It uses float64 copies of `layers` ([in, out] weights), cast once instead of in every product.
        With `module` (a frozen torch copy of a convolutional actor, `ActorCritic.actor_module`), the
        outputs come from it instead and `layers` is unused.
        """
        self.layers = layers
        self._float64_layers = [(np.ascontiguousarray(np.asarray(w).T, dtype=np.float64), np.asarray(b, dtype=np.float64))
                                for w, b in layers]
        self.module = module
        self.activation = activation
        self.observation_space = observation_space
        self.action_space = action_space
        self.explore = bool(explore)
        self.discrete = isinstance(action_space, spaces.Discrete)
        if self.discrete:
            self.num_actions = int(action_space.n)
            self.start = int(action_space.start)
        else:
            self.std = np.exp(np.asarray(log_std, dtype=np.float64))
            self.low = np.asarray(action_space.low, dtype=np.float64).reshape(-1)
            self.high = np.asarray(action_space.high, dtype=np.float64).reshape(-1)

    def _outputs(self, obs: np.ndarray) -> np.ndarray:
        if self.module is not None:
            x = np.ascontiguousarray(encode_obs(obs, self.observation_space), dtype=np.float32)
            with torch.no_grad():
                return self.module(torch.from_numpy(x)).double().numpy()
        x = encode_obs(obs, self.observation_space).astype(np.float64)
        activation = _NUMPY_ACTIVATIONS[self.activation]
        for i, (weight_t, bias) in enumerate(self._float64_layers):
            x = x @ weight_t
            x += bias  # in place on the fresh product
            if i < len(self._float64_layers) - 1:
                x = activation(x)
        return x

    def _legal(self, legal_mask: np.ndarray | None, batch: int) -> np.ndarray:
        if legal_mask is None:
            return np.ones((batch, self.num_actions), dtype=bool)
        legal = np.asarray(legal_mask).reshape(batch, -1).astype(bool)
        if legal.shape[1] != self.num_actions:
            raise ConfigError(f"action mask has {legal.shape[1]} entries for {self.num_actions} actions")
        if not legal.any(axis=1).all():
            raise ConfigError("a row of the action mask has no legal action")
        return legal

    def probabilities_of_outputs(self, logits: np.ndarray, legal_mask: np.ndarray | None) -> np.ndarray:
        """`action_probabilities` from the actor's logits `[B, A]` (what a recurrent actor reuses)."""
        # Without a mask every action is legal and the logits need no -inf filling.
        shifted = logits if legal_mask is None else np.where(self._legal(legal_mask, len(logits)), logits, -np.inf)
        if not self.explore:
            greedy = shifted.argmax(axis=1)
            probs = np.zeros_like(logits)
            probs[np.arange(len(logits)), greedy] = 1.0
            return probs
        shifted = np.exp(shifted - shifted.max(axis=1, keepdims=True))  # exp(-inf) = 0 on illegal actions
        shifted /= shifted.sum(axis=1, keepdims=True)
        return shifted

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """Probabilities `[B, A]` of the actions `act` takes (zero on illegal ones; one-hot when greedy)."""
        if not self.discrete:
            raise TypeError("action_probabilities is defined for Discrete action spaces only")
        return self.probabilities_of_outputs(self._outputs(obs), legal_mask)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """One action per observation: sampled with `rng` when exploring, the mode otherwise."""
        return self.act_on_outputs(self._outputs(obs), legal_mask, rng=rng)

    def act_on_outputs(self, outputs: np.ndarray, legal_mask: np.ndarray | None, *, rng: np.random.Generator) -> np.ndarray:
        """`act` from the actor's outputs `[B, A]` (logits, or Gaussian means): what a recurrent actor reuses."""
        outputs = np.asarray(outputs, dtype=np.float64)
        if self.discrete:
            probs = self.probabilities_of_outputs(outputs, legal_mask)
            cumulative = probs.cumsum(axis=1)
            # Scaling the draw by the row total keeps rounding from landing past the last legal action;
            # an illegal action adds nothing to the cumulative sum, so `draw < cumulative` never first holds there.
            draws = rng.random((len(probs), 1)) * cumulative[:, -1:]
            return (draws < cumulative).argmax(axis=1).astype(np.int64) + self.start
        mean = outputs
        if self.explore:
            actions = mean + self.std * rng.standard_normal(mean.shape)
        else:
            actions = np.clip(mean, self.low, self.high)
        space = self.action_space
        return actions.reshape(len(mean), *space.shape).astype(space.dtype, copy=False)


# --- losses ----------------------------------------------------------------------------------


def clipped_surrogate_loss(
    log_probs: torch.Tensor, old_log_probs: torch.Tensor, advantages: torch.Tensor, clip_coef: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """−L^CLIP (A13.177) as a loss to minimise, and the fraction of rows whose ratio was clipped.

    L^CLIP = mean( min( r Â, clip(r, 1 − ϵ, 1 + ϵ) Â ) ) with r = π_θ(a|s) / π_old(a|s).
    """
    ratio = torch.exp(log_probs - old_log_probs)
    unclipped = ratio * advantages
    clipped = torch.clamp(ratio, 1.0 - clip_coef, 1.0 + clip_coef) * advantages
    clip_fraction = ((ratio - 1.0).abs() > clip_coef).float().mean()
    return -torch.min(unclipped, clipped).mean(), clip_fraction


def clipped_value_loss(
    values: torch.Tensor, old_values: torch.Tensor, targets: torch.Tensor, clip_coef: float | None
) -> torch.Tensor:
    """The critic loss of A13.178: mean( max( (V − y)², (V_old + clip(V − V_old, −ϵ̂, ϵ̂) − y)² ) ).

    `clip_coef` None gives the plain mean squared error mean((V − y)²).
    """
    unclipped = (values - targets).pow(2)
    if clip_coef is None:
        return unclipped.mean()
    clipped = (old_values + torch.clamp(values - old_values, -clip_coef, clip_coef) - targets).pow(2)
    return torch.max(unclipped, clipped).mean()


def normalize_advantages(advantages: torch.Tensor) -> torch.Tensor:
    """Advantages standardised to mean 0 and standard deviation 1 (a single row becomes 0)."""
    # Population std, so that a minibatch of one row gives 0 rather than NaN.
    return (advantages - advantages.mean()) / (advantages.std(unbiased=False) + 1e-8)


def explained_variance(predictions: np.ndarray, targets: np.ndarray) -> float:
    """1 − Var(y − ŷ) / Var(y): 1 for a perfect critic, 0 for a constant one; NaN when Var(y) = 0."""
    targets = np.asarray(targets, dtype=np.float64)
    variance = targets.var()
    if variance == 0.0:
        return float("nan")
    return float(1.0 - np.var(targets - np.asarray(predictions, dtype=np.float64)) / variance)


def actor_critic_loss(
    policy_loss: torch.Tensor, value_loss: torch.Tensor, entropy: torch.Tensor, config: ActorCriticConfig
) -> torch.Tensor:
    """The one loss actor and critic minimise together: policy + α · value − entropy_coef · entropy."""
    return policy_loss + config.value_coef * value_loss - config.entropy_coef * entropy


def clipped_gradient_step(
    optimizer: torch.optim.Optimizer, parameters: list[nn.Parameter], loss: torch.Tensor, max_grad_norm: float | None
) -> float:
    """One optimiser step on `loss` with the global gradient norm clipped to `max_grad_norm`; the norm before clipping."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    norm = nn.utils.clip_grad_norm_(parameters, math.inf if max_grad_norm is None else max_grad_norm, foreach=True)
    optimizer.step()
    return float(norm)


# --- the learner plumbing PPO, A2C and REINFORCE share ---------------------------------------


@dataclass
class Estimates:
    """What the current network says about a batch of transitions, float64 `[N]` each (see `ActorCriticLearner.estimate`)."""

    log_probs: np.ndarray  # log π(a|s)
    raw_values: np.ndarray  # the critic's output at s (standardised units when values are normalised)
    values: np.ndarray  # V(s) in return units
    next_values: np.ndarray  # V(s') in return units
    advantages: np.ndarray  # GAE Â
    returns: np.ndarray  # Â + V(s), the critic's target in return units


class ActorCriticLearner:
    """What PPO, A2C and REINFORCE share: spaces, the `ActorCritic`, Adam, the RNG, the stored data, state dicts.

    A method sets `algorithm` and `config_class`, learns from the stored data in `_learn` (which
    also drops what it has used from ``self._data``) and, unless it learns once ``rollout_steps``
    transitions are stored, says when there is enough in `_ready`.
    """

    algorithm = "actor_critic"
    config_class: type[ActorCriticNetworkConfig] = ActorCriticNetworkConfig

    def __init__(
        self, config: ActorCriticNetworkConfig, observation_space: spaces.Space, action_space: spaces.Space, seed: int
    ) -> None:
        """A learner for one agent with these spaces; `seed` alone fixes the initial weights and the minibatch order."""
        if not isinstance(config, self.config_class):
            raise ConfigError(f"{type(self).__name__} needs a {self.config_class.__name__}, got {type(config).__name__}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError(f"seed must be a non-negative int, got {seed!r}")
        if not isinstance(action_space, (spaces.Discrete, spaces.Box)):
            raise ConfigError(f"action_space must be Discrete or Box for {self.algorithm}, got {action_space}")
        if isinstance(action_space, spaces.Box) and not (
            np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))
        ):
            raise ConfigError(f"action_space must be a bounded Box for {self.algorithm}, got {action_space}")
        try:
            self.obs_dim = obs_size(observation_space)
        except ConfigError as error:
            raise ConfigError(f"observation_space: {error}") from None
        self.config = config
        self.observation_space = observation_space
        self.action_space = action_space
        self.seed = int(seed)
        self.discrete = isinstance(action_space, spaces.Discrete)
        with torch.random.fork_rng(devices=[]):
            # Weight initialisation draws from torch's global generator: fork it so that the
            # network depends on `seed` alone and nobody else's random stream moves.
            torch.manual_seed(self.seed)
            self.network = self._build_network()
        self._parameters = list(self.network.parameters())
        # foreach: one fused kernel per step over all tensors; with these small networks the
        # per-tensor Python loop otherwise costs about as much as the backward pass.
        self.optimizer = torch.optim.Adam(self._parameters, lr=config.learning_rate, eps=config.adam_eps, foreach=True)
        self.rng = np.random.default_rng(np.random.SeedSequence([self.seed]))
        self.value_normalizer = ValueNormalizer() if config.normalize_values else None
        self._data = []  # the rollout not yet learned from (the property keeps its row count)
        self.num_updates = 0  # learning steps taken (`update` calls that learned)
        self.num_transitions = 0  # transitions learned from

    # --- Learner protocol --------------------------------------------------------------------

    def policy(self, explore: bool = True) -> ActorCriticPolicy:
        """A frozen numpy snapshot of the current actor: sampling (explore) or the mode / clipped mean."""
        log_std = None if self.discrete else self.network.log_std.detach().numpy().copy()
        conv = self.network.convolutional
        return ActorCriticPolicy([] if conv else self.network.actor_layers(), self.network.activation,
                                 self.observation_space, self.action_space, log_std, explore,
                                 module=self.network.actor_module() if conv else None)

    def observe(self, transitions: Transitions) -> None:
        """Check and store a batch; `update` learns once there is enough."""
        if not len(transitions):
            return
        self.check_transitions(transitions)
        self._rollout.append(transitions)
        self._stored_rows += len(transitions)

    def check_transitions(self, transitions: Transitions) -> None:
        """A ConfigError unless the batch's actions and observations fit the spaces."""
        n = len(transitions)
        actions = np.asarray(transitions.actions)
        space = self.action_space
        if self.discrete:
            low, high = int(space.start), int(space.start) + int(space.n)
            if actions.shape != (n,) or not np.issubdtype(actions.dtype, np.integer):
                raise ConfigError(f"{self.algorithm} needs integer actions [B] for {space}, got {actions.dtype} {actions.shape}")
            if actions.min() < low or actions.max() >= high:
                raise ConfigError(f"actions must lie in [{low}, {high}), got {actions.min()}..{actions.max()}")
        elif actions.shape != (n, *space.shape):
            raise ConfigError(f"{self.algorithm} needs actions of shape [B, *{space.shape}], got {actions.shape}")
        # A Discrete observation arrives as one integer per row (encoded one-hot later).
        width = 1 if isinstance(self._obs_space(), spaces.Discrete) else self.obs_dim
        for name in ("obs", "next_obs"):
            shape = np.shape(getattr(transitions, name))
            if len(shape) == 0 or shape[0] != n or int(np.prod(shape[1:], dtype=np.int64)) != width:
                raise ConfigError(f"transitions {name} has shape {shape}; the observation space is {self.observation_space}")

    def update(self) -> dict[str, float]:
        """Learn if there is enough data (then drop it); metrics, or {} when there was not enough."""
        if not self._ready():
            return {}
        metrics = self._learn()
        self.num_updates += 1
        return metrics

    def state_dict(self) -> dict[str, Any]:
        """Config, network, optimiser, RNG, value statistics, counters and the data not yet learned from."""
        data = concat_transitions(self._data) if self._data else None
        return {
            "algorithm": self.algorithm,
            "config": asdict(self.config),
            "network": self.network.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "rng": self.rng.bit_generator.state,
            "value_normalizer": None if self.value_normalizer is None else self.value_normalizer.state_dict(),
            "num_updates": self.num_updates,
            "num_transitions": self.num_transitions,
            "data": None if data is None else transitions_state(data),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()` (same algorithm and network shapes)."""
        try:
            algorithm = state["algorithm"]
            if algorithm != self.algorithm:
                raise CheckpointError(f"state is from a {algorithm} learner, this is {self.algorithm}")
            if (state["value_normalizer"] is None) != (self.value_normalizer is None):
                raise CheckpointError("state and learner disagree on normalize_values")
            self.network.load_state_dict(state["network"])
            self.optimizer.load_state_dict(state["optimizer"])
            self.rng.bit_generator.state = state["rng"]
            if self.value_normalizer is not None:
                self.value_normalizer.load_state_dict(state["value_normalizer"])
            self.num_updates = int(state["num_updates"])
            self.num_transitions = int(state["num_transitions"])
            self._data = [] if state["data"] is None else [transitions_from_state(state["data"])]
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError) as error:
            first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise CheckpointError(f"{self.algorithm} learner state does not fit this learner: {first}") from None

    # --- what a method implements -----------------------------------------------------------

    def _build_network(self) -> nn.Module:
        """The config's `ActorCritic` (a method with another network, e.g. a recurrent one, overrides this)."""
        c = self.config
        return ActorCritic(self.obs_dim, self.action_space, c.hidden_sizes, c.activation, c.shared_network,
                           c.initial_log_std, c.conv_channels, c.conv_input_shape)

    def _ready(self) -> bool:
        """Whether `update` learns now: once the rollout holds ``config.rollout_steps`` transitions."""
        return self._stored_rows >= self.config.rollout_steps

    def _learn(self) -> dict[str, float]:
        """Learn from the stored data, drop what was used, return metrics."""
        raise NotImplementedError

    # --- helpers -----------------------------------------------------------------------------

    @property
    def _data(self) -> list[Transitions]:
        """The stored rollout. Appending goes through `observe`, which counts its rows, so that
        `_ready` (asked after every collector step) does not walk the whole list each time."""
        return self._rollout

    @_data.setter
    def _data(self, parts: list[Transitions]) -> None:
        self._rollout = list(parts)
        self._stored_rows = sum(len(t) for t in self._rollout)

    def _obs_space(self) -> spaces.Space:
        space = self.observation_space
        if isinstance(space, spaces.Dict) and "observation" in space.spaces:
            return space.spaces["observation"]
        return space

    def _stored(self) -> Transitions:
        """All stored transitions as one batch (and stored so, to concatenate only once)."""
        data = concat_transitions(self._data)
        self._data = [data]
        return data

    def encode(self, obs: np.ndarray) -> torch.Tensor:
        """Network input `[B, obs_dim]` of raw observations."""
        return torch.from_numpy(np.ascontiguousarray(encode_obs(obs, self.observation_space), dtype=np.float32))

    def action_tensor(self, actions: np.ndarray) -> torch.Tensor:
        """Actions as the network's distributions take them (`action_tensor`)."""
        return action_tensor(actions, self.action_space)

    @staticmethod
    def mask_tensor(mask: np.ndarray | None) -> torch.Tensor | None:
        """A legal-action mask as a bool tensor (None stays None)."""
        return None if mask is None else torch.from_numpy(np.asarray(mask).astype(bool))

    def values(self, obs: np.ndarray) -> np.ndarray:
        """V(s) `[B]` (float64, in return units: de-standardised when values are normalised) of the current network."""
        with torch.no_grad():
            raw = self.network.value(self.encode(obs)).double().numpy()
        return raw if self.value_normalizer is None else self.value_normalizer.denormalize(raw)

    def gradient_step(self, loss: torch.Tensor) -> float:
        """One Adam step on `loss` with the gradient norm clipped; returns the norm before clipping."""
        return clipped_gradient_step(self.optimizer, self._parameters, loss, self.config.max_grad_norm)

    def loss_step(self, policy_loss: torch.Tensor, value_loss: torch.Tensor, entropy: torch.Tensor) -> dict[str, float]:
        """One gradient step on `actor_critic_loss`; the three losses and the gradient norm as metrics."""
        grad_norm = self.gradient_step(actor_critic_loss(policy_loss, value_loss, entropy, self.config))
        return {
            "losses/policy": float(policy_loss.detach()),
            "losses/value": float(value_loss.detach()),
            "losses/entropy": float(entropy.detach()),
            "charts/grad_norm": grad_norm,
        }

    def estimate(self, transitions: Transitions, gae_lambda: float) -> Estimates:
        """log π(a|s), V(s), V(s'), GAE advantages and returns of `transitions` under the current network (A13.172).

        GAE runs backwards along each (environment copy, agent) stream (`marl.buffers.gae`):
        termination bootstraps from nothing, truncation and the stream's last stored row from
        V(next_obs). With ``gae_lambda`` 1 the advantage of a row is the n-step return to the end
        of its stream's data (bootstrapped there) minus V(s): A2C's estimate (A13.174).
        """
        with torch.no_grad():
            log_probs, _, raw_values = self.network.evaluate(self.encode(transitions.obs), self.action_tensor(
                transitions.actions), self.mask_tensor(transitions.legal_mask))
            raw_next = self.network.value(self.encode(transitions.next_obs))
        return self.estimates_from(transitions, log_probs, raw_values, raw_next, gae_lambda)

    def estimates_from(self, transitions: Transitions, log_probs: torch.Tensor, raw_values: torch.Tensor,
                       raw_next: torch.Tensor, gae_lambda: float) -> Estimates:
        """`estimate` from the critic's raw outputs at s and s' `[N]` and log π(a|s) `[N]` (a recurrent actor-critic's)."""
        raw_values_np = raw_values.double().numpy()
        raw_next_np = raw_next.double().numpy()
        if self.value_normalizer is None:
            values, next_values = raw_values_np, raw_next_np
        else:
            values = self.value_normalizer.denormalize(raw_values_np)
            next_values = self.value_normalizer.denormalize(raw_next_np)
        advantages, returns = gae(
            transitions.rewards, values, next_values, transitions.terminated, transitions.truncated,
            gamma=self.config.gamma, gae_lambda=gae_lambda,
            streams=stream_ids(transitions), episodes=transitions.info.get(EPISODE_ID),
        )
        return Estimates(log_probs.double().numpy(), raw_values_np, values, next_values, advantages, returns)

    def value_targets(self, returns: np.ndarray) -> np.ndarray:
        """What the critic regresses on: the returns, standardised (after folding them in) when values are normalised."""
        if self.value_normalizer is None:
            return returns
        self.value_normalizer.update(returns)
        return self.value_normalizer.normalize(returns)

    def _std_metrics(self) -> dict[str, float]:
        """The Gaussian's mean standard deviation (Box actions), {} for Discrete ones."""
        if self.discrete:
            return {}
        return {"charts/action_std": float(self.network.log_std.detach().exp().mean())}

