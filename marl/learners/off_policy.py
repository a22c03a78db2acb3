"""The off-policy actor-critic kit: what DDPG (A13.184), TD3 (A13.185) and SAC (A13.193) share, and MADDPG / QMIX reuse.

`OffPolicyLearner` is the `marl.core.Learner` protocol around an algorithm's gradient step; an
algorithm file (`marl.learners.ddpg`, `td3`, `sac`) adds its config fields, its networks and
``update_step``. The rest of this module is the parts they are built from.

Actions. The actors act in the unit box [-1, 1]^d; `ActionScaling` maps the unit box affinely
onto the env's Box [low, high] (the bounds must be finite). The critics and the targets work in
the unit box too — stored env actions are mapped back before training — so every noise scale
(DDPG's and TD3's ``exploration_noise``, TD3's ``target_policy_noise`` and ``noise_clip``) is a
fraction of the half-range (high − low) / 2, whatever the env's units. Discrete actions (SAC)
are trained on as 0-based indices.

Exploration noise (A13.183). ``noise_type="gaussian"``: a fresh ε ~ N(0, σ²) per action.
``noise_type="ou"``: the discretised Ornstein–Uhlenbeck process n ← n + θ(μ − n) + σ ε with
μ = 0 (exploration should not push the actor one way), which is A13.184's ε ← αε + ε̂ with
α = 1 − θ; it starts at n = 0 (A13.184, "Initialization"). All noise is drawn from the rng handed
to ``act``, so the collector's generator decides it. OU is stateful per env stream, and a policy
snapshot is otherwise frozen, so: the process state is kept by the learner and *shared by
reference* with the exploring snapshots it hands out (the one mutable thing in them); row i of an
``act`` batch is stream i (`marl.collector.VectorCollector` gives one row per env copy, in copy
order, to a one-agent policy); a stream's process restarts at 0 when `observe` sees that
stream's episode end (``info["env_index"]`` of a terminated or truncated row; all streams when
that info is absent) and every stream restarts when the batch size changes. With a loop that
collects one step per `observe`, as off-policy loops do, each episode starts its own OU path.
The state is part of `state_dict`.

When it learns (`ReplaySchedule`). `update` is called after every `observe`. For the first
``learning_starts`` env steps (transitions observed) the exploring policy acts uniformly at
random over the action space and nothing is learned; after that every ``train_frequency`` env
steps buy ``gradient_steps`` gradient steps, run by the next `update`, each on a fresh uniform
minibatch of ``batch_size`` transitions from the replay buffer D. `update` returns {} when it
ran none.

Bootstrapping (`bootstrap_weights`). y = r + γ (1 − terminated) V(s'): a terminated row
bootstraps from nothing, a truncated one (a time limit) from its ``next_obs`` like any other row.
Rows of n-step transitions (`marl.buffers.NStepAccumulator`) carry ``info["discount"]`` = γ^m,
used instead of γ.

Randomness (`seeded_generators`). The ``seed`` argument gives three independent generators:
weight initialisation, noise inside gradient steps (TD3's smoothing, SAC's reparameterised
samples, MADDPG's Gumbel noise) and replay sampling. Networks draw their initial weights from
the first in the order they are built; torch's global RNG is never used.

State (`learner_state`). Networks, targets and optimisers by name, the replay buffer with its
generator's state, the update generator and an ``extra`` mapping of counters (and the OU state).
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from marl.buffers import DISCOUNT, ENV_INDEX, ReplayBuffer
from marl.core import Policy, Transitions
from marl.errors import CheckpointError, ConfigError
from marl.networks import encode_obs, mlp, obs_size
from marl.play import UniformRandomPolicy

__all__ = [
    "AT_LEAST_ONE",
    "FINITE",
    "LEFT_OPEN_UNIT",
    "NON_NEGATIVE",
    "NOISE_TYPES",
    "POSITIVE",
    "UNIT_INTERVAL",
    "ActionScaling",
    "Critic",
    "DeterministicActor",
    "DeterministicPolicy",
    "ExplorationConfig",
    "ExplorationNoise",
    "FrozenMLP",
    "OffPolicyConfig",
    "OffPolicyLearner",
    "ReplaySchedule",
    "TensorBatch",
    "adam",
    "bootstrap_weights",
    "build_mlp",
    "check_actions",
    "check_config",
    "check_seed",
    "frozen_copy",
    "learner_state",
    "load_learner_state",
    "mean_metrics",
    "polyak_update",
    "seeded_generators",
    "tensor_batch",
    "torch_generator",
]

NOISE_TYPES = ("gaussian", "ou")

# Field metadata (`marl.schema`) of the bounds the off-policy configs use.
AT_LEAST_ONE = {"min": 1}  # counts and sizes
NON_NEGATIVE = {"min": 0, "max": math.inf, "exclusive_max": True}  # [0, ∞)
POSITIVE = {"min": 0.0, "exclusive_min": True, "max": math.inf, "exclusive_max": True}  # (0, ∞): rates, scales
UNIT_INTERVAL = {"min": 0.0, "max": 1.0}  # [0, 1]: γ, probabilities
LEFT_OPEN_UNIT = {"min": 0.0, "exclusive_min": True, "max": 1.0}  # (0, 1]: τ, mean reversion
FINITE = {"min": -math.inf, "exclusive_min": True, "max": math.inf, "exclusive_max": True}  # any finite number


# --- config --------------------------------------------------------------------------------------


@dataclass
class OffPolicyConfig:
    """The fields every off-policy actor-critic has: replay, the learning schedule, γ, τ, learning rates, network sizes."""

    buffer_size: int = field(default=1_000_000, metadata=AT_LEAST_ONE)  # replay capacity |D|
    batch_size: int = field(default=256, metadata=AT_LEAST_ONE)  # B
    learning_starts: int = field(default=1_000, metadata=NON_NEGATIVE)  # env steps of uniform-random actions first
    train_frequency: int = field(default=1, metadata=AT_LEAST_ONE)  # env steps per training round
    gradient_steps: int = field(default=1, metadata=AT_LEAST_ONE)  # gradient steps per training round
    gamma: float = field(default=0.99, metadata=UNIT_INTERVAL)  # discount γ
    tau: float = field(default=0.005, metadata=LEFT_OPEN_UNIT)  # soft update coefficient (β of A13.184, τ of A13.193)
    actor_learning_rate: float = field(default=3e-4, metadata=POSITIVE)
    critic_learning_rate: float = field(default=3e-4, metadata=POSITIVE)  # one Adam over all critics
    hidden_sizes: tuple[int, ...] = field(default=(256, 256), metadata=AT_LEAST_ONE)  # of the actor and of each critic


@dataclass
class ExplorationConfig(OffPolicyConfig):
    """The off-policy fields plus the exploration noise of a deterministic actor (`ExplorationNoise`, A13.183)."""

    noise_type: str = field(default="gaussian", metadata={"choices": NOISE_TYPES})  # fresh N(0, σ²), or "ou"
    exploration_noise: float = field(default=0.1, metadata=NON_NEGATIVE)  # σ, a fraction of the action half-range
    ou_theta: float = field(default=0.15, metadata=LEFT_OPEN_UNIT)  # θ, OU mean reversion per step (noise_type "ou")


def check_config(learner: str, config: Any, config_class: type) -> None:
    """ConfigError unless `config` is a `config_class`, the config the constructor of `learner` takes."""
    if not isinstance(config, config_class):
        raise ConfigError(f"{learner} needs a {config_class.__name__}, got {type(config).__name__}")


# --- seeding, networks, targets -------------------------------------------------------------------


def check_seed(seed: Any) -> int:
    """`seed` as an int, or a ConfigError unless it is a non-negative int."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be a non-negative int, got {seed!r}")
    return int(seed)


