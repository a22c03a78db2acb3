"""Neural Fictitious Self-Play (NFSP; Heinrich & Silver 2016, "Deep Reinforcement Learning from
Self-Play in Imperfect-Information Games"): self-play against the average of one's past best
responses (A13.262) learned from samples, converging towards a Nash equilibrium (A13.260) in
two-player zero-sum games.

One `NFSP` learner (a `marl.core.Learner`) per player, as in the paper: train one per agent with
``learner: nfsp``. It holds two networks and two memories, and follows the paper's Algorithm 1:

  1. the best response is a DQN (A13.144, `marl.learners.dqn.DQN`, composed, with its replay
     memory M_RL (A13.128), target network (A13.148) and every DQN option): its config is
     `DQNConfig`'s fields of `NFSPConfig`;
  2. the average policy Π(s, ·; θ^Π) is a ReLU MLP whose logits are softmaxed over the legal
     actions (`AveragePolicy`); its memory M_SL is a reservoir (`ReservoirBuffer`), a uniform
     sample of every best-response move ever made;
  3. at an episode's first move the agent picks its policy for the whole episode: the ε-greedy
     best response with probability η (``anticipatory``), Π otherwise (`NFSPBehaviour`);
  4. every transition (s, a, r, s') of either mode goes into M_RL (`observe`);
  5. every move made in best-response mode also goes into M_SL as the paper's behaviour tuple
     (s, a), with its legal mask (OpenSpiel stores the ε-greedy probabilities instead of a): the
     behaviour policy records it as it acts, `observe` moves it into the reservoir;
  6. Π takes a gradient step on the cross-entropy −log Π(s, a) of minibatches from M_SL (the
     illegal logits masked out) every ``average_train_frequency`` env steps (the agent's moves
     observed, the DQN's clock), once M_SL holds ``average_learning_starts`` moves;
  7. Q takes its DQN steps on M_RL (DQN's ``train_frequency``, ``target_update_interval``...).

``policy(explore=False)`` is Π, what NFSP converges with and what is evaluated (exact
exploitability: ``eval_exploitability`` in `marl.config.TrainConfig`); ``policy(explore=True)``
is the behaviour of step 3.

Episode boundaries. A policy sees no episode ids, so the behaviour policy is a
`marl.core.RecurrentPolicy` whose per-(episode, agent) state is its mode: the collector hands it
None at an agent's first move of an episode, and it then draws the mode from the collector's
generator (``rng.random() < η``), so the choice is fixed by the run's seed; the collector keeps
the modes of the episodes in flight with its other recurrent memory and checkpoints them with its
episodes (`marl.collector.VectorCollector.state_dict`), so a resumed run goes on in the same modes.
Playing an exploring NFSP policy through plain ``act`` (no episode memory) is an error.

Where the reservoir's moves come from. Transitions do not say in which mode they were played, so
the exploring snapshots record their best-response moves as they act into a `BestResponseMoves`
list the learner shares with them by reference (the one mutable thing in a snapshot); moves
recorded but not yet observed are part of `state_dict`. The list cannot be pickled: an exploring
NFSP policy must act in the learner's process (the local collector, not the Ray one).

Randomness: the seed gives the average network's initial weights, the DQN's own seed, and one
numpy generator for the reservoir's slot draws and the SL minibatches; the mode draws and the
actions come from the collector's generator.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces

from marl.core import Transitions
from marl.errors import CheckpointError, ConfigError, MarlError
from marl.learners.dqn import DQN, DQNConfig, DQNPolicy
from marl.learners.off_policy import (
    AT_LEAST_ONE, NON_NEGATIVE, POSITIVE, UNIT_INTERVAL, FrozenMLP, build_mlp, check_config, check_seed,
    torch_generator,
)
from marl.networks import encode_obs, masked_logits, obs_size
from marl.play import NeedsEpisodes, sample_actions
from marl.schema import validate

__all__ = ["NFSP", "AveragePolicy", "BestResponseMoves", "NFSPBehaviour", "NFSPConfig", "ReservoirBuffer"]


# --- configuration -----------------------------------------------------------------------------


@dataclass
class NFSPConfig(DQNConfig):
    """NFSP's hyperparameters: the best response's (DQN's fields, OpenSpiel's NFSP defaults) and the average policy's."""

    section = "nfsp"

    # The best response: DQN's fields with the defaults of OpenSpiel's NFSP (its Kuhn poker example).
    # OpenSpiel learns every 64 of its agent's steps, the episode's last one included, and refreshes
    # the target every 1000 best-response steps: about every 32 moves and 150 gradient steps in Kuhn poker.
    hidden_sizes: tuple[int, ...] = field(default=(128,), metadata=AT_LEAST_ONE)
    learning_rate: float = field(default=0.01, metadata=POSITIVE)
    gamma: float = field(default=1.0, metadata=UNIT_INTERVAL)
    buffer_size: int = field(default=200_000, metadata=AT_LEAST_ONE)
    batch_size: int = field(default=128, metadata=AT_LEAST_ONE)
    train_frequency: int = field(default=32, metadata=AT_LEAST_ONE)
    target_update_interval: int = field(default=150, metadata=AT_LEAST_ONE)
    loss: str = field(default="mse", metadata={"choices": ("huber", "mse")})
    max_grad_norm: float | None = field(default=None, metadata=POSITIVE)
    epsilon_start: float = field(default=0.06, metadata=UNIT_INTERVAL)
    epsilon_end: float = field(default=0.001, metadata=UNIT_INTERVAL)
    epsilon_decay_steps: int = field(default=3_000_000, metadata=NON_NEGATIVE)

    # The average policy Π and its reservoir M_SL.
    anticipatory: float = field(default=0.1, metadata=UNIT_INTERVAL)  # η: P(an episode is played by the best response)
    reservoir_size: int = field(default=2_000_000, metadata=AT_LEAST_ONE)  # capacity of M_SL
    average_hidden_sizes: tuple[int, ...] = field(default=(128,), metadata=AT_LEAST_ONE)  # ReLU torso of Π
    average_learning_rate: float = field(default=0.01, metadata=POSITIVE)
    average_optimizer: str = field(default="sgd", metadata={"choices": ("sgd", "adam")})
    average_batch_size: int = field(default=128, metadata=AT_LEAST_ONE)
    average_learning_starts: int = field(default=1_000, metadata=NON_NEGATIVE)  # moves in M_SL before Π learns
    average_train_frequency: int = field(default=32, metadata=AT_LEAST_ONE)  # env steps between Π's training rounds
    average_gradient_steps: int = field(default=1, metadata=AT_LEAST_ONE)  # gradient steps of Π per round
    average_max_grad_norm: float | None = field(default=None, metadata=POSITIVE)  # None: no clipping

    def __post_init__(self) -> None:
        """Check every field against its bounds (errors name ``nfsp.<field>``)."""
        validate(self, "nfsp")

    def best_response_config(self) -> DQNConfig:
        """The DQN part of this config, as the `DQN` best response takes it."""
        return DQNConfig(**{f.name: getattr(self, f.name) for f in fields(DQNConfig)})


