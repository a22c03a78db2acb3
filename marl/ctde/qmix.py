"""QMIX and VDN: per-agent Q-networks joined by a mixing network into Q_tot (value decomposition, CTDE A13.261).

Each agent acts ε-greedily on its own Q_i(o_i, id_i) (one network shared by the agents, the
one-hot id appended, as QMIX does). Training fits Q_tot(s, q_1..q_N) = mixer(q, s) to the team
reward's TD target, with s the global state (the concatenated observations):

- ``mixer: qmix`` — a monotonic mixing network: its weights are outputs of hypernetworks of s,
  made non-negative by abs, so ∂Q_tot/∂Q_i ≥ 0 and the greedy joint action is each agent's own
  greedy action (decentralised execution stays consistent with the centralised Q_tot):
  Q_tot = |W2(s)|ᵀ elu(|W1(s)|ᵀ q + b1(s)) + V(s).
- ``mixer: vdn`` — the additive special case Q_tot = Σ_i Q_i.

One gradient step: a minibatch of whole episodes from the episode replay; per step t,
y_t = r_t + γ (1 − terminated_t) Q'_tot(s_{t+1}, q'_1(o_{i,t+1}, a*_i)..), with a*_i the online
networks' greedy (legal) action (double Q) and Q' the target agent network and target mixer;
the squared TD error averaged over the valid (unpadded) steps, one Adam step with the gradient
norm clipped. ``td_lambda`` > 0 replaces y_t by the TD(λ) target over the rest of the episode
(`QMIX.td_targets`, as PyMARL2 computes it).
Targets are copied every ``target_update_interval`` gradient steps, or, with
``target_tau`` set, moved θ' ← (1 − τ) θ' + τ θ after every gradient step (soft updates, as
EPyMARL's ``target_update_interval_or_tau`` below 1). ``standardize_rewards`` puts
(r − mean) / std in the TD target, with the running mean and standard deviation of every team
reward stored so far (EPyMARL's ``standardise_rewards``); the statistics are updated
as episodes enter the replay. MPE episodes only truncate, so the shift changes every value by
the same constant and leaves the greedy policy alone. ``normalize_state`` feeds the mixer the
state standardised per feature by the running mean and std of the stored states and clipped to
±``state_clip``: MPE's state (the raw positions and velocities in every observation) is
unbounded, and the hypernetworks, linear in it, give Q_tot values that grow with its size
(Q_tot can then turn positive although every reward is negative). ε decays linearly from
``epsilon_start`` to ``epsilon_finish`` over ``epsilon_anneal_steps`` env steps.

Episodes. `observe` aligns the agents' rows by (env_index, episode_id, episode_step) and
assembles episodes by episode id; an episode enters the replay when it terminates or is
truncated (MPE's time limit: it bootstraps), or when its env copy starts another episode
without ending it (a run's checkpoint cuts episodes; the cut one is stored as truncated).
Episodes are padded to ``max_episode_length`` (default: the game's ``max_cycles`` / ``rounds``)
and a mask marks the real steps.

Agent networks. Feed-forward by default (``hidden_sizes``). ``recurrent: true`` gives QMIX's
own agent network: Linear → ReLU → GRU cell → Linear, ``rnn_hidden_dim`` wide, whose hidden
state carries the agent's history within an episode. It acts as a `marl.core.RecurrentPolicy`:
the collector keeps each agent's hidden state, restarts it (zeros) at every episode start and
keeps it across weight updates. Training unrolls the online and target networks over each
sampled episode from a zero state; the value of ``next_obs`` at step t is the network's output
after one more cell step on it from the hidden state that followed ``obs`` at t.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from marl.buffers import ENV_INDEX, EPISODE_ID
from marl.core import AgentID, GameHandle, Policy, Transitions
from marl.ctde.maddpg import JointRows
from marl.ctde.spaces import shared_spaces
from marl.errors import CheckpointError, ConfigError
from marl.independent import AgentIdPolicy
from marl.learners.off_policy import (
    AT_LEAST_ONE, LEFT_OPEN_UNIT, NON_NEGATIVE, POSITIVE, UNIT_INTERVAL, FrozenMLP, build_mlp, polyak_update, seeded_generators,
)
from marl.normalization import ValueNormalizer, merge_moments
from marl.networks import encode_obs, obs_size
from marl.play import NeedsEpisodes
from marl.schema import validate

__all__ = ["EpisodeReplay", "QMIX", "QMIXConfig", "QMIXPolicy", "QMixer", "RecurrentAgentNet", "RecurrentQMIXPolicy", "VDNMixer"]

MIXERS = ("qmix", "vdn")
TEAM_REWARDS = ("mean", "sum")


@dataclass
class QMIXConfig:
    """Hyperparameters of QMIX / VDN; every field has a default."""

    mixer: str = field(default="qmix", metadata={"choices": MIXERS})  # monotonic hypernetwork mixer, or "vdn" (sum)
    buffer_size: int = field(default=5000, metadata=AT_LEAST_ONE)  # episodes
    batch_size: int = field(default=32, metadata=AT_LEAST_ONE)  # episodes per gradient step
    learning_starts: int = field(default=800, metadata=NON_NEGATIVE)  # env steps before the first gradient step (32 MPE episodes)
    train_frequency: int = field(default=200, metadata=AT_LEAST_ONE)  # env steps per gradient step
    learning_rate: float = field(default=5e-4, metadata=POSITIVE)
    gamma: float = field(default=0.99, metadata=UNIT_INTERVAL)
    target_update_interval: int = field(default=200, metadata=AT_LEAST_ONE)  # gradient steps between hard target copies
    # Soft target update rate per gradient step (replaces the hard copies); None: hard copies.
    target_tau: float | None = field(default=None, metadata=LEFT_OPEN_UNIT)
    standardize_rewards: bool = False  # team reward standardised by its running mean and std in the TD target
    normalize_state: bool = False  # mixer input standardised per feature by running statistics, then clipped
    state_clip: float = field(default=5.0, metadata=POSITIVE)  # bound of the standardised state (normalize_state)
    epsilon_start: float = field(default=1.0, metadata=UNIT_INTERVAL)
    epsilon_finish: float = field(default=0.05, metadata=UNIT_INTERVAL)
    epsilon_anneal_steps: int = field(default=50_000, metadata=NON_NEGATIVE)  # env steps
    hidden_sizes: tuple[int, ...] = field(default=(64, 64), metadata=AT_LEAST_ONE)  # agent network
    mixing_embed_dim: int = field(default=32, metadata=AT_LEAST_ONE)
    hypernet_embed_dim: int = field(default=64, metadata=AT_LEAST_ONE)
    double_q: bool = True
    td_lambda: float = field(default=0.0, metadata=UNIT_INTERVAL)  # λ of the TD(λ) targets; 0: one-step targets
    max_grad_norm: float = field(default=10.0, metadata=POSITIVE)
    team_reward: str = field(default="mean", metadata={"choices": TEAM_REWARDS})  # "mean" or "sum" of the agents' rewards
    max_episode_length: int | None = field(default=None, metadata=AT_LEAST_ONE)  # None: the game's max_cycles / rounds
    recurrent: bool = False  # GRU agent network (hidden state per episode) instead of the MLP of hidden_sizes
    rnn_hidden_dim: int = field(default=64, metadata=AT_LEAST_ONE)  # width of the recurrent network's layers

    def __post_init__(self) -> None:
        """Check every field against its bounds (errors name ``qmix.<field>``)."""
        validate(self, "qmix")


class FeatureStats:
    """Running per-feature mean and variance of vectors (`merge_moments`, which `ValueNormalizer`
    uses for scalars); before any data it is the identity."""

    def __init__(self, dim: int) -> None:
        """No data seen yet: mean 0, variance 1 for each of `dim` features."""
        self.count = 0
        self.mean = np.zeros(dim, dtype=np.float64)
        self.m2 = np.zeros(dim, dtype=np.float64)

    def update(self, rows: np.ndarray) -> None:
        """Fold rows `[B, dim]` into the statistics."""
        rows = np.asarray(rows, dtype=np.float64)
        if len(rows):
            self.count, self.mean, self.m2 = merge_moments(self.count, self.mean, self.m2, rows)

    def normalize(self, x: torch.Tensor, clip: float) -> torch.Tensor:
        """(x − mean) / std per feature (std at least 1e-4), clipped to ±clip; x unchanged before any data."""
        if self.count == 0:
            return x
        std = np.maximum(np.sqrt(self.m2 / self.count), 1e-4)
        mean_t = torch.as_tensor(self.mean, dtype=x.dtype)
        std_t = torch.as_tensor(std, dtype=x.dtype)
        return ((x - mean_t) / std_t).clamp(-clip, clip)

    def state_dict(self) -> dict[str, Any]:
        """Count, mean and sum of squared deviations."""
        return {"count": self.count, "mean": self.mean.copy(), "m2": self.m2.copy()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore from `state_dict()`."""
        mean, m2 = np.asarray(state["mean"], dtype=np.float64), np.asarray(state["m2"], dtype=np.float64)
        if mean.shape != self.mean.shape or m2.shape != self.m2.shape:
            raise CheckpointError(f"state statistics have {mean.shape[0] if mean.ndim else 0} features, this trainer {len(self.mean)}")
        self.count, self.mean, self.m2 = int(state["count"]), mean, m2