def torch_generator(seed_sequence: np.random.SeedSequence) -> torch.Generator:
    """A CPU torch.Generator seeded from a numpy SeedSequence."""
    return torch.Generator().manual_seed(int(seed_sequence.generate_state(1, np.uint64)[0] >> np.uint64(1)))


def seeded_generators(seed: int) -> tuple[torch.Generator, torch.Generator, np.random.Generator]:
    """Independent generators drawn from `seed`: (network initialisation, noise inside updates, replay sampling)."""
    init, update, replay = np.random.SeedSequence(check_seed(seed)).spawn(3)
    return torch_generator(init), torch_generator(update), np.random.default_rng(replay)


def build_mlp(input_dim: int, output_dim: int, hidden_sizes: Sequence[int], generator: torch.Generator) -> nn.Sequential:
    """A ReLU MLP [input, *hidden, output], initialised from `generator` with torch's default nn.Linear scheme."""
    # mlp() draws its initial weights from torch's global RNG; fork it so building a learner leaves
    # the global state alone, then redraw every weight from our own generator.
    with torch.random.fork_rng(devices=[]):
        net = mlp([input_dim, *hidden_sizes, output_dim], nn.ReLU, orthogonal=False)
    for layer in net:
        if isinstance(layer, nn.Linear):
            # nn.Linear.reset_parameters, drawing from `generator`.
            nn.init.kaiming_uniform_(layer.weight, a=math.sqrt(5.0), generator=generator)
            bound = 1.0 / math.sqrt(layer.in_features)
            nn.init.uniform_(layer.bias, -bound, bound, generator=generator)
    return net


