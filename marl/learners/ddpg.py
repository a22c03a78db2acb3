"""Deep Deterministic Policy Gradient, DDPG (A13.184), with Gaussian or Ornstein–Uhlenbeck noise (A13.183).

DDPG learns a deterministic actor π_ω(s) and a critic Q_θ(s, a) off-policy from a replay buffer,
with Polyak-averaged target networks. A13.184's steps 1–4 (noise, act, execute, store) are
``policy(explore=True)``, the collector and `DDPG.observe`; step 5 (sample a minibatch) is
`DDPG.update`, and steps 6–9 (target, critic step, actor step, soft update) are
`DDPG._gradient_step`, in that order.

Actions. The actor ends in tanh, so it acts in the unit box [-1, 1]^d; `ActionScaling` maps the
unit box affinely onto the env's Box [low, high] (the bounds must be finite). The critic and the
targets work in the unit box too — stored env actions are mapped back before training — so every
noise scale (``exploration_noise`` here, TD3's ``target_policy_noise`` and ``noise_clip``) is a
fraction of the half-range (high − low) / 2, whatever the env's units.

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

When it learns. `update` is called after every `observe`. For the first ``learning_starts`` env
steps (transitions observed) the exploring policy acts uniformly at random over the box and
nothing is learned; after that every ``train_frequency`` env steps buy ``gradient_steps``
gradient steps, run by the next `update`. `update` returns {} when it ran none.

Bootstrapping. y = r + γ (1 − terminated) Q_θ'(s', π_ω'(s')): a terminated row bootstraps from
nothing, a truncated one (a time limit) from its ``next_obs`` like any other row. Rows of n-step
transitions (`marl.buffers.NStepAccumulator`) carry ``info["discount"]`` = γ^m, used instead of γ.

Shared parts. What DDPG, TD3 (`marl.learners.td3`) and SAC (`marl.learners.sac`) do identically
lives here and is imported by the other two: config checks, seeding, the ReLU MLP and the Q(s, a)
critic, the Polyak update, `ActionScaling`, `ExplorationNoise`, the deterministic-actor snapshot,
the replay schedule, batches as tensors, metric averaging and the state-dict layout.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass
from typing import Any, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from marl.buffers import DISCOUNT, ENV_INDEX, ReplayBuffer
from marl.core import Transitions, UniformRandomPolicy
from marl.errors import CheckpointError, ConfigError
from marl.networks import encode_obs, mlp, obs_size

__all__ = [
    "ActionScaling",
    "Critic",
    "DDPG",
    "DDPGConfig",
    "DeterministicActor",
    "DeterministicPolicy",
    "ExplorationNoise",
    "ReplaySchedule",
    "FrozenMLP",
    "TensorBatch",
    "adam",
    "bootstrap_weights",
    "build_mlp",
    "check_actions",
    "check_noise_config",
    "check_off_policy_config",
    "frozen_copy",
    "load_learner_state",
    "learner_state",
    "mean_metrics",
    "polyak_update",
    "require_float",
    "require_int",
    "seeded_generators",
    "tensor_batch",
]

NOISE_TYPES = ("gaussian", "ou")


# --- config checks (shared) --------------------------------------------------------------------


def require_int(section: str, name: str, value: Any, minimum: int) -> int:
    """`value` as an int >= `minimum`, or a ConfigError naming ``section.name``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ConfigError(f"{section}.{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


def require_float(
    section: str, name: str, value: Any, low: float = -math.inf, high: float = math.inf, *,
    low_open: bool = False, high_open: bool = False,
) -> float:
    """`value` as a finite float in the interval [low, high] (ends open where asked), or a ConfigError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not math.isfinite(value):
        raise ConfigError(f"{section}.{name} must be a finite number, got {value!r}")
    value = float(value)
    below = value <= low if low_open else value < low
    above = value >= high if high_open else value > high
    if below or above:
        interval = f"{'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
        raise ConfigError(f"{section}.{name} must lie in {interval}, got {value!r}")
    return value


def check_off_policy_config(config: Any, section: str) -> None:
    """Check (and normalise in place) the fields every off-policy learner here has: replay, schedule, γ, τ, rates, sizes."""
    config.buffer_size = require_int(section, "buffer_size", config.buffer_size, 1)
    config.batch_size = require_int(section, "batch_size", config.batch_size, 1)
    config.learning_starts = require_int(section, "learning_starts", config.learning_starts, 0)
    config.train_frequency = require_int(section, "train_frequency", config.train_frequency, 1)
    config.gradient_steps = require_int(section, "gradient_steps", config.gradient_steps, 1)
    config.gamma = require_float(section, "gamma", config.gamma, 0.0, 1.0)
    config.tau = require_float(section, "tau", config.tau, 0.0, 1.0, low_open=True)
    for name in ("actor_learning_rate", "critic_learning_rate"):
        setattr(config, name, require_float(section, name, getattr(config, name), 0.0, low_open=True))
    sizes = config.hidden_sizes
    if isinstance(sizes, (str, bytes)) or not isinstance(sizes, Sequence):
        raise ConfigError(f"{section}.hidden_sizes must be a sequence of positive ints, got {sizes!r}")
    config.hidden_sizes = tuple(require_int(section, "hidden_sizes", size, 1) for size in sizes)


# --- seeding, networks, targets (shared) ----------------------------------------------------------


def seeded_generators(seed: int) -> tuple[torch.Generator, torch.Generator, np.random.Generator]:
    """Independent generators drawn from `seed`: (network initialisation, noise inside updates, replay sampling)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be a non-negative int, got {seed!r}")
    init, update, replay = np.random.SeedSequence(int(seed)).spawn(3)
    init_generator = torch.Generator().manual_seed(int(init.generate_state(1, np.uint64)[0] >> np.uint64(1)))
    update_generator = torch.Generator().manual_seed(int(update.generate_state(1, np.uint64)[0] >> np.uint64(1)))
    return init_generator, update_generator, np.random.default_rng(replay)


def build_mlp(input_dim: int, output_dim: int, hidden_sizes: Sequence[int], generator: torch.Generator) -> nn.Sequential:
    """A ReLU MLP [input, *hidden, output], initialised from `generator` with torch's default nn.Linear scheme."""
    # mlp() draws its initial weights from torch's global RNG; fork it so building a learner leaves
    # the global state alone, then redraw every weight from our own generator.
    with torch.random.fork_rng(devices=[]):
        net = mlp([input_dim, *hidden_sizes, output_dim], nn.ReLU, orthogonal=False)
    for layer in net:
        if isinstance(layer, nn.Linear):
            # nn.Linear.reset_parameters, drawing from `generator`: the init DDPG/TD3/SAC code is tuned for.
            nn.init.kaiming_uniform_(layer.weight, a=math.sqrt(5.0), generator=generator)
            bound = 1.0 / math.sqrt(layer.in_features)
            nn.init.uniform_(layer.bias, -bound, bound, generator=generator)
    return net


class DeterministicActor(nn.Module):
    """π_ω(s) in the unit box [-1, 1]^d: a ReLU MLP followed by tanh (A13.184)."""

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
    """Adam over `parameters` with the fused kernel: on CPU its step takes under half the time of the per-tensor loop."""
    return torch.optim.Adam(parameters, lr=learning_rate, fused=True)


def polyak_update(online: nn.Module, target: nn.Module, tau: float) -> None:
    """Soft target update θ' ← (1 − τ) θ' + τ θ (A13.184 step 9, A13.185 step 7, A13.193 step 8)."""
    with torch.no_grad():
        torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), tau)