# --- mixers ------------------------------------------------------------------------------------------


class VDNMixer(nn.Module):
    """Q_tot = Σ_i Q_i (VDN)."""

    def forward(self, q: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Q_tot `[...]` of agent values `[..., N]` (the state is not used)."""
        return q.sum(dim=-1)


class QMixer(nn.Module):
    """The monotonic QMIX mixer: hypernetworks of the state give non-negative (abs) mixing weights."""

    def __init__(self, num_agents: int, state_dim: int, embed_dim: int, hypernet_dim: int, generator: torch.Generator) -> None:
        """Hypernetworks for `num_agents` values mixed through one hidden layer of `embed_dim`."""
        super().__init__()
        self.num_agents, self.embed_dim = num_agents, embed_dim
        self.hyper_w1 = build_mlp(state_dim, num_agents * embed_dim, (hypernet_dim,), generator)
        self.hyper_b1 = build_mlp(state_dim, embed_dim, (), generator)
        self.hyper_w2 = build_mlp(state_dim, embed_dim, (hypernet_dim,), generator)
        self.value = build_mlp(state_dim, 1, (embed_dim,), generator)

    def forward(self, q: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Q_tot `[...]` of agent values `[..., N]` at states `[..., state_dim]`."""
        lead = q.shape[:-1]
        q = q.reshape(-1, 1, self.num_agents)
        s = state.reshape(-1, state.shape[-1])
        w1 = self.hyper_w1(s).abs().view(-1, self.num_agents, self.embed_dim)  # abs: ∂Q_tot/∂Q_i ≥ 0
        b1 = self.hyper_b1(s).view(-1, 1, self.embed_dim)
        hidden = F.elu(torch.bmm(q, w1) + b1)
        w2 = self.hyper_w2(s).abs().view(-1, self.embed_dim, 1)
        total = torch.bmm(hidden, w2).view(-1) + self.value(s).view(-1)
        return total.view(lead)


# --- the policy ----------------------------------------------------------------------------------------


class QMIXPolicy:
    """ε-greedy over a frozen agent Q-network's legal actions (ε = 0 when greedy)."""

    def __init__(self, net: nn.Sequential, num_actions: int, start: int, epsilon: float) -> None:
        """Snapshot `net` (input: id-augmented flat observations)."""
        self.net = FrozenMLP(net)
        self.num_actions, self.start, self.epsilon = int(num_actions), int(start), float(epsilon)

    def _legal(self, legal_mask: np.ndarray | None, batch: int) -> np.ndarray:
        return _legal(legal_mask, batch, self.num_actions)

    def _greedy(self, obs: np.ndarray, legal: np.ndarray) -> np.ndarray:
        q = self.net(torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32))).numpy()
        return np.where(legal, q, -np.inf).argmax(axis=1)

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """ε spread over the legal actions plus 1 − ε on the greedy one."""
        legal = self._legal(legal_mask, len(obs))
        probs = self.epsilon * legal / legal.sum(axis=1, keepdims=True)
        probs[np.arange(len(obs)), self._greedy(obs, legal)] += 1.0 - self.epsilon
        return probs

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """ε-greedy actions, randomness from `rng`."""
        q = self.net(torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32))).numpy()
        return _epsilon_greedy(q, self._legal(legal_mask, len(obs)), self.epsilon, rng) + self.start