class DeterministicActor(nn.Module):
    """π_ω(s) in the unit box [-1, 1]^d: a ReLU MLP followed by tanh (A13.184, A13.185)."""

    def __init__(self, obs_dim: int, action_dim: int, hidden_sizes: Sequence[int], generator: torch.Generator) -> None:
        """An actor for `obs_dim` observations and `action_dim` actions."""
        super().__init__()
        self.net = build_mlp(obs_dim, action_dim, hidden_sizes, generator)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Unit-box actions `[B, d]`."""
        return torch.tanh(self.net(obs))


class Critic(nn.Module):
    """Q_θ(s, a) of a unit-box action: a ReLU MLP over the concatenated observation and action."""

    def __init__(self, obs_dim: int, action_dim: int, hidden_sizes: Sequence[int], generator: torch.Generator) -> None:
        """A critic for `obs_dim` observations and `action_dim` actions."""
        super().__init__()
        self.net = build_mlp(obs_dim + action_dim, 1, hidden_sizes, generator)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q-values `[B]`."""
        return self.net(torch.cat([obs, action], dim=-1)).squeeze(-1)


def frozen_copy(module: nn.Module) -> nn.Module:
    """A copy of `module` that takes no gradients (a target network)."""
    clone = copy.deepcopy(module)
    clone.requires_grad_(False)
    return clone


class FrozenMLP:
    """A copy of a `build_mlp` network's weights, evaluated without autograd: the network inside a policy snapshot."""

    def __init__(self, net: nn.Sequential) -> None:
        """Clone the weights of `net` (Linear and ReLU layers)."""
        # Cloning a few tensors costs microseconds where deep-copying a Module costs a millisecond,
        # and loops call policy() once per environment step.
        self.layers: list[tuple[torch.Tensor, torch.Tensor] | None] = []
        for layer in net:
            if isinstance(layer, nn.Linear):
                self.layers.append((layer.weight.detach().clone(), layer.bias.detach().clone()))
            elif isinstance(layer, nn.ReLU):
                self.layers.append(None)
            else:
                raise ConfigError(f"FrozenMLP copies Linear and ReLU layers only, not {type(layer).__name__}")

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """The network's output for input `x` `[B, in]`."""
        expected = self.layers[0][0].shape[1]  # type: ignore[index]
        if x.shape[-1] != expected:
            raise ConfigError(f"observations have {x.shape[-1]} features; the policy takes {expected}")
        with torch.no_grad():
            for layer in self.layers:
                x = F.relu(x) if layer is None else F.linear(x, *layer)
        return x


def adam(parameters: Any, learning_rate: float) -> torch.optim.Adam:
    """Adam over `parameters` with the fused kernel, which steps faster on CPU than the per-tensor loop."""
    return torch.optim.Adam(parameters, lr=learning_rate, fused=True)


def polyak_update(online: nn.Module, target: nn.Module, tau: float) -> None:
    """Soft target update θ' ← (1 − τ) θ' + τ θ (A13.184 step 9, A13.185 step 7, A13.193 step 8)."""
    with torch.no_grad():
        torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), tau)


# --- actions and exploration ----------------------------------------------------------------------