# --- actions and exploration (shared by the continuous learners) --------------------------------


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
        """Actions `[B, *shape]`: π(s), plus noise drawn from `rng` when exploring, clipped to the box (A13.184 step 2)."""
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


# --- replay and batches (shared) --------------------------------------------------------------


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


# --- state dicts (shared layout) -----------------------------------------------------------------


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
        raise CheckpointError(f"{algorithm} learner state does not fit this learner: {first}") from None


# --- DDPG ------------------------------------------------------------------------------------


@dataclass
class DDPGConfig:
    """Hyperparameters of DDPG (A13.184); noise scales are fractions of the action half-range."""

    buffer_size: int = 1_000_000  # replay capacity |D|
    batch_size: int = 256  # B
    learning_starts: int = 1_000  # env steps of uniform-random actions before the first update
    train_frequency: int = 1  # env steps per training round
    gradient_steps: int = 1  # gradient steps per training round
    gamma: float = 0.99  # discount γ
    tau: float = 0.005  # soft update coefficient β
    target_network_frequency: int = 1  # K: soft-update the targets every K gradient steps
    actor_learning_rate: float = 3e-4
    critic_learning_rate: float = 3e-4
    hidden_sizes: tuple[int, ...] = (256, 256)  # of the actor and of the critic
    noise_type: str = "gaussian"  # "gaussian" (fresh N(0, σ²)) or "ou" (Ornstein–Uhlenbeck, A13.183)
    exploration_noise: float = 0.1  # σ
    ou_theta: float = 0.15  # θ, OU mean reversion per step (only for noise_type="ou")

    def __post_init__(self) -> None:
        """Reject values DDPG cannot use, naming the field."""
        check_off_policy_config(self, "ddpg")
        self.target_network_frequency = require_int("ddpg", "target_network_frequency", self.target_network_frequency, 1)
        check_noise_config(self, "ddpg")


def check_noise_config(config: Any, section: str) -> None:
    """Check the exploration-noise fields shared by DDPG and TD3."""
    if config.noise_type not in NOISE_TYPES:
        raise ConfigError(f"{section}.noise_type must be one of {NOISE_TYPES}, got {config.noise_type!r}")
    config.exploration_noise = require_float(section, "exploration_noise", config.exploration_noise, 0.0)
    config.ou_theta = require_float(section, "ou_theta", config.ou_theta, 0.0, 1.0, low_open=True)


