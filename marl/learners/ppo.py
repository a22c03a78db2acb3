"""Proximal Policy Optimization (A13.179), and the actor-critic parts the policy-gradient learners share.

PPO, one iteration (A13.179, steps 1-6):

1. The training loop collects transitions with ``policy(explore=True)`` and hands them to
   `observe`; once the rollout holds at least ``rollout_steps`` transitions (M environments ×
   N steps), `update` learns from it and clears it.
2. δ = r + γ (1 − terminated) V(s') − V(s) for every transition, with V(s) and V(s') from the
   network as it was before this update.
3. GAE (A13.172) backwards along each (environment copy, agent) stream (`marl.buffers.gae`):
   a terminated transition bootstraps from nothing, a truncated one (a time limit) from its
   own V(next_obs), and the last transition of a stream in the rollout from V(next_obs) too.
4. Critic targets y = Â + V_old(s).
5. The dataset (s, a, Â, y, log π_old(a|s), V_old(s)).
6. ``num_epochs`` passes in random minibatches of ``minibatch_size``; per minibatch the clipped
   value loss (A13.178), the minibatch's advantages standardised, the clipped surrogate
   (A13.177) and an entropy bonus, combined into one loss and one Adam step with the gradient
   norm clipped. Optional: learning-rate annealing, and stopping the epochs early once the
   approximate KL(π_old ‖ π_θ) of a minibatch exceeds ``target_kl``.

π_old and V_old are computed at update time. The policy does not change while a rollout is
collected (learning happens only once it is full), so the pre-update network gives exactly
what collection would have recorded, and the `Policy` handed to the collector stays a plain
numpy snapshot. (One exception: a transition that was still unfinished inside the collector
when the previous update ran — in turn-based games, an agent's move awaiting its next turn —
was chosen by the network before that update; its ratio then starts slightly off 1, which the
clipping bounds.)

Actions. Discrete spaces: a categorical over logits, illegal actions masked out
(`marl.networks.MaskedCategorical`), never sampled. Box spaces: a diagonal Gaussian with a
state-independent, learned log-std. The exploring policy returns the *unclipped* Gaussian
sample, so the transition records the action whose log-probability the update needs; the
environment clips it to the box when it applies it (gymnasium's Box-action environments
Pendulum and MountainCarContinuous do so themselves; wrap any other with
``gymnasium.wrappers.ClipAction`` before serving it). The greedy policy returns the mean
clipped to the box.

Networks. ``shared_network=False``: separate actor and critic MLPs; ``True``: one MLP trunk with
a policy head and a value head, trained by the one combined loss. ``normalize_values=True``
makes the critic predict returns standardised by a running mean / std of the returns seen
(`ValueNormalizer`); GAE works on de-standardised values and the value loss on standardised
targets (the value normalisation MAPPO uses).

The actor-critic network, the numpy policy snapshot, `ValueNormalizer` and the learner
plumbing (`ActorCriticLearner`) are reused by A2C and REINFORCE in `marl.learners.pg`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass
from typing import Any, Callable

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from marl.buffers import EPISODE_ID, concat_transitions, gae, stream_ids
from marl.core import Transitions
from marl.errors import CheckpointError, ConfigError
from marl.networks import MaskedCategorical, encode_obs, masked_logits, mlp, obs_size

__all__ = [
    "ACTIVATIONS",
    "PPO",
    "ActorCritic",
    "ActorCriticLearner",
    "ActorCriticPolicy",
    "DiagonalGaussian",
    "Estimates",
    "PPOConfig",
    "ValueNormalizer",
    "merge_moments",
    "clipped_surrogate_loss",
    "clipped_value_loss",
    "explained_variance",
    "normalize_advantages",
]

ACTIVATIONS: dict[str, Callable[[], nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}
_NUMPY_ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0.0),
}


# --- configuration ---------------------------------------------------------------------------


@dataclass
class PPOConfig:
    """Hyperparameters of PPO (A13.179); every field has a default."""

    rollout_steps: int = 2048  # learn once the rollout holds this many transitions (M envs × N steps)
    num_epochs: int = 10  # n_epochs passes over each rollout
    minibatch_size: int = 64  # B
    learning_rate: float = 3e-4
    lr_anneal_steps: int | None = None  # decay the learning rate linearly to 0 over this many transitions; None: constant
    adam_eps: float = 1e-5
    gamma: float = 0.99  # discount γ
    gae_lambda: float = 0.95  # GAE trace decay λ (A13.172)
    clip_coef: float = 0.2  # ϵ, the surrogate's ratio clip (A13.177)
    clip_value_loss: bool = True  # use the clipped value loss of A13.178 (False: plain squared error)
    value_clip_coef: float = 0.2  # ϵ̂, the critic's clip around V_old (A13.178)
    value_coef: float = 0.5  # α, weight of the critic loss
    entropy_coef: float = 0.0  # weight of the entropy bonus
    max_grad_norm: float | None = 0.5  # clip the global gradient norm to this; None: no clipping
    target_kl: float | None = None  # stop the epochs once a minibatch's approximate KL exceeds this; None: never
    normalize_advantages: bool = True  # standardise Â within each minibatch (A13.179 step 6.2)
    normalize_values: bool = False  # the critic predicts returns standardised by running statistics
    hidden_sizes: tuple[int, ...] = (64, 64)
    activation: str = "tanh"  # "tanh" or "relu"
    shared_network: bool = False  # one trunk for actor and critic instead of two networks
    initial_log_std: float = 0.0  # Box actions: the Gaussian's initial log standard deviation
    conv_channels: tuple[int, ...] = ()  # 3×3 convolutions (padding 1) before the MLP; () = MLP only
    conv_input_shape: tuple[int, ...] | None = None  # (C, H, W) of the leading observation features, with conv_channels

    def __post_init__(self) -> None:
        """Reject values PPO cannot use, naming the field."""
        s = "ppo"
        check_int(s, "rollout_steps", self.rollout_steps, 1)
        check_int(s, "num_epochs", self.num_epochs, 1)
        check_int(s, "minibatch_size", self.minibatch_size, 1)
        check_number(s, "learning_rate", self.learning_rate, low=0.0, low_open=True)
        if self.lr_anneal_steps is not None:
            check_int(s, "lr_anneal_steps", self.lr_anneal_steps, 1)
        check_number(s, "adam_eps", self.adam_eps, low=0.0, low_open=True)
        check_number(s, "gamma", self.gamma, low=0.0, high=1.0)
        check_number(s, "gae_lambda", self.gae_lambda, low=0.0, high=1.0)
        check_number(s, "clip_coef", self.clip_coef, low=0.0, low_open=True)
        check_bool(s, "clip_value_loss", self.clip_value_loss)
        check_number(s, "value_clip_coef", self.value_clip_coef, low=0.0, low_open=True)
        check_number(s, "value_coef", self.value_coef, low=0.0)
        check_number(s, "entropy_coef", self.entropy_coef)
        if self.max_grad_norm is not None:
            check_number(s, "max_grad_norm", self.max_grad_norm, low=0.0, low_open=True)
        if self.target_kl is not None:
            check_number(s, "target_kl", self.target_kl, low=0.0, low_open=True)
        check_bool(s, "normalize_advantages", self.normalize_advantages)
        check_bool(s, "normalize_values", self.normalize_values)
        self.hidden_sizes = check_network(s, self)


def check_int(section: str, name: str, value: Any, minimum: int) -> None:
    """Raise ConfigError naming `section.name` unless `value` is an int (not a bool) >= `minimum`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ConfigError(f"{section}.{name} must be an int >= {minimum}, got {value!r}")