class ActionScaling:
    """The affine map between the unit box [-1, 1]^d and an env's Box [low, high] (finite bounds)."""

    def __init__(self, space: Any) -> None:
        """The map for a gymnasium Box `space`."""
        if not isinstance(space, spaces.Box):
            raise ConfigError(f"this learner needs a Box action space, got {space}")
        low = np.asarray(space.low, dtype=np.float64).reshape(-1)
        high = np.asarray(space.high, dtype=np.float64).reshape(-1)
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))) or np.any(high <= low):
            raise ConfigError(f"the Box action space needs finite bounds with low < high, got {space}")
        self.shape = tuple(space.shape)
        self.dtype = space.dtype
        self.dim = int(low.size)
        self.low, self.high = low, high
        self.center = (high + low) / 2.0
        self.half = (high - low) / 2.0

    def to_env(self, unit: np.ndarray) -> np.ndarray:
        """Env actions `[B, *shape]` in the space's dtype for unit-box actions `[B, d]`, clipped to [low, high]."""
        actions = np.clip(self.center + self.half * np.asarray(unit, dtype=np.float64), self.low, self.high)
        return actions.reshape(len(actions), *self.shape).astype(self.dtype)

    def to_unit(self, actions: np.ndarray) -> np.ndarray:
        """Unit-box float32 actions `[B, d]` for env actions `[B, *shape]`."""
        flat = np.asarray(actions, dtype=np.float64).reshape(len(actions), self.dim)
        return ((flat - self.center) / self.half).astype(np.float32)