class RecurrentAgentNet(nn.Module):
    """QMIX's recurrent agent network: Q(o_t, h_{t-1}) by Linear → ReLU → GRU cell → Linear."""

    def __init__(self, input_dim: int, hidden_dim: int, num_actions: int, generator: torch.Generator) -> None:
        """Layers initialised from `generator` with torch's default schemes (uniform ±1/√fan_in)."""
        super().__init__()
        self.hidden_dim = hidden_dim
        with torch.random.fork_rng(devices=[]):
            self.fc1 = nn.Linear(input_dim, hidden_dim)
            self.cell = nn.GRUCell(hidden_dim, hidden_dim)
            self.fc2 = nn.Linear(hidden_dim, num_actions)
        with torch.no_grad():
            for module in (self.fc1, self.cell, self.fc2):
                bound = 1.0 / math.sqrt(module.weight_hh.shape[1] if isinstance(module, nn.GRUCell) else module.in_features)
                for parameter in module.parameters():
                    parameter.uniform_(-bound, bound, generator=generator)

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(Q `[..., A]`, next hidden `[..., H]`) of inputs `[..., in]` and hidden states `[..., H]`."""
        lead = x.shape[:-1]
        z = F.relu(self.fc1(x.reshape(-1, x.shape[-1])))
        h = self.cell(z, h.reshape(-1, self.hidden_dim))
        return self.fc2(h).view(*lead, -1), h.view(*lead, self.hidden_dim)

    def unroll(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(Q `[B, T, N, A]`, hidden after each step `[B, T, N, H]`) over sequences `[B, T, N, in]` from zero state."""
        h = x.new_zeros(*x.shape[:1], *x.shape[2:-1], self.hidden_dim)
        qs, hs = [], []
        for t in range(x.shape[1]):
            q, h = self(x[:, t], h)
            qs.append(q)
            hs.append(h)
        return torch.stack(qs, dim=1), torch.stack(hs, dim=1)