# --- the reservoir M_SL ------------------------------------------------------------------------


class ReservoirBuffer:
    """A uniform sample of a stream of (observation, action, legal mask) rows: reservoir sampling (Vitter's algorithm R).

    Row t of the stream (t = 0, 1, ...) fills slot t while t < capacity; later it replaces slot
    j ~ U{0, ..., t} if j < capacity and is dropped otherwise, so after n rows every one of them is
    held with the same probability capacity / n (a ring buffer would hold only the last ones).
    Minibatches are drawn uniformly with replacement. Arrays are numpy; `state_dict` holds the
    filled rows and the count of rows seen.
    """

    def __init__(self, capacity: int, obs_dim: int, num_actions: int) -> None:
        """An empty reservoir of `capacity` rows of `obs_dim` float32 features and `num_actions`-wide masks."""
        for name, value in (("capacity", capacity), ("obs_dim", obs_dim), ("num_actions", num_actions)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
                raise ConfigError(f"reservoir {name} must be a positive int, got {value!r}")
        self.capacity, self.obs_dim, self.num_actions = int(capacity), int(obs_dim), int(num_actions)
        # np.zeros maps pages lazily: a large reservoir costs memory only as it fills.
        self.obs = np.zeros((self.capacity, self.obs_dim), dtype=np.float32)
        self.actions = np.zeros(self.capacity, dtype=np.int64)
        self.legal_mask = np.zeros((self.capacity, self.num_actions), dtype=np.int8)
        self.seen = 0  # rows offered so far

    def __len__(self) -> int:
        return min(self.seen, self.capacity)

    def add(self, obs: np.ndarray, actions: np.ndarray, legal_mask: np.ndarray, rng: np.random.Generator) -> None:
        """Offer rows `[n, D]`, `[n]`, `[n, A]` in order; the replacement slots are drawn from `rng`."""
        n = len(actions)
        if obs.shape != (n, self.obs_dim) or legal_mask.shape != (n, self.num_actions):
            raise ConfigError(f"reservoir rows must be [n, {self.obs_dim}] observations and [n, {self.num_actions}] "
                              f"masks, got {obs.shape} and {legal_mask.shape}")
        if n == 0:
            return
        t = self.seen + np.arange(n)
        slots = t.copy()
        full = t >= self.capacity
        if full.any():
            slots[full] = rng.integers(0, t[full] + 1)
        rows = np.flatnonzero(slots < self.capacity)
        slots = slots[rows]
        # Two rows of one batch may draw the same slot: the later one must win, as if added one by one.
        _, last = np.unique(slots[::-1], return_index=True)
        keep = len(slots) - 1 - last
        slots, rows = slots[keep], rows[keep]
        self.obs[slots] = obs[rows]
        self.actions[slots] = actions[rows]
        self.legal_mask[slots] = legal_mask[rows]
        self.seen += n

    def sample(self, batch_size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`batch_size` rows drawn uniformly with replacement: (observations, actions, legal masks)."""
        if len(self) == 0:
            raise ConfigError("cannot sample from an empty reservoir")
        index = rng.integers(0, len(self), size=batch_size)
        return self.obs[index], self.actions[index], self.legal_mask[index]

    def state_dict(self) -> dict[str, Any]:
        """The filled rows, the count of rows seen and the shape of the reservoir."""
        size = len(self)
        return {"capacity": self.capacity, "obs_dim": self.obs_dim, "num_actions": self.num_actions, "seen": self.seen,
                "obs": self.obs[:size].copy(), "actions": self.actions[:size].copy(),
                "legal_mask": self.legal_mask[:size].copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()` (the shape must match)."""
        try:
            shape = (int(state["capacity"]), int(state["obs_dim"]), int(state["num_actions"]))
            seen = int(state["seen"])
            obs, actions, mask = (np.asarray(state[key]) for key in ("obs", "actions", "legal_mask"))
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"reservoir state is malformed: {error}") from None
        if shape != (self.capacity, self.obs_dim, self.num_actions):
            raise CheckpointError(f"reservoir state has (capacity, obs_dim, num_actions) {shape}, this reservoir "
                                  f"{(self.capacity, self.obs_dim, self.num_actions)}")
        size = min(seen, self.capacity)
        if seen < 0 or obs.shape != (size, self.obs_dim) or actions.shape != (size,) or mask.shape != (size, self.num_actions):
            raise CheckpointError(f"reservoir state rows do not match its count of {seen} rows seen")
        self.obs[:size], self.actions[:size], self.legal_mask[:size] = obs, actions, mask
        self.seen = seen


# --- policies ----------------------------------------------------------------------------------


def _legal(legal_mask: np.ndarray | None, batch: int, num_actions: int) -> np.ndarray:
    """The mask as bool `[B, A]` (all legal when None); ConfigError on a wrong width or a row with no legal action."""
    if legal_mask is None:
        return np.ones((batch, num_actions), dtype=bool)
    legal = np.asarray(legal_mask).reshape(batch, -1).astype(bool)
    if legal.shape[1] != num_actions:
        raise ConfigError(f"action mask has {legal.shape[1]} entries, the policy {num_actions} actions")
    if not legal.any(axis=1).all():
        raise ConfigError("a row of the action mask has no legal action")
    return legal


class AveragePolicy:
    """Π(s, ·): the average network's softmax over the legal actions, frozen (a `marl.core.DiscretePolicy`)."""

    def __init__(self, network: FrozenMLP, observation_space: Any, action_start: int, num_actions: int) -> None:
        """Wrap a frozen copy of the average network."""
        self.network = network
        self.observation_space = observation_space
        self.action_start = int(action_start)
        self.num_actions = int(num_actions)

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """Π's probabilities `[B, A]` (float64; zero on illegal actions)."""
        x = torch.as_tensor(encode_obs(np.asarray(obs), self.observation_space))
        logits = self.network(x).numpy().astype(np.float64)
        legal = _legal(legal_mask, len(logits), self.num_actions)
        shifted = np.where(legal, logits, -np.inf)
        weights = np.exp(shifted - shifted.max(axis=1, keepdims=True))  # exp(-inf) = 0 on illegal actions
        return weights / weights.sum(axis=1, keepdims=True)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """One legal action per observation, drawn from Π with `rng`."""
        return sample_actions(self.action_probabilities(obs, legal_mask), rng) + self.action_start


class BestResponseMoves:
    """Best-response moves recorded by exploring snapshots as they act, waiting for `NFSP.observe` to put them into M_SL.

    The learner shares this object with its exploring snapshots by reference; it is never
    replaced, only emptied. It cannot be pickled: the moves would be recorded in another process
    and never reach the learner.
    """

    def __init__(self) -> None:
        """No moves yet."""
        self.obs: list[np.ndarray] = []
        self.actions: list[np.ndarray] = []
        self.legal_mask: list[np.ndarray] = []

    def __len__(self) -> int:
        return sum(len(a) for a in self.actions)

    def record(self, obs: np.ndarray, actions: np.ndarray, legal_mask: np.ndarray) -> None:
        """Keep a batch of moves: encoded observations `[n, D]`, 0-based actions `[n]`, int8 masks `[n, A]`."""
        self.obs.append(obs)
        self.actions.append(actions)
        self.legal_mask.append(legal_mask)

    def take(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Every recorded move, in order, as three arrays (None if there is none); the record is emptied."""
        if not self.actions:
            return None
        out = np.concatenate(self.obs), np.concatenate(self.actions), np.concatenate(self.legal_mask)
        self.obs.clear()
        self.actions.clear()
        self.legal_mask.clear()
        return out

    def __reduce__(self) -> Any:
        """Refuse to be pickled (an exploring NFSP policy shipped to a Ray actor would lose its moves)."""
        raise MarlError("an exploring NFSP policy records its best-response moves into its learner as it acts and "
                        "cannot be sent to another process; collect with the local collector (executor kind local)")


class NFSPBehaviour(NeedsEpisodes):
    """NFSP's behaviour while it learns (a `marl.core.RecurrentPolicy`): per episode, the ε-greedy best response
    with probability η (its moves recorded for M_SL), the average policy Π otherwise.

    The state of a row is its episode's mode (True: best response); None, at an agent's first move
    of an episode, draws the mode from `rng`.
    """

    needs_episodes = "its episode's mode, picked once per episode"

    def __init__(self, best_response: DQNPolicy, average: AveragePolicy, anticipatory: float,
                 moves: BestResponseMoves) -> None:
        """The two frozen policies, η, and the learner's record of best-response moves."""
        self.best_response = best_response
        self.average = average
        self.anticipatory = float(anticipatory)
        self.moves = moves

    def act_recurrent(self, obs: np.ndarray, legal_mask: np.ndarray | None, states: list[Any], *,
                      rng: np.random.Generator) -> tuple[np.ndarray, list[Any]]:
        """Actions for a batch and each row's mode (step 3: drawn at the episode's first move, kept after)."""
        obs = np.asarray(obs)
        n = len(obs)
        if len(states) != n:
            raise MarlError(f"{len(states)} episode states for {n} observations")
        fresh = np.fromiter((s is None for s in states), dtype=bool, count=n)
        modes = np.fromiter((bool(s) for s in states), dtype=bool, count=n)
        if fresh.any():
            modes[fresh] = rng.random(int(fresh.sum())) < self.anticipatory
        mask = None if legal_mask is None else np.asarray(legal_mask).reshape(n, -1)
        actions = np.empty(n, dtype=np.int64)
        if modes.any():
            rows = np.flatnonzero(modes)
            rows_mask = None if mask is None else mask[rows]
            actions[rows] = self.best_response.act(obs[rows], rows_mask, rng=rng)
            # Step 5: the pairs (s, a) of best-response play, for the reservoir M_SL.
            legal = _legal(rows_mask, len(rows), self.average.num_actions).astype(np.int8)
            self.moves.record(encode_obs(obs[rows], self.average.observation_space),
                              actions[rows] - self.average.action_start, legal)
        if not modes.all():
            rows = np.flatnonzero(~modes)
            actions[rows] = self.average.act(obs[rows], None if mask is None else mask[rows], rng=rng)
        return actions, modes.tolist()


# --- the learner -------------------------------------------------------------------------------


class NFSP:
    """Neural Fictitious Self-Play for one agent with a Discrete action space; a `marl.core.Learner` (module docstring)."""

    algorithm = "nfsp"

    def __init__(self, config: NFSPConfig, observation_space: spaces.Space, action_space: spaces.Space, seed: int) -> None:
        """Best response (a DQN), average network, reservoir and generators for one agent (the uniform learner constructor)."""
        check_config("NFSP", config, NFSPConfig)
        if not isinstance(action_space, spaces.Discrete):
            raise ConfigError(f"nfsp: action_space must be gymnasium.spaces.Discrete, got {action_space}")
        self.config = config
        self.observation_space = observation_space
        self.action_space = action_space
        self.seed = check_seed(seed)
        self.obs_dim = obs_size(observation_space)
        self.num_actions = int(action_space.n)
        self.action_start = int(action_space.start)
        init_seq, best_response_seq, average_seq = np.random.SeedSequence([self.seed]).spawn(3)

        # Step 1: the best response, a DQN with its replay memory M_RL and target network.
        self.best_response = DQN(config.best_response_config(), observation_space, action_space,
                                 int(best_response_seq.generate_state(1)[0]))
        # Step 2: the average network Π and its reservoir M_SL.
        self.average = build_mlp(self.obs_dim, self.num_actions, config.average_hidden_sizes, torch_generator(init_seq))
        if config.average_optimizer == "adam":
            self.average_optimizer: torch.optim.Optimizer = torch.optim.Adam(self.average.parameters(),
                                                                             lr=config.average_learning_rate)
        else:
            self.average_optimizer = torch.optim.SGD(self.average.parameters(), lr=config.average_learning_rate)
        self.reservoir = ReservoirBuffer(config.reservoir_size, self.obs_dim, self.num_actions)
        self._rng = np.random.default_rng(average_seq)  # reservoir slots and SL minibatches
        self.moves = BestResponseMoves()  # shared with the exploring snapshots (step 5)

        self.num_average_steps = 0  # gradient steps of Π
        self._average_trained_until = 0  # env step up to which Π's training rounds have been accounted for

    # --- Learner protocol --------------------------------------------------------------------

    def policy(self, explore: bool = True) -> AveragePolicy | NFSPBehaviour:
        """Π (``explore=False``: what NFSP evaluates) or the behaviour that picks a mode per episode (step 3)."""
        average = AveragePolicy(FrozenMLP(self.average), self.observation_space, self.action_start, self.num_actions)
        if not explore:
            return average
        return NFSPBehaviour(self.best_response.policy(explore=True), average, self.config.anticipatory, self.moves)

    def observe(self, transitions: Transitions) -> None:
        """Step 4: every transition into M_RL; step 5: the recorded best-response moves into M_SL."""
        self.best_response.observe(transitions)
        moves = self.moves.take()
        if moves is not None:
            self.reservoir.add(*moves, self._rng)

    def update(self) -> dict[str, float]:
        """The DQN steps due (step 7) and Π's steps due (step 6); ``{}`` if neither was due."""
        metrics = self.best_response.update()
        c = self.config
        clock = self.best_response.num_env_steps
        rounds = clock // c.average_train_frequency - self._average_trained_until // c.average_train_frequency
        self._average_trained_until = clock
        if rounds > 0 and len(self.reservoir) >= max(c.average_batch_size, c.average_learning_starts):
            losses = [self.average_step() for _ in range(rounds * c.average_gradient_steps)]
            metrics["losses/average_cross_entropy"] = float(np.mean(losses))
            metrics["charts/average_gradient_steps"] = float(len(losses))
        if metrics:
            metrics["charts/reservoir_size"] = float(len(self.reservoir))
        return metrics

    # --- the update of Π ---------------------------------------------------------------------

    def average_step(self) -> float:
        """Step 6: one gradient step on E_{(s,a)~M_SL}[−log Π(s, a)], illegal logits masked; the loss."""
        c = self.config
        obs, actions, legal = self.reservoir.sample(c.average_batch_size, self._rng)
        logits = masked_logits(self.average(torch.from_numpy(obs)), torch.from_numpy(legal))
        loss = F.cross_entropy(logits, torch.from_numpy(actions))
        self.average_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if c.average_max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(self.average.parameters(), c.average_max_grad_norm)
        self.average_optimizer.step()
        self.num_average_steps += 1
        return float(loss.detach())

    def average_loss(self, obs: np.ndarray, actions: np.ndarray, legal_mask: np.ndarray | None = None) -> float:
        """The cross-entropy −log Π(s, a) averaged over raw rows (observations as the env gives them, env actions)."""
        x = torch.as_tensor(encode_obs(np.asarray(obs), self.observation_space))
        legal = torch.from_numpy(_legal(legal_mask, len(x), self.num_actions))
        with torch.no_grad():
            logits = masked_logits(self.average(x), legal)
            target = torch.as_tensor(np.asarray(actions, dtype=np.int64) - self.action_start)
            return float(F.cross_entropy(logits, target))

    # --- state -------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Config, the DQN's state, Π and its optimiser, the reservoir, the moves not yet observed, the generator, counters."""
        pending = self.moves.take()
        if pending is not None:  # reading the record must not consume it
            self.moves.record(*pending)
        return {
            "algorithm": self.algorithm,
            "config": asdict(self.config),
            "best_response": self.best_response.state_dict(),
            "average": {k: v.clone() for k, v in self.average.state_dict().items()},
            "average_optimizer": copy.deepcopy(self.average_optimizer.state_dict()),
            "reservoir": self.reservoir.state_dict(),
            "moves": None if pending is None else [array.copy() for array in pending],
            "rng": copy.deepcopy(self._rng.bit_generator.state),
            "num_average_steps": self.num_average_steps,
            "average_trained_until": self._average_trained_until,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`; the network and reservoir shapes must match this config."""
        try:
            if state["algorithm"] != self.algorithm:
                raise CheckpointError(f"state is from a {state['algorithm']} learner, this is {self.algorithm}")
            saved = dict(state["config"])
            for name in ("average_hidden_sizes", "reservoir_size", "average_optimizer"):
                mine, theirs = getattr(self.config, name), saved[name]
                if (tuple(theirs) if name == "average_hidden_sizes" else theirs) != mine:
                    raise CheckpointError(f"nfsp state has {name}={theirs!r}, this learner {mine!r}")
            self.best_response.load_state_dict(state["best_response"])
            self.average.load_state_dict(state["average"])
            # A copy: the optimiser keeps the loaded moment tensors and updates them in place.
            self.average_optimizer.load_state_dict(copy.deepcopy(state["average_optimizer"]))
            self.reservoir.load_state_dict(state["reservoir"])
            self.moves.take()  # emptied in place: the exploring snapshots share this object
            if state["moves"] is not None:
                obs, actions, legal = (np.asarray(array) for array in state["moves"])
                self.moves.record(obs, actions, legal)
            self._rng.bit_generator.state = state["rng"]
            self.num_average_steps = int(state["num_average_steps"])
            self._average_trained_until = int(state["average_trained_until"])
        except CheckpointError as error:
            message = str(error)
            raise CheckpointError(message if message.startswith("nfsp") else f"nfsp: {message}") from None
        except (KeyError, TypeError, ValueError, RuntimeError) as error:
            first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise CheckpointError(f"nfsp state is malformed: {first}") from None
        # Optimiser settings come from this config (a resumed run may change them), its moments from the state.
        for group in self.average_optimizer.param_groups:
            group["lr"] = self.config.average_learning_rate