class ExplorationNoise:
    """Gaussian or Ornstein–Uhlenbeck action noise in the unit box (A13.183; see the module docstring for OU streams)."""

    def __init__(self, kind: str, sigma: float, theta: float, action_dim: int) -> None:
        """Noise of `kind` ("gaussian" or "ou") with scale σ and OU mean reversion θ, for `action_dim` actions."""
        if kind not in NOISE_TYPES:
            raise ConfigError(f"noise_type must be one of {NOISE_TYPES}, got {kind!r}")
        self.kind = kind
        self.sigma = float(sigma)
        self.theta = float(theta)
        self.action_dim = int(action_dim)
        self.state = np.zeros((0, self.action_dim))  # the OU process n, one row per stream

    def sample(self, batch: int, rng: np.random.Generator) -> np.ndarray:
        """Noise `[batch, d]` for one act call; OU advances each stream's process one step."""
        if self.kind == "gaussian":
            return self.sigma * rng.standard_normal((batch, self.action_dim))
        if self.state.shape[0] != batch:
            self.state = np.zeros((batch, self.action_dim))  # a different set of streams: start afresh
        # A13.183: n_{t+1} = n_t + θ (μ − n_t) + σ ε_t with μ = 0.
        self.state = self.state - self.theta * self.state + self.sigma * rng.standard_normal((batch, self.action_dim))
        return self.state.copy()

    def end_streams(self, transitions: Transitions) -> None:
        """Restart the OU process of every stream whose episode ended in `transitions`."""
        if self.kind != "ou" or not len(transitions) or not self.state.shape[0]:
            return
        ended = np.asarray(transitions.terminated, dtype=bool) | np.asarray(transitions.truncated, dtype=bool)
        if not ended.any():
            return
        if ENV_INDEX not in transitions.info:
            self.state[:] = 0.0
            return
        streams = np.asarray(transitions.info[ENV_INDEX], dtype=np.int64)[ended]
        self.state[streams[streams < self.state.shape[0]]] = 0.0

    def state_dict(self) -> dict[str, Any]:
        """The OU process state."""
        return {"state": self.state.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`."""
        array = np.asarray(state["state"], dtype=np.float64)
        if array.ndim != 2 or array.shape[1] != self.action_dim:
            raise CheckpointError(f"noise state has shape {array.shape}, expected [streams, {self.action_dim}]")
        self.state = array.copy()


class DeterministicPolicy:
    """A frozen deterministic actor as a Policy: numpy in, env-space actions out, plus optional exploration noise."""

    def __init__(self, actor: DeterministicActor, observation_space: Any, scaling: ActionScaling, noise: ExplorationNoise | None) -> None:
        """Snapshot `actor`'s weights; add `noise` (shared with the learner, see the module docstring) when given."""
        self.net = FrozenMLP(actor.net)
        self.observation_space = observation_space
        self.scaling = scaling
        self.noise = noise

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """Actions `[B, *shape]`: π(s), plus noise drawn from `rng` when exploring, clipped to the box (A13.184 steps 1–2)."""
        if legal_mask is not None:
            raise ConfigError("a continuous-action policy takes no action mask")
        raw = self.net(torch.from_numpy(encode_obs(obs, self.observation_space)))
        unit = np.tanh(raw.numpy().astype(np.float64))  # DeterministicActor's tanh
        if self.noise is not None:
            unit = np.clip(unit + self.noise.sample(len(unit), rng), -1.0, 1.0)
        return self.scaling.to_env(unit)


def check_actions(transitions: Transitions, action_space: Any) -> None:
    """Reject actions that do not fit `action_space` (a Box's shape, or a Discrete's integer range)."""
    actions = np.asarray(transitions.actions)
    n = len(transitions)
    if isinstance(action_space, spaces.Box):
        if actions.shape != (n, *action_space.shape):
            raise ConfigError(f"actions have shape {actions.shape}, the Box action space needs {(n, *action_space.shape)}")
        if not np.all(np.isfinite(actions)):
            raise ConfigError("actions must be finite")
    elif isinstance(action_space, spaces.Discrete):
        if actions.shape != (n,) or not np.issubdtype(actions.dtype, np.integer):
            raise ConfigError(f"discrete actions must be integers [B], got {actions.dtype} {actions.shape}")
        start = int(action_space.start)
        if n and (actions.min() < start or actions.max() >= start + int(action_space.n)):
            raise ConfigError(f"actions must lie in [{start}, {start + int(action_space.n)}), got {actions.min()}..{actions.max()}")
    else:
        raise ConfigError(f"unsupported action space {action_space}")


# --- replay and batches ---------------------------------------------------------------------------


class ReplaySchedule:
    """The replay buffer (A13.128) and the when-to-learn counters: learning_starts, train_frequency, gradient_steps."""

    def __init__(self, config: Any, rng: np.random.Generator) -> None:
        """Read the schedule from a checked off-policy config; sample with `rng`."""
        self.buffer = ReplayBuffer(config.buffer_size)
        self.batch_size = config.batch_size
        self.learning_starts = config.learning_starts
        self.train_frequency = config.train_frequency
        self.gradient_steps = config.gradient_steps
        self.rng = rng
        self.env_steps = 0  # transitions observed
        self._credit = 0  # env steps since learning began that have not yet bought gradient steps

    @property
    def warming_up(self) -> bool:
        """True while fewer than ``learning_starts`` env steps have been observed (act at random, learn nothing)."""
        return self.env_steps < self.learning_starts

    def add(self, transitions: Transitions) -> None:
        """Store a batch and count its env steps (only those past ``learning_starts`` earn training)."""
        n = len(transitions)
        if not n:
            return
        self.buffer.add(transitions)
        before, self.env_steps = self.env_steps, self.env_steps + n
        self._credit += max(0, self.env_steps - max(before, self.learning_starts))

    def add_relabeled(self, transitions: Transitions) -> None:
        """Store rows that are not env steps (hindsight goals): no env step counted, no training earned."""
        if len(transitions):
            self.buffer.add(transitions)

    def due(self) -> int:
        """Gradient steps earned since the last call (``gradient_steps`` per ``train_frequency`` env steps)."""
        rounds, self._credit = divmod(self._credit, self.train_frequency)
        return rounds * self.gradient_steps

    def sample(self) -> Transitions:
        """A uniform minibatch of ``batch_size`` transitions (A13.184 step 5)."""
        return self.buffer.sample(self.batch_size, self.rng)

    def state_dict(self) -> dict[str, Any]:
        """The buffer, the sampling generator's state and the counters."""
        return {
            "buffer": self.buffer.state_dict(),
            "rng": copy.deepcopy(self.rng.bit_generator.state),
            "env_steps": self.env_steps,
            "credit": self._credit,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`."""
        self.buffer.load_state_dict(state["buffer"])
        self.rng.bit_generator.state = copy.deepcopy(state["rng"])
        self.env_steps = int(state["env_steps"])
        self._credit = int(state["credit"])


def bootstrap_weights(transitions: Transitions, gamma: float) -> np.ndarray:
    """float32 `[B]` bootstrap factor: γ (n-step: γ^m) where the episode goes on or was truncated, 0 where it terminated."""
    n = len(transitions)
    discount = np.asarray(transitions.info.get(DISCOUNT, np.full(n, gamma)), dtype=np.float64)
    return (discount * ~np.asarray(transitions.terminated, dtype=bool)).astype(np.float32)


@dataclass
class TensorBatch:
    """A replay minibatch as tensors: unit-box (or index) actions, and γ(1 − terminated) as `bootstrap`."""

    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    bootstrap: torch.Tensor
    legal_mask: torch.Tensor | None = None
    next_legal_mask: torch.Tensor | None = None


def tensor_batch(transitions: Transitions, observation_space: Any, obs_dim: int, gamma: float, actions: np.ndarray) -> TensorBatch:
    """`transitions` as a TensorBatch, with `actions` already in the learner's form (unit box or indices)."""
    obs = encode_obs(transitions.obs, observation_space)
    next_obs = encode_obs(transitions.next_obs, observation_space)
    if obs.shape[1] != obs_dim:
        raise ConfigError(f"observations have {obs.shape[1]} features; the networks take {obs_dim}")

    def mask(value: np.ndarray | None) -> torch.Tensor | None:
        return None if value is None else torch.from_numpy(np.asarray(value).astype(bool))

    return TensorBatch(
        obs=torch.from_numpy(obs),
        actions=torch.from_numpy(np.asarray(actions)),
        rewards=torch.from_numpy(np.asarray(transitions.rewards, dtype=np.float32)),
        next_obs=torch.from_numpy(next_obs),
        bootstrap=torch.from_numpy(bootstrap_weights(transitions, gamma)),
        legal_mask=mask(transitions.legal_mask),
        next_legal_mask=mask(transitions.next_legal_mask),
    )


def mean_metrics(steps: list[dict[str, float]]) -> dict[str, float]:
    """Each metric averaged over the gradient steps that reported it."""
    sums: dict[str, list[float]] = {}
    for metrics in steps:
        for key, value in metrics.items():
            sums.setdefault(key, []).append(value)
    return {key: float(np.mean(values)) for key, values in sums.items()}


# --- state dicts ----------------------------------------------------------------------------------


def learner_state(
    algorithm: str, config: Any, modules: dict[str, nn.Module], optimizers: dict[str, torch.optim.Optimizer],
    replay: ReplaySchedule, generator: torch.Generator, extra: dict[str, Any],
) -> dict[str, Any]:
    """A learner's full state as copies: networks, targets, optimisers, replay, RNG states and `extra` counters."""
    return {
        "algorithm": algorithm,
        "config": asdict(config),
        "modules": {name: {k: v.detach().clone() for k, v in m.state_dict().items()} for name, m in modules.items()},
        # Deep copies: an optimiser's state_dict shares its moment tensors, which training updates in place.
        "optimizers": {name: copy.deepcopy(opt.state_dict()) for name, opt in optimizers.items()},
        "replay": replay.state_dict(),
        "torch_rng": generator.get_state(),
        "extra": copy.deepcopy(extra),
    }


def load_learner_state(
    state: dict[str, Any], algorithm: str, modules: dict[str, nn.Module], optimizers: dict[str, torch.optim.Optimizer],
    replay: ReplaySchedule, generator: torch.Generator,
) -> dict[str, Any]:
    """Restore what `learner_state` saved into the given objects; returns the `extra` entries (CheckpointError on a misfit)."""
    try:
        saved = state["algorithm"]
        if saved != algorithm:
            raise CheckpointError(f"state is from a {saved} learner, this is {algorithm}")
        for name, module in modules.items():
            module.load_state_dict(state["modules"][name])
        for name, optimizer in optimizers.items():
            optimizer.load_state_dict(copy.deepcopy(state["optimizers"][name]))
        replay.load_state_dict(state["replay"])
        generator.set_state(torch.as_tensor(state["torch_rng"], dtype=torch.uint8).clone())
        return copy.deepcopy(state["extra"])
    except CheckpointError:
        raise
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise CheckpointError(f"{algorithm} learner state is malformed: {first}") from None


# --- the learner protocol -------------------------------------------------------------------------


class OffPolicyLearner:
    """The `marl.core.Learner` protocol of an off-policy actor-critic for one agent, around its ``update_step``.

    A subclass names its ``algorithm`` and ``config_class``, builds its networks in ``__init__``
    after ``super().__init__`` (drawing initial weights from ``self.init_generator``), lists
    the networks and optimisers its state holds (``state_modules``: attribute names;
    ``state_optimizers``: ``name`` for the attribute ``name_optimizer``), and defines
    ``snapshot`` (the policy it acts with once learning has started) and ``update_step`` (one
    gradient step on a `TensorBatch`, returning its metrics).
    """

    algorithm = "off_policy"
    config_class: type = OffPolicyConfig
    state_modules: tuple[str, ...] = ()
    state_optimizers: tuple[str, ...] = ()
    scaling: ActionScaling | None = None  # Box actions: the unit-box map
    noise: ExplorationNoise | None = None  # learners that add exploration noise to a deterministic actor

    def __init__(self, config: Any, observation_space: Any, action_space: Any, seed: int) -> None:
        """Check `config`, seed the generators (`seeded_generators`) and open the replay buffer D."""
        check_config(type(self).__name__, config, self.config_class)
        self.config = config
        self.observation_space = observation_space
        self.action_space = action_space
        self.obs_dim = obs_size(observation_space)
        self.init_generator, self.generator, replay_rng = seeded_generators(seed)
        self.replay = ReplaySchedule(config, replay_rng)
        self.num_gradient_steps = 0

    def snapshot(self, explore: bool) -> Policy:
        """The learned policy as a frozen snapshot: exploring (with its noise or sampling) or greedy."""
        raise NotImplementedError

    def update_step(self, batch: TensorBatch) -> dict[str, float]:
        """One gradient step of the algorithm on a minibatch; its metrics."""
        raise NotImplementedError

    def policy(self, explore: bool = True) -> Policy:
        """The exploring policy (uniform random before ``learning_starts``) or the greedy one, as a frozen snapshot."""
        if explore and self.replay.warming_up:
            return UniformRandomPolicy(self.action_space)
        return self.snapshot(explore)

    def observe(self, transitions: Transitions) -> None:
        """Store a batch in the replay buffer D and restart the exploration noise of the streams whose episode ended."""
        check_actions(transitions, self.action_space)
        self.replay.add(transitions)
        if self.noise is not None:
            self.noise.end_streams(transitions)

    def observe_relabeled(self, transitions: Transitions) -> None:
        """Store rows that are not env steps (hindsight goals, `marl.learners.her`): the training clock stays."""
        check_actions(transitions, self.action_space)
        self.replay.add_relabeled(transitions)

    def update(self) -> dict[str, float]:
        """Run the gradient steps due now, each on a fresh minibatch from D; metrics averaged over them, {} if none."""
        steps = self.replay.due()
        return mean_metrics([self.update_step(self.batch(self.replay.sample())) for _ in range(steps)])

    def batch(self, transitions: Transitions) -> TensorBatch:
        """A replay sample as tensors, actions as the networks take them: unit box (Box) or 0-based indices (Discrete)."""
        if isinstance(self.action_space, spaces.Discrete):
            actions = np.asarray(transitions.actions, dtype=np.int64) - int(self.action_space.start)
        else:
            assert self.scaling is not None
            actions = self.scaling.to_unit(transitions.actions)
        return tensor_batch(transitions, self.observation_space, self.obs_dim, self.config.gamma, actions)

    # --- state -------------------------------------------------------------------------------------

    def parts(self) -> tuple[dict[str, nn.Module], dict[str, torch.optim.Optimizer]]:
        """The networks and the optimisers the state holds, by their names in it."""
        modules = {name: getattr(self, name) for name in self.state_modules}
        return modules, {name: getattr(self, f"{name}_optimizer") for name in self.state_optimizers}

    def extra_state(self) -> dict[str, Any]:
        """What the state keeps beside networks, optimisers and replay: the counters and the OU noise state."""
        extra: dict[str, Any] = {"num_gradient_steps": self.num_gradient_steps}
        if self.noise is not None:
            extra["noise"] = self.noise.state_dict()
        return extra

    def load_extra_state(self, extra: dict[str, Any]) -> None:
        """Restore what `extra_state` saved."""
        self.num_gradient_steps = int(extra["num_gradient_steps"])
        if self.noise is not None:
            self.noise.load_state_dict(extra["noise"])

    def state_dict(self) -> dict[str, Any]:
        """Networks, targets, optimisers, replay buffer, RNG states and `extra_state` (`learner_state`)."""
        modules, optimizers = self.parts()
        return learner_state(self.algorithm, self.config, modules, optimizers, self.replay, self.generator, self.extra_state())

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()` (CheckpointError if it was saved by a different kind or shape of learner)."""
        modules, optimizers = self.parts()
        extra = load_learner_state(state, self.algorithm, modules, optimizers, self.replay, self.generator)
        try:
            self.load_extra_state(extra)
        except (KeyError, TypeError, ValueError, RuntimeError) as error:
            raise CheckpointError(f"{self.algorithm} learner state is malformed: {error}") from None