class DDPG:
    """Deep Deterministic Policy Gradient (A13.184) for one agent with a Box action space (a `marl.core.Learner`)."""

    algorithm = "ddpg"

    def __init__(self, config: DDPGConfig, observation_space: Any, action_space: Any, seed: int) -> None:
        """Actor, critic, their targets (θ' ← θ, ω' ← ω), optimisers, replay buffer D and noise ε = 0 (A13.184 init)."""
        if not isinstance(config, DDPGConfig):
            raise ConfigError(f"DDPG needs a DDPGConfig, got {type(config).__name__}")
        self.config = config
        self.observation_space = observation_space
        self.action_space = action_space
        self.scaling = ActionScaling(action_space)
        self.obs_dim = obs_size(observation_space)
        init, self.generator, replay_rng = seeded_generators(seed)
        d, hidden = self.scaling.dim, config.hidden_sizes
        self.actor = DeterministicActor(self.obs_dim, d, hidden, init)
        self.critic = Critic(self.obs_dim, d, hidden, init)
        self.actor_target = frozen_copy(self.actor)
        self.critic_target = frozen_copy(self.critic)
        self.actor_optimizer = adam(self.actor.parameters(), config.actor_learning_rate)
        self.critic_optimizer = adam(self.critic.parameters(), config.critic_learning_rate)
        self.noise = ExplorationNoise(config.noise_type, config.exploration_noise, config.ou_theta, d)
        self.replay = ReplaySchedule(config, replay_rng)
        self.num_gradient_steps = 0

    # --- Learner protocol --------------------------------------------------------------------

    def policy(self, explore: bool = True) -> DeterministicPolicy | UniformRandomPolicy:
        """π(s) + noise (explore; uniform random before ``learning_starts``) or the greedy π(s), as a frozen snapshot."""
        if explore and self.replay.warming_up:
            return UniformRandomPolicy(self.action_space)
        return DeterministicPolicy(self.actor, self.observation_space, self.scaling, self.noise if explore else None)

    def observe(self, transitions: Transitions) -> None:
        """Store a batch in the replay buffer (A13.184 step 4) and restart the noise of streams that ended."""
        check_actions(transitions, self.action_space)
        self.replay.add(transitions)
        self.noise.end_streams(transitions)

    def update(self) -> dict[str, float]:
        """Run the gradient steps due now (see the module docstring); metrics averaged over them, {} if none."""
        steps = self.replay.due()
        return mean_metrics([self._gradient_step(self._batch(self.replay.sample())) for _ in range(steps)])

    # --- the algorithm -----------------------------------------------------------------------

    def _batch(self, transitions: Transitions) -> TensorBatch:
        unit = self.scaling.to_unit(transitions.actions)
        return tensor_batch(transitions, self.observation_space, self.obs_dim, self.config.gamma, unit)

    def target(self, batch: TensorBatch) -> torch.Tensor:
        """A13.184 step 6: y = r + γ (1 − terminated) Q_θ'(s', π_ω'(s'))."""
        with torch.no_grad():
            next_q = self.critic_target(batch.next_obs, self.actor_target(batch.next_obs))
            return batch.rewards + batch.bootstrap * next_q

    def _gradient_step(self, batch: TensorBatch) -> dict[str, float]:
        """A13.184 steps 6–9 on one minibatch (step 5, sampling, is the caller's)."""
        y = self.target(batch)  # step 6
        # Step 7: one gradient step on the critic's mean squared Bellman error.
        q = self.critic(batch.obs, batch.actions)
        critic_loss = torch.mean((q - y) ** 2)
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        # Step 8: deterministic policy gradient, ascend Q(s, π(s)) through the critic. The critic's
        # parameters collect gradients here too; its zero_grad above clears them before its next step.
        actor_loss = -self.critic(batch.obs, self.actor(batch.obs)).mean()
        self.actor_optimizer.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_optimizer.step()
        # Step 9: every K gradient steps, soft-update both targets.
        self.num_gradient_steps += 1
        if self.num_gradient_steps % self.config.target_network_frequency == 0:
            polyak_update(self.critic, self.critic_target, self.config.tau)
            polyak_update(self.actor, self.actor_target, self.config.tau)
        return {
            "losses/critic": float(critic_loss.item()),
            "losses/actor": float(actor_loss.item()),
            "charts/q_mean": float(q.mean().item()),
        }

    # --- state -------------------------------------------------------------------------------

    def _parts(self) -> tuple[dict[str, nn.Module], dict[str, torch.optim.Optimizer]]:
        modules = {"actor": self.actor, "critic": self.critic, "actor_target": self.actor_target, "critic_target": self.critic_target}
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
            raise CheckpointError(f"ddpg learner state is malformed: {error}") from None