class RecurrentQMIXPolicy(NeedsEpisodes):
    """ε-greedy over a frozen copy of a `RecurrentAgentNet`; a `marl.core.RecurrentPolicy` (state: the GRU's hidden)."""

    needs_episodes = "its per-episode memory"

    def __init__(self, net: RecurrentAgentNet, num_actions: int, start: int, epsilon: float) -> None:
        """Snapshot `net` (input: id-augmented flat observations)."""
        self.net = copy.deepcopy(net).requires_grad_(False)
        self.num_actions, self.start, self.epsilon = int(num_actions), int(start), float(epsilon)
        self._zeros = np.zeros(net.hidden_dim, dtype=np.float32)

    def act_recurrent(self, obs: np.ndarray, legal_mask: np.ndarray | None, states: list[Any], *,
                      rng: np.random.Generator) -> tuple[np.ndarray, list[Any]]:
        """ε-greedy actions and each row's next hidden state (None in `states`: a zero state, an episode's start)."""
        h = torch.from_numpy(np.stack([self._zeros if s is None else s for s in states]))
        with torch.no_grad():
            q, h = self.net(torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32)), h)
        actions = _epsilon_greedy(q.numpy(), _legal(legal_mask, len(obs), self.num_actions), self.epsilon, rng)
        return actions + self.start, list(h.numpy())


def _legal(legal_mask: np.ndarray | None, batch: int, num_actions: int) -> np.ndarray:
    if legal_mask is None:
        return np.ones((batch, num_actions), dtype=bool)
    return np.asarray(legal_mask).reshape(batch, num_actions).astype(bool)


def _epsilon_greedy(q: np.ndarray, legal: np.ndarray, epsilon: float, rng: np.random.Generator) -> np.ndarray:
    """Greedy legal actions of `q` `[B, A]`, each replaced with probability ε by a uniform legal one."""
    actions = np.where(legal, q, -np.inf).argmax(axis=1)
    if epsilon > 0:
        explore = rng.random(len(q)) < epsilon
        random = (rng.random((len(q), 1)) * legal.sum(axis=1, keepdims=True)).astype(np.int64)
        random_actions = (np.cumsum(legal, axis=1) > random).argmax(axis=1)
        actions = np.where(explore, random_actions, actions)
    return actions.astype(np.int64)


# --- episode replay --------------------------------------------------------------------------------------