def check_bool(section: str, name: str, value: Any) -> None:
    """Raise ConfigError naming `section.name` unless `value` is a bool."""
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(f"{section}.{name} must be true or false, got {value!r}")


def check_number(
    section: str, name: str, value: Any, *, low: float = -math.inf, high: float = math.inf,
    low_open: bool = False, high_open: bool = False,
) -> None:
    """Raise ConfigError naming `section.name` unless `value` is a finite real number in the given interval."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not math.isfinite(value):
        raise ConfigError(f"{section}.{name} must be a finite number, got {value!r}")
    if value < low or value > high or (low_open and value == low) or (high_open and value == high):
        if high == math.inf:
            bound = f"> {low}" if low_open else f">= {low}"
        else:
            bound = f"lie in {'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
        raise ConfigError(f"{section}.{name} must {'be ' if high == math.inf else ''}{bound}, got {value!r}")


def check_network(section: str, config: Any) -> tuple[int, ...]:
    """Check the network fields every actor-critic config has; returns ``hidden_sizes`` as a tuple."""
    hidden = config.hidden_sizes
    if isinstance(hidden, (str, bytes)) or not isinstance(hidden, (tuple, list)) or any(
        isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 1 for h in hidden
    ):
        raise ConfigError(f"{section}.hidden_sizes must be a list of positive ints, got {hidden!r}")
    if config.activation not in ACTIVATIONS:
        raise ConfigError(f"{section}.activation must be one of {sorted(ACTIVATIONS)}, got {config.activation!r}")
    check_bool(section, "shared_network", config.shared_network)
    if config.shared_network and not hidden:
        raise ConfigError(f"{section}.hidden_sizes must name at least one layer when shared_network is true")
    check_number(section, "initial_log_std", config.initial_log_std)
    channels = config.conv_channels
    shape = config.conv_input_shape
    if channels or shape is not None:
        if isinstance(channels, (str, bytes)) or not isinstance(channels, (tuple, list)) or not channels or any(
            isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 1 for c in channels
        ):
            raise ConfigError(f"{section}.conv_channels must be a non-empty list of positive ints, got {channels!r}")
        if isinstance(shape, (str, bytes)) or not isinstance(shape, (tuple, list)) or len(shape) != 3 or any(
            isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 1 for d in shape
        ):
            raise ConfigError(f"{section}.conv_input_shape must be [C, H, W] (positive ints) with conv_channels, got {shape!r}")
        config.conv_channels = tuple(int(c) for c in channels)
        config.conv_input_shape = tuple(int(d) for d in shape)
    return tuple(int(h) for h in hidden)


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
        return self._distribution(self.actor(self.trunk(obs)), mask)

    def _distribution(self, out: torch.Tensor, mask: torch.Tensor | None) -> MaskedCategorical | DiagonalGaussian:
        if self.discrete:
            return MaskedCategorical(out, mask)
        return DiagonalGaussian(out, self.log_std)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """V(s) `[B]` (standardised when the learner normalises values)."""
        return self.critic(self.trunk(obs)).squeeze(-1)

    def evaluate(
        self, obs: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(log π(a|s), entropy, V(s)), each `[B]`, with one trunk pass."""
        features = self.trunk(obs)
        dist = self._distribution(self.actor(features), mask)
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
        self,
        layers: list[tuple[np.ndarray, np.ndarray]],
        activation: str,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        log_std: np.ndarray | None,
        explore: bool,
        module: nn.Module | None = None,
    ) -> None:
        """A policy computing `layers` (activation between them) on encoded observations; arrays are not copied.

        With `module` (a frozen torch copy of a convolutional actor, `ActorCritic.actor_module`), the
        outputs come from it instead and `layers` is unused.
        """
        self.layers = layers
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
        for i, (weight, bias) in enumerate(self.layers):
            x = x @ weight.T + bias
            if i < len(self.layers) - 1:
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

    def _probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None) -> np.ndarray:
        logits = self._outputs(obs)
        legal = self._legal(legal_mask, len(logits))
        if not self.explore:
            greedy = np.where(legal, logits, -np.inf).argmax(axis=1)
            probs = np.zeros_like(logits)
            probs[np.arange(len(logits)), greedy] = 1.0
            return probs
        shifted = np.where(legal, logits, -np.inf)
        shifted = np.exp(shifted - shifted.max(axis=1, keepdims=True))  # exp(-inf) = 0 on illegal actions
        return shifted / shifted.sum(axis=1, keepdims=True)

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """Probabilities `[B, A]` of the actions `act` takes (zero on illegal ones; one-hot when greedy)."""
        if not self.discrete:
            raise TypeError("action_probabilities is defined for Discrete action spaces only")
        return self._probabilities(obs, legal_mask)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """One action per observation: sampled with `rng` when exploring, the mode otherwise."""
        if self.discrete:
            probs = self._probabilities(obs, legal_mask)
            cumulative = probs.cumsum(axis=1)
            # Scaling the draw by the row total keeps rounding from landing past the last legal action;
            # an illegal action adds nothing to the cumulative sum, so `draw < cumulative` never first holds there.
            draws = rng.random((len(probs), 1)) * cumulative[:, -1:]
            return (draws < cumulative).argmax(axis=1).astype(np.int64) + self.start
        mean = self._outputs(obs)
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


# --- value normalisation ---------------------------------------------------------------------


def merge_moments(count: int, mean: Any, m2: Any, rows: np.ndarray) -> tuple[int, Any, Any]:
    """(count, mean, sum of squared deviations) with `rows` folded in along axis 0 (Chan et al.'s
    parallel update): scalars for 1-D rows, per-feature arrays for `[B, d]` rows."""
    n = len(rows)
    batch_mean = rows.mean(axis=0)
    batch_m2 = ((rows - batch_mean) ** 2).sum(axis=0)
    total = count + n
    delta = batch_mean - mean
    return total, mean + delta * n / total, m2 + (batch_m2 + delta * delta * count * n / total)


class ValueNormalizer:
    """Running mean and variance of the value targets (returns), to standardise what the critic predicts.

    Statistics are exact over everything seen (Chan et al.'s parallel update of count, mean and
    sum of squared deviations). Before the first update it is the identity.
    """

    def __init__(self) -> None:
        """No data seen yet: mean 0, variance 1."""
        self.count = 0
        self.mean = 0.0
        self.m2 = 0.0  # sum of squared deviations from the mean

    @property
    def std(self) -> float:
        """The running standard deviation (1 before any data; never below 1e-4)."""
        if self.count == 0:
            return 1.0
        return max(math.sqrt(self.m2 / self.count), 1e-4)

    def update(self, values: np.ndarray) -> None:
        """Fold a batch of targets into the statistics."""
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if values.size == 0:
            return
        self.count, mean, m2 = merge_moments(self.count, self.mean, self.m2, values)
        self.mean, self.m2 = float(mean), float(m2)

    def normalize(self, values: np.ndarray | torch.Tensor) -> Any:
        """(x − mean) / std."""
        return (values - self.mean) / self.std

    def denormalize(self, values: np.ndarray | torch.Tensor) -> Any:
        """x · std + mean."""
        return values * self.std + self.mean

    def state_dict(self) -> dict[str, Any]:
        """Count, mean and sum of squared deviations."""
        return {"count": self.count, "mean": self.mean, "m2": self.m2}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`."""
        self.count, self.mean, self.m2 = int(state["count"]), float(state["mean"]), float(state["m2"])


# --- the learner plumbing PPO, A2C and REINFORCE share -----------------------------------------


_TRANSITION_FIELDS = ("obs", "actions", "rewards", "next_obs", "terminated", "truncated")


def transitions_state(transitions: Transitions) -> dict[str, Any]:
    """Transitions as a checkpointable dict of numpy arrays."""
    state: dict[str, Any] = {name: np.asarray(getattr(transitions, name)) for name in _TRANSITION_FIELDS}
    for name in ("legal_mask", "next_legal_mask"):
        if getattr(transitions, name) is not None:
            state[name] = np.asarray(getattr(transitions, name))
    state["info"] = {key: np.asarray(value) for key, value in transitions.info.items()}
    return state


def transitions_from_state(state: dict[str, Any]) -> Transitions:
    """Transitions back from `transitions_state`."""
    return Transitions(
        **{name: np.asarray(state[name]) for name in _TRANSITION_FIELDS},
        legal_mask=np.asarray(state["legal_mask"]) if "legal_mask" in state else None,
        next_legal_mask=np.asarray(state["next_legal_mask"]) if "next_legal_mask" in state else None,
        info={key: np.asarray(value) for key, value in state["info"].items()},
    )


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

    Subclasses decide when there is enough data (`_ready`) and learn from it (`_learn`, which
    also drops what it has used from ``self._data``).
    """

    algorithm = "actor_critic"

    def __init__(self, config: Any, observation_space: spaces.Space, action_space: spaces.Space, seed: int) -> None:
        """Networks initialised from `seed` (the global torch RNG is left untouched), Adam, an empty rollout."""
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
            self.network = ActorCritic(
                self.obs_dim, action_space, config.hidden_sizes, config.activation,
                config.shared_network, config.initial_log_std,
                config.conv_channels, config.conv_input_shape,
            )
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
        if self.network.convolutional:
            return ActorCriticPolicy(
                [], self.network.activation, self.observation_space, self.action_space, log_std, explore,
                module=self.network.actor_module(),
            )
        return ActorCriticPolicy(
            self.network.actor_layers(), self.network.activation, self.observation_space, self.action_space,
            log_std, explore,
        )

    def observe(self, transitions: Transitions) -> None:
        """Check and store a batch; `update` learns once there is enough."""
        if not len(transitions):
            return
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
        self._rollout.append(transitions)
        self._stored_rows += n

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

    # --- what subclasses implement -----------------------------------------------------------

    def _ready(self) -> bool:
        raise NotImplementedError

    def _learn(self) -> dict[str, float]:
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
        """Actions as the network's distributions take them: indices from 0 `[B]`, or flat floats `[B, D]`."""
        actions = np.asarray(actions)
        if self.discrete:
            return torch.from_numpy(actions.astype(np.int64) - int(self.action_space.start))
        return torch.from_numpy(np.ascontiguousarray(actions.reshape(len(actions), -1), dtype=np.float32))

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
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        max_norm = self.config.max_grad_norm
        norm = nn.utils.clip_grad_norm_(self._parameters, math.inf if max_norm is None else max_norm, foreach=True)
        self.optimizer.step()
        return float(norm)

    def estimate(self, transitions: Transitions, gae_lambda: float) -> Estimates:
        """log π(a|s), V(s), V(s'), GAE advantages and returns of `transitions` under the current network (A13.172).

        GAE runs backwards along each (environment copy, agent) stream (`marl.buffers.gae`):
        termination bootstraps from nothing, truncation and the stream's last stored row from
        V(next_obs). With ``gae_lambda`` 1 the advantage of a row is the n-step return to the end
        of its stream's data (bootstrapped there) minus V(s): A2C's estimate (A13.174).
        """
        with torch.no_grad():
            log_probs, _, raw_values = self.network.evaluate(
                self.encode(transitions.obs), self.action_tensor(transitions.actions),
                self.mask_tensor(transitions.legal_mask),
            )
            raw_next = self.network.value(self.encode(transitions.next_obs))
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
        if self.discrete:
            return {}
        return {"charts/action_std": float(self.network.log_std.detach().exp().mean())}


# --- PPO -------------------------------------------------------------------------------------


class PPO(ActorCriticLearner):
    """Proximal Policy Optimization (A13.179) for Discrete (masked) and Box actions; see the module docstring."""

    algorithm = "ppo"

    def __init__(self, config: PPOConfig, observation_space: spaces.Space, action_space: spaces.Space, seed: int) -> None:
        """A PPO learner for one agent with the given spaces; `seed` fixes the initial weights and minibatch order."""
        if not isinstance(config, PPOConfig):
            raise ConfigError(f"PPO needs a PPOConfig, got {type(config).__name__}")
        super().__init__(config, observation_space, action_space, seed)

    def _ready(self) -> bool:
        return self._stored_rows >= self.config.rollout_steps

    def _learn(self) -> dict[str, float]:
        config = self.config
        data = self._stored()
        # Steps 1-4: π_old, V_old, δ, GAE and the critic targets y = Â + V_old, from the pre-update network.
        estimates = self.estimate(data, config.gae_lambda)
        # Step 5: the dataset, as tensors indexed by minibatch.
        obs = self.encode(data.obs)
        actions = self.action_tensor(data.actions)
        masks = self.mask_tensor(data.legal_mask)
        old_log_probs = torch.from_numpy(estimates.log_probs).float()
        # The value clip bounds how far the critic's own output moves, so V_old is its raw output
        # (standardised units when values are normalised), as are the targets.
        old_values = torch.from_numpy(estimates.raw_values).float()
        targets = torch.from_numpy(np.asarray(self.value_targets(estimates.returns))).float()
        advantages = torch.from_numpy(estimates.advantages).float()

        learning_rate = config.learning_rate
        if config.lr_anneal_steps is not None:
            learning_rate *= max(0.0, 1.0 - self.num_transitions / config.lr_anneal_steps)
        for group in self.optimizer.param_groups:
            group["lr"] = learning_rate

        totals = {"policy": 0.0, "value": 0.0, "entropy": 0.0, "kl": 0.0, "clip": 0.0, "norm": 0.0}
        steps, epochs, stopped = 0, 0, False
        value_clip = config.value_clip_coef if config.clip_value_loss else None
        n = len(data)
        # Step 6: n_epochs passes over the dataset in random minibatches of B.
        for _ in range(config.num_epochs):
            order = torch.from_numpy(self.rng.permutation(n))
            for start in range(0, n, config.minibatch_size):
                idx = order[start : start + config.minibatch_size]
                log_probs, entropy, values = self.network.evaluate(
                    obs[idx], actions[idx], None if masks is None else masks[idx]
                )
                log_ratio = log_probs - old_log_probs[idx]
                with torch.no_grad():
                    # k3 estimator of KL(π_old ‖ π_θ): unbiased and never negative.
                    approx_kl = float(((log_ratio.exp() - 1.0) - log_ratio).mean())
                if config.target_kl is not None and approx_kl > config.target_kl:
                    stopped = True  # this minibatch would take the policy too far: no step from it or after it
                    break
                # 6.1 critic: the clipped value loss (A13.178).
                value_loss = clipped_value_loss(values, old_values[idx], targets[idx], value_clip)
                # 6.2 advantages standardised within the minibatch.
                batch_advantages = advantages[idx]
                if config.normalize_advantages:
                    batch_advantages = normalize_advantages(batch_advantages)
                # 6.3 actor: the clipped surrogate (A13.177), with the entropy bonus; one combined step.
                policy_loss, clip_fraction = clipped_surrogate_loss(
                    log_probs, old_log_probs[idx], batch_advantages, config.clip_coef
                )
                entropy_mean = entropy.mean()
                loss = policy_loss + config.value_coef * value_loss - config.entropy_coef * entropy_mean
                totals["norm"] += self.gradient_step(loss)
                totals["policy"] += float(policy_loss.detach())
                totals["value"] += float(value_loss.detach())
                totals["entropy"] += float(entropy_mean.detach())
                totals["kl"] += approx_kl
                totals["clip"] += float(clip_fraction)
                steps += 1
            if stopped:
                break
            epochs += 1

        self.num_transitions += n
        self._data = []  # on-policy: the rollout is spent
        mean = {key: value / max(steps, 1) for key, value in totals.items()}
        return {
            "losses/policy": mean["policy"],
            "losses/value": mean["value"],
            "losses/entropy": mean["entropy"],
            "charts/approx_kl": mean["kl"],
            "charts/clip_fraction": mean["clip"],
            "charts/grad_norm": mean["norm"],
            "charts/explained_variance": explained_variance(estimates.values, estimates.returns),
            "charts/learning_rate": learning_rate,
            "charts/epochs": float(epochs),
            "charts/minibatch_steps": float(steps),
            "charts/early_stopped": float(stopped),
            "charts/rollout_size": float(n),
            **self._std_metrics(),
        }