class EpisodeReplay:
    """A ring of whole episodes padded to `length` steps, sampled uniformly (numpy; checkpointable)."""

    FIELDS = ("obs", "actions", "reward", "next_obs", "terminated", "avail", "next_avail", "valid")

    def __init__(self, capacity: int, length: int, num_agents: int, obs_dim: int, num_actions: int) -> None:
        """Room for `capacity` episodes of up to `length` steps."""
        n, t = num_agents, length
        self.capacity, self.length = capacity, length
        self.data = {
            "obs": np.zeros((capacity, t, n, obs_dim), np.float32), "actions": np.zeros((capacity, t, n), np.int64),
            "reward": np.zeros((capacity, t), np.float32), "next_obs": np.zeros((capacity, t, n, obs_dim), np.float32),
            "terminated": np.zeros((capacity, t), np.float32), "avail": np.ones((capacity, t, n, num_actions), bool),
            "next_avail": np.ones((capacity, t, n, num_actions), bool), "valid": np.zeros((capacity, t), np.float32),
        }
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, episode: Mapping[str, np.ndarray]) -> None:
        """Store one episode (arrays of its real length; padded here)."""
        steps = len(episode["reward"])
        if steps > self.length:
            raise ConfigError(f"an episode has {steps} steps; qmix.max_episode_length is {self.length}")
        slot = self.pos
        for name in self.FIELDS:
            self.data[name][slot] = 0 if name not in ("avail", "next_avail") else True
            if name == "valid":
                self.data[name][slot, :steps] = 1.0
            else:
                self.data[name][slot, :steps] = episode[name]
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """`batch_size` episodes drawn uniformly with replacement."""
        index = rng.integers(0, self.size, size=batch_size)
        return {name: value[index] for name, value in self.data.items()}

    def state_dict(self) -> dict[str, Any]:
        """The filled part, position and size."""
        return {"pos": self.pos, "size": self.size, "data": {k: v[: self.size].copy() for k, v in self.data.items()}}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore from `state_dict()`."""
        self.pos, self.size = int(state["pos"]), int(state["size"])
        for name in self.FIELDS:
            self.data[name][: self.size] = np.asarray(state["data"][name])


# --- the trainer ----------------------------------------------------------------------------------------


class QMIX:
    """QMIX (or VDN with ``mixer: vdn``) for a game whose agents share Discrete action and observation spaces."""

    algorithm = "qmix"

    def __init__(self, config: QMIXConfig, game: GameHandle, seed: int) -> None:
        """Agent network, mixer and targets initialised from `seed`; empty episode replay."""
        import games

        self.config = config
        self.game = game
        self.agents: list[AgentID] = list(game.agents)
        self.trained_agents = list(self.agents)
        self.observation_space, self.action_space = shared_spaces(game, "qmix", "one agent network")
        if not isinstance(self.action_space, spaces.Discrete):
            raise ConfigError(f"train.trainer: qmix needs Discrete actions, got {self.action_space}")
        n = len(self.agents)
        self.num_actions = int(self.action_space.n)
        self.obs_dim = obs_size(self.observation_space)
        self.state_dim = self.obs_dim * n
        length = config.max_episode_length
        if length is None:
            options = {**games.spec(game.game_id).options, **game.game_options}
            length = options.get("max_cycles", options.get("rounds"))
            if length is None:
                raise ConfigError("train.trainer_config.max_episode_length: the game has no max_cycles / rounds; set it")
        self.length = int(length)
        init, self.generator, self.rng = seeded_generators(seed)
        self.agent_net: nn.Module = (RecurrentAgentNet(self.obs_dim + n, config.rnn_hidden_dim, self.num_actions, init)
                                     if config.recurrent else build_mlp(self.obs_dim + n, self.num_actions, config.hidden_sizes, init))
        self.mixer: nn.Module = (QMixer(n, self.state_dim, config.mixing_embed_dim, config.hypernet_embed_dim, init)
                                 if config.mixer == "qmix" else VDNMixer())
        self.target_agent_net = copy.deepcopy(self.agent_net).requires_grad_(False)
        self.target_mixer = copy.deepcopy(self.mixer).requires_grad_(False)
        self._parameters = [*self.agent_net.parameters(), *self.mixer.parameters()]
        self.optimizer = torch.optim.Adam(self._parameters, lr=config.learning_rate)
        self.replay = EpisodeReplay(config.buffer_size, self.length, n, self.obs_dim, self.num_actions)
        self.rows = JointRows(self.agents)
        self._open: dict[int, dict[str, list]] = {}  # episode id -> its steps so far
        self._env_episode: dict[int, int] = {}  # env copy -> its open episode id
        self.env_steps = 0
        self._credit = 0
        self.num_gradient_steps = 0
        self._policies: dict[bool, dict[AgentID, Policy]] = {}
        self._ids = torch.eye(n)
        self.reward_stats = ValueNormalizer()  # running team-reward mean and std (standardize_rewards)
        self.state_stats = FeatureStats(self.state_dim)  # running per-feature state statistics (normalize_state)

    # --- JointLearner protocol -----------------------------------------------------------------------

    @property
    def epsilon(self) -> float:
        """The exploring policy's ε at the current env step (linear decay)."""
        c = self.config
        if c.epsilon_anneal_steps == 0:
            return c.epsilon_finish
        frac = min(1.0, self.env_steps / c.epsilon_anneal_steps)
        return c.epsilon_start + frac * (c.epsilon_finish - c.epsilon_start)

    def policies(self, explore: bool = True) -> dict[AgentID, Policy]:
        """The shared agent network seen from each agent (id appended), ε-greedy when exploring."""
        epsilon = self.epsilon if explore else 0.0
        cached = self._policies.get(explore)
        if cached is None or next(iter(cached.values())).inner.epsilon != epsilon:
            kind = RecurrentQMIXPolicy if self.config.recurrent else QMIXPolicy
            inner = kind(self.agent_net, self.num_actions, int(self.action_space.start), epsilon)
            cached = {a: AgentIdPolicy(inner, i, len(self.agents)) for i, a in enumerate(self.agents)}
            self._policies[explore] = cached
        return dict(cached)

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """Align the agents' rows, extend their episodes and store every finished one."""
        aligned = self.rows.add(transitions)
        if not aligned:
            return
        parts = [aligned[a] for a in self.agents]
        first = parts[0]
        obs = np.stack([encode_obs(t.obs, self.observation_space) for t in parts], axis=1)
        next_obs = np.stack([encode_obs(t.next_obs, self.observation_space) for t in parts], axis=1)
        actions = np.stack([np.asarray(t.actions, dtype=np.int64) - int(self.action_space.start) for t in parts], axis=1)
        rewards = np.stack([np.asarray(t.rewards, dtype=np.float64) for t in parts], axis=1)
        reward = rewards.mean(axis=1) if self.config.team_reward == "mean" else rewards.sum(axis=1)
        terminated = np.any([np.asarray(t.terminated, dtype=bool) for t in parts], axis=0)
        ended = terminated | np.any([np.asarray(t.truncated, dtype=bool) for t in parts], axis=0)
        ones = np.ones((len(first), len(parts), self.num_actions), dtype=bool)
        avail = ones if any(t.legal_mask is None for t in parts) else np.stack([np.asarray(t.legal_mask, bool) for t in parts], 1)
        next_avail = ones if any(t.next_legal_mask is None for t in parts) else np.stack(
            [np.asarray(t.next_legal_mask, bool) for t in parts], 1)
        for k in range(len(first)):
            env, episode = int(first.info[ENV_INDEX][k]), int(first.info[EPISODE_ID][k])
            previous = self._env_episode.get(env)
            if previous is not None and previous != episode and previous in self._open:
                self._close(previous)  # cut without a flag: stored as truncated (it bootstraps)
            self._env_episode[env] = episode
            steps = self._open.setdefault(episode, {name: [] for name in EpisodeReplay.FIELDS if name != "valid"})
            for name, value in (("obs", obs[k]), ("actions", actions[k]), ("reward", reward[k]), ("next_obs", next_obs[k]),
                                ("terminated", float(terminated[k])), ("avail", avail[k]), ("next_avail", next_avail[k])):
                steps[name].append(value)
            if ended[k]:
                self._close(episode)
        before, self.env_steps = self.env_steps, self.env_steps + len(first)
        self._credit += max(0, self.env_steps - max(before, self.config.learning_starts))

    def update(self) -> dict[str, float]:
        """The gradient steps earned since the last call ({} when none; earned steps wait for a first episode)."""
        if not len(self.replay):
            return {}
        rounds, self._credit = divmod(self._credit, self.config.train_frequency)
        if not rounds:
            return {}
        metrics = [self._gradient_step() for _ in range(rounds)]
        self._policies = {}
        out = {f"shared/{k}": float(np.mean([m[k] for m in metrics])) for k in metrics[0]}
        out["shared/charts/epsilon"] = self.epsilon
        return out

    def state_dict(self) -> dict[str, Any]:
        """Networks, targets, optimiser, episode replay, open episodes, RNG states and counters."""
        modules = {"agent": self.agent_net, "mixer": self.mixer, "target_agent": self.target_agent_net, "target_mixer": self.target_mixer}
        return {
            "algorithm": self.algorithm, "config": asdict(self.config),
            "modules": {name: {k: v.detach().clone() for k, v in m.state_dict().items()} for name, m in modules.items()},
            "optimizer": copy.deepcopy(self.optimizer.state_dict()),
            "replay": self.replay.state_dict(),
            "rng": copy.deepcopy(self.rng.bit_generator.state), "torch_rng": self.generator.get_state(),
            "open": {str(e): {k: np.asarray(v) for k, v in steps.items()} for e, steps in self._open.items()},
            "env_episode": {str(k): v for k, v in self._env_episode.items()},
            "pending": self.rows.state_dict(),
            "counters": {"env_steps": self.env_steps, "credit": self._credit, "num_gradient_steps": self.num_gradient_steps},
            "reward_stats": self.reward_stats.state_dict(),
            "state_stats": self.state_stats.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()` (CheckpointError if it does not fit)."""
        try:
            if state["algorithm"] != self.algorithm:
                raise CheckpointError(f"state is from a {state['algorithm']} trainer, this is {self.algorithm}")
            for name, module in (("agent", self.agent_net), ("mixer", self.mixer), ("target_agent", self.target_agent_net),
                                 ("target_mixer", self.target_mixer)):
                module.load_state_dict(state["modules"][name])
            self.optimizer.load_state_dict(copy.deepcopy(state["optimizer"]))
            self.replay.load_state_dict(state["replay"])
            self.rng.bit_generator.state = copy.deepcopy(state["rng"])
            self.generator.set_state(torch.as_tensor(state["torch_rng"], dtype=torch.uint8).clone())
            self._open = {int(e): {k: list(np.asarray(v)) for k, v in steps.items()} for e, steps in state["open"].items()}
            self._env_episode = {int(k): int(v) for k, v in state["env_episode"].items()}
            self.rows.load_state_dict(state["pending"])
            c = state["counters"]
            self.env_steps, self._credit, self.num_gradient_steps = int(c["env_steps"]), int(c["credit"]), int(c["num_gradient_steps"])
            # A state without these statistics comes from a trainer that did not use them: start them empty.
            self.reward_stats.load_state_dict(state.get("reward_stats", ValueNormalizer().state_dict()))
            self.state_stats.load_state_dict(state.get("state_stats", FeatureStats(self.state_dim).state_dict()))
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError) as error:
            raise CheckpointError(f"qmix state does not fit this trainer: {str(error).splitlines()[0]}") from None
        self._policies = {}

    # --- learning ------------------------------------------------------------------------------------

    def _close(self, episode: int) -> None:
        steps = self._open.pop(episode)
        if self.config.standardize_rewards:
            self.reward_stats.update(np.asarray(steps["reward"]))
        if self.config.normalize_state:
            self.state_stats.update(np.asarray(steps["obs"]).reshape(len(steps["obs"]), -1))
        self.replay.add({name: np.asarray(values) for name, values in steps.items()})

    def _with_ids(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.cat([obs, self._ids.expand(*obs.shape[:-1], len(self.agents))], dim=-1)

    def agent_q(self, obs: torch.Tensor, target: bool = False) -> torch.Tensor:
        """Q_i(o_i, id_i) `[..., N, A]` of observations `[..., N, obs_dim]` (the feed-forward network)."""
        net = self.target_agent_net if target else self.agent_net
        return net(self._with_ids(obs))

    def unroll_q(self, obs: torch.Tensor, target: bool = False) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(Q `[B, T, N, A]`, hidden after each step or None) for episodes of observations `[B, T, N, obs_dim]`.

        Recurrent: the network unrolled over the episode from a zero state. Feed-forward: each
        observation on its own (no hidden state)."""
        if not self.config.recurrent:
            return self.agent_q(obs, target), None
        return (self.target_agent_net if target else self.agent_net).unroll(self._with_ids(obs))

    def next_q(self, next_obs: torch.Tensor, hidden: torch.Tensor | None, target: bool = False) -> torch.Tensor:
        """Q of every step's next_obs `[B, T, N, A]`: recurrent, one more cell step from `hidden`
        (the state after obs at t, from `unroll_q`); feed-forward, on its own."""
        if not self.config.recurrent:
            return self.agent_q(next_obs, target)
        net = self.target_agent_net if target else self.agent_net
        return net(self._with_ids(next_obs), hidden)[0]

    def episode_q(self, obs: torch.Tensor, next_obs: torch.Tensor, target: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Q of every step's obs and next_obs `[B, T, N, A]` (`unroll_q`, then `next_q`)."""
        q, hidden = self.unroll_q(obs, target)
        return q, self.next_q(next_obs, hidden, target)

    def mix(self, q: torch.Tensor, state: torch.Tensor, target: bool = False) -> torch.Tensor:
        """Q_tot of chosen agent values `[..., N]` at states `[..., state_dim]` (standardised first
        under ``normalize_state``)."""
        if self.config.normalize_state:
            state = self.state_stats.normalize(state, self.config.state_clip)
        return (self.target_mixer if target else self.mixer)(q, state)

    def td_targets(self, reward: torch.Tensor, terminated: torch.Tensor, target_tot: torch.Tensor,
                   valid: torch.Tensor) -> torch.Tensor:
        """TD(λ) targets `[B, T]` of padded episodes, from the back (``td_lambda``; λ = 0 is one step).

        y_t = r_t + γ (1 − terminated_t) [(1 − λ) Q'_tot(s_{t+1}) + λ y_{t+1}] while step t + 1 is
        a real step of the episode, and y_t = r_t + γ (1 − terminated_t) Q'_tot(s_{t+1}) at its last
        step (a time-limit truncation bootstraps). Q'_tot(s_{t+1}) is the target mixer's value
        of the double-Q greedy actions, as in the one-step target. The λ-return is taken along the
        replayed (ε-greedy) actions without cutting at exploratory ones, as PyMARL2's QMIX
        (Hu et al. 2021) does.
        """
        c = self.config
        bootstrap = c.gamma * (1.0 - terminated) * target_tot
        if c.td_lambda == 0.0:
            return reward + bootstrap
        y = torch.zeros_like(reward)
        later = torch.zeros_like(reward[:, 0])  # y_{t+1}
        for t in range(reward.shape[1] - 1, -1, -1):
            cont = valid[:, t + 1] if t + 1 < reward.shape[1] else torch.zeros_like(later)
            mixed = (1.0 - c.td_lambda) * target_tot[:, t] + c.td_lambda * later
            value = torch.where(cont > 0, mixed, target_tot[:, t])
            y[:, t] = reward[:, t] + c.gamma * (1.0 - terminated[:, t]) * value
            later = y[:, t]
        return y

    def _gradient_step(self) -> dict[str, float]:
        c = self.config
        batch = {k: torch.from_numpy(v) for k, v in self.replay.sample(c.batch_size, self.rng).items()}
        obs, next_obs = batch["obs"], batch["next_obs"]  # [B, T, N, D]
        state = obs.flatten(start_dim=-2)
        next_state = next_obs.flatten(start_dim=-2)
        q_all, hidden = self.unroll_q(obs)
        q_taken = q_all.gather(-1, batch["actions"].unsqueeze(-1)).squeeze(-1)  # [B, T, N]
        q_tot = self.mix(q_taken, state)
        with torch.no_grad():
            # Next-step values only enter the target: no graph for them; the target network's own
            # unroll over obs is needed only for its recurrent hidden state.
            target_hidden = self.unroll_q(obs, target=True)[1] if c.recurrent else None
            target_all = self.next_q(next_obs, target_hidden, target=True)
            avail = batch["next_avail"]
            chooser = self.next_q(next_obs, hidden) if c.double_q else target_all
            best = chooser.masked_fill(~avail, -torch.inf).argmax(dim=-1, keepdim=True)
            target_q = target_all.gather(-1, best).squeeze(-1)
            target_tot = self.mix(target_q, next_state, target=True)
            reward = self.reward_stats.normalize(batch["reward"]) if c.standardize_rewards else batch["reward"]
            y = self.td_targets(reward, batch["terminated"], target_tot, batch["valid"])
        valid = batch["valid"]
        td = (q_tot - y) * valid
        loss = td.pow(2).sum() / valid.sum().clamp_min(1.0)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        norm = float(nn.utils.clip_grad_norm_(self._parameters, c.max_grad_norm))
        self.optimizer.step()
        self.num_gradient_steps += 1
        if c.target_tau is not None:
            polyak_update(self.agent_net, self.target_agent_net, c.target_tau)
            if c.mixer == "qmix":  # VDN's sum has no parameters
                polyak_update(self.mixer, self.target_mixer, c.target_tau)
        elif self.num_gradient_steps % c.target_update_interval == 0:
            self.target_agent_net.load_state_dict(self.agent_net.state_dict())
            self.target_mixer.load_state_dict(self.mixer.state_dict())
        return {"losses/td": float(loss.detach()), "charts/q_tot": float((q_tot.detach() * valid).sum() / valid.sum().clamp_min(1.0)),
                "charts/grad_norm": norm}
