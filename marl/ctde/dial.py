"""DIAL and RIAL (Foerster et al. 2016; seed A13.264, Communication Systems (DIAL)) on the switch riddle.

Both train a recurrent Q-network per prisoner (shared parameters by default, with the agent id
as an input) over batches of parallel episodes of `games.switch_riddle`, played in the batched
re-implementation `marl.ctde.switch_batch.BatchedSwitchRiddle`. The steps of A13.264, in order:

1. Network. Each day every prisoner's input is the sum of embeddings of its observation (in the
   room or not; the day), its agent id, its previous action and the incoming message (the
   switch: the message of yesterday's visitor, seen by today's visitor only). Two GRU layers of
   128 units carry the episode's history; an MLP head gives Q-values for the environment
   actions {none, tell} and the outgoing message (DIAL: one real value m; RIAL: Q-values of
   the two message bits).
2. DIAL's discretise/regularise unit (DRU). In training the message sent is
   sigmoid(m + N(0, sigma^2)) (sigma = 2), a real number that the next visitor's network takes
   as input, so the gradient of the receiver's TD loss flows back through the message into the
   sender's network (and across days through the GRU): the agents learn *what* to send by
   backpropagation. At test time, and for the target network, the message is the hard bit
   1[m > 0] — and evaluation puts that bit on the environment's switch and reads it back from
   the switch, so the learned protocol is a real 1-bit one.
3. RIAL: the message bit is a second action picked epsilon-greedily from its own Q-head and
   learned by Q-learning; nothing crosses agents but the bit.
4. Loss. Q-learning on whole episodes (no replay: the batch is fresh episodes, as in the paper),
   gamma = 1, with every prisoner's TD error: y_t = r_t + gamma (1 - terminated_t) max_u
   Q^-(h_{t+1}, u), where the max runs over the actions that prisoner has tomorrow (only the
   visitor may tell; the others' only action is "none"). The target network Q^- replays the
   same episode with its own hard messages and is copied from the online one every 100
   training steps. The loss is the squared TD error summed over days and prisoners, averaged
   over the batch; RMSProp (lr 5e-4) with per-element gradient clipping, epsilon = 0.05.

Counting. One *training step* plays one batch of ``batch_size`` (32) episodes and takes one
gradient step. Every episode slot is stepped for the T = 4n - 6 days of the riddle (an episode
that has ended idles, as in the paper's code), so a training step counts ``batch_size * T``
env steps: ``num_env_steps = training_steps * 32 * T`` (n = 3: 192 per step; n = 4: 320). The
days actually played (episodes end when someone tells) are reported as
``charts/days_played``. Only the last step of a run whose budget is not a multiple shrinks its
batch to fit.

`observe` is a no-op and `update` returns {}: DIAL must play its own episodes (the gradient
runs through messages *while* playing, so transitions collected by someone else would not do)
and `marl.train` drives it through `train_step` (`marl.core.SelfCollecting`).
`DIALPolicy` plays the learned agents in the PettingZoo env itself (recurrent: it keeps one
hidden state per batch row and restarts a row on day 0).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from games.switch_riddle import horizon as riddle_horizon
from games.switch_riddle import oracle_value
from marl.core import GameHandle, TrainStep
from marl.ctde.switch_batch import BatchedSwitchRiddle
from marl.errors import CheckpointError, ConfigError
from marl.schema import validate

__all__ = ["DIAL", "DIALConfig", "DIALPolicy", "RIAL", "RIALConfig", "CommQNetwork", "dru"]

NUM_ENV_ACTIONS = 2  # none, tell
_EXACT_EVAL_LIMIT = 1 << 12  # enumerate every schedule when there are at most this many (n = 3: 729)


# --- configuration -----------------------------------------------------------------------------


@dataclass
class DIALConfig:
    """Hyperparameters of DIAL (defaults: the paper's switch-riddle settings)."""

    section: ClassVar[str] = "dial"  # the key path that errors name

    hidden_size: int = field(default=128, metadata={"min": 1})  # GRU width (and embedding width)
    num_layers: int = field(default=2, metadata={"min": 1})  # stacked GRU layers
    batch_size: int = field(default=32, metadata={"min": 1})  # parallel episodes per training step
    learning_rate: float = field(default=5e-4, metadata={"min": 0.0, "exclusive_min": True})  # RMSProp step size
    rmsprop_alpha: float = field(default=0.95, metadata={"min": 0.0, "max": 1.0})  # RMSProp's squared-gradient averaging
    rmsprop_momentum: float = field(default=0.0, metadata={"min": 0.0, "max": 1.0})
    gamma: float = field(default=1.0, metadata={"min": 0.0, "max": 1.0})
    epsilon: float = field(default=0.05, metadata={"min": 0.0, "max": 1.0})  # ε-greedy on the env action (RIAL: and the bit)
    target_update_interval: int = field(default=100, metadata={"min": 1})  # training steps between target-network copies
    grad_clip: float = field(default=10.0, metadata={"min": 0.0, "exclusive_min": True})  # clip each gradient element to ±this
    sigma: float = field(default=2.0, metadata={"min": 0.0})  # DRU noise standard deviation (DIAL only)
    parameter_sharing: bool = True  # one network for all prisoners (agent id as input) or one each

    def __post_init__(self) -> None:
        """Check every field against its annotation and metadata; errors name ``dial.field`` (``rial.field``)."""
        validate(self, self.section)


@dataclass
class RIALConfig(DIALConfig):
    """Hyperparameters of RIAL: DIAL's, the message being a Q-learned action (``sigma`` unused)."""

    section: ClassVar[str] = "rial"


# Fields that fix what a state dict holds.
_SHAPING = ("hidden_size", "num_layers", "parameter_sharing")


# --- the network and the DRU ---------------------------------------------------------------------


def dru(message: torch.Tensor, sigma: float, train: bool, generator: torch.Generator | None = None) -> torch.Tensor:
    """DIAL's discretise/regularise unit: sigmoid(m + N(0, sigma^2)) in training, the bit 1[m > 0] otherwise."""
    if train:
        noise = torch.randn(message.shape, generator=generator) * sigma
        return torch.sigmoid(message + noise)
    return (message > 0).to(message.dtype)


class CommQNetwork(nn.Module):
    """Embeddings of (in room, day, agent id, previous action, message) summed -> GRU layers -> Q-values and message outputs."""

    def __init__(self, num_agents: int, days: int, message_outputs: int, hidden: int, layers: int) -> None:
        """Embeddings of width `hidden` for `num_agents` prisoners and `days` days, `layers` GRU cells, the head."""
        super().__init__()
        self.room = nn.Embedding(2, hidden)
        self.day = nn.Embedding(days, hidden)
        self.agent = nn.Embedding(num_agents, hidden)
        # Previous action token: 0 on day 0, else 1 + the agent's own Discrete(4) action of yesterday.
        self.previous = nn.Embedding(5, hidden)
        self.message = nn.Sequential(nn.Linear(1, hidden), nn.ReLU())
        self.cells = nn.ModuleList(nn.GRUCell(hidden, hidden) for _ in range(layers))
        self.head = nn.Sequential(nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, NUM_ENV_ACTIONS + message_outputs))

    def forward(
        self, room: torch.Tensor, day: int, agent: torch.Tensor, previous: torch.Tensor, message: torch.Tensor,
        hidden: list[torch.Tensor],
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """One day for a batch of rows: outputs ``[N, 2 + message_outputs]`` and the new hidden states."""
        x = self.room(room) + self.day.weight[day] + self.agent(agent) + self.previous(previous) + self.message(message[:, None])
        new = []
        for cell, h in zip(self.cells, hidden):
            x = cell(x, h)
            new.append(x)
        return self.head(x), new


# --- the trainer -----------------------------------------------------------------------------------


class DIAL:
    """DIAL on the n-prisoner switch riddle: a `marl.core.SelfCollecting` joint trainer (module docstring)."""

    differentiable = True  # DIAL: real-valued messages with gradients; RIAL: Q-learned bits

    def __init__(self, config: DIALConfig, game: GameHandle, seed: int) -> None:
        """Networks (and their target copies) initialised from `seed`; the batched riddle for `game`'s prisoners."""
        if game.game_id != "switch_riddle":
            raise ConfigError(f"train.game: {type(self).__name__.lower()} plays the switch riddle only, got {game.game_id!r}")
        self.config = config
        self.agents = list(game.agents)
        self.trained_agents = list(self.agents)
        self.n = len(self.agents)
        self.horizon = riddle_horizon(self.n)
        self.oracle = oracle_value(self.n)
        outputs = 1 if self.differentiable else 2
        count = 1 if config.parameter_sharing else self.n
        with torch.random.fork_rng(devices=[]):  # seed the initialisation without touching the global stream
            torch.manual_seed(seed)
            self.nets = nn.ModuleList(
                CommQNetwork(self.n, self.horizon, outputs, config.hidden_size, config.num_layers) for _ in range(count)
            )
        self.targets = copy.deepcopy(self.nets).requires_grad_(False)
        self.optimizer = torch.optim.RMSprop(
            self.nets.parameters(), lr=config.learning_rate, alpha=config.rmsprop_alpha, momentum=config.rmsprop_momentum
        )
        self.rng = np.random.default_rng(seed)  # schedules and epsilon-greedy draws
        self.noise = torch.Generator().manual_seed(seed)  # DRU noise
        self.train_steps = 0
        self.episodes = 0
        self.env = BatchedSwitchRiddle(self.n, config.batch_size, self.rng)

    # -- playing a batch of episodes --------------------------------------------------------------

    def _forward(self, nets: nn.ModuleList, room: torch.Tensor, day: int, previous: torch.Tensor,
                 message: torch.Tensor, hidden: list[torch.Tensor]) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """Every prisoner of every episode for one day: ``[B, n, outputs]`` (hidden states ``[B * n, H]`` per layer)."""
        batch = room.shape[0]
        agent = torch.arange(self.n).repeat(batch)
        if len(nets) == 1:
            out, hidden = nets[0](room.reshape(-1), day, agent, previous.reshape(-1), message.reshape(-1), hidden)
            return out.view(batch, self.n, -1), hidden
        outs, news = [], []
        for index, net in enumerate(nets):
            rows = slice(index, None, self.n)
            out, new = net(room[:, index], day, agent[rows], previous[:, index], message[:, index], [h[rows] for h in hidden])
            outs.append(out)
            news.append(new)
        # Rows are episode-major, agent-minor: interleave the per-agent results back.
        hidden = [torch.stack([new[layer] for new in news], dim=1).reshape(batch * self.n, -1) for layer in range(len(hidden))]
        return torch.stack(outs, dim=1), hidden

    def _play(self, env: BatchedSwitchRiddle, nets: nn.ModuleList, train: bool, visits: np.ndarray | None = None,
              epsilon: float = 0.0) -> dict[str, Any]:
        """Play one batch of episodes; with ``train`` the DRU is noisy and differentiable, else messages are hard bits."""
        batch = env.batch_size
        env.reset(visits)
        rows = torch.arange(batch)
        hidden = [torch.zeros(batch * self.n, self.config.hidden_size) for _ in self.nets[0].cells]
        previous = torch.zeros(batch, self.n, dtype=torch.long)
        incoming = torch.zeros(batch)  # the message on the switch for today's visitor
        record: dict[str, list] = {"q": [], "room": [], "alive": [], "reward": [], "terminated": [], "tell": [],
                                   "bit": [], "previous": [], "incoming": []}
        for day in range(self.horizon):
            alive = env.alive.copy()
            if not alive.any():
                break
            room = torch.from_numpy(env.in_room()).long()
            visitor = torch.from_numpy(env.visitor())
            message_in = room.float() * incoming[:, None]
            out, hidden = self._forward(nets, room, day, previous, message_in, hidden)
            q_visitor = out[rows, visitor, :NUM_ENV_ACTIONS].detach()
            tell = q_visitor.argmax(dim=1).numpy()
            if self.differentiable:
                logit = out[rows, visitor, NUM_ENV_ACTIONS]
                sent = dru(logit, self.config.sigma, train, self.noise)
                bit = (sent > 0.5).long().numpy()
            else:
                bit = out[rows, visitor, NUM_ENV_ACTIONS:].detach().argmax(dim=1).numpy()
            if epsilon > 0:
                tell = np.where(self.rng.random(batch) < epsilon, self.rng.integers(0, 2, batch), tell)
                if not self.differentiable:
                    bit = np.where(self.rng.random(batch) < epsilon, self.rng.integers(0, 2, batch), bit)
            _, reward, terminated = env.step(tell, bit)
            for key, value in (("q", out), ("room", room), ("alive", alive), ("reward", reward), ("terminated", terminated),
                               ("tell", tell), ("bit", bit), ("previous", previous), ("incoming", message_in)):
                record[key].append(value)
            if self.differentiable and train:
                incoming = sent  # the receiver's loss reaches the sender through this tensor
            else:
                incoming = torch.from_numpy(env.bit).float()  # the hard bit, read back off the switch
            code = 2 * torch.from_numpy(tell) + (0 if self.differentiable else torch.from_numpy(bit))
            previous = 1 + room * code[:, None]
        return record

    def _target_values(self, record: dict[str, Any]) -> torch.Tensor:
        """max_u Q^-(h_t, u) per day and prisoner ``[D, B, n]``, the target net replaying the episodes with hard messages."""
        days = len(record["q"])
        batch = record["room"][0].shape[0]
        rows = torch.arange(batch)
        values = []
        with torch.no_grad():
            hidden = [torch.zeros(batch * self.n, self.config.hidden_size) for _ in self.nets[0].cells]
            incoming = torch.zeros(batch)
            for day in range(days):
                room = record["room"][day]
                visitor = room.argmax(dim=1)
                out, hidden = self._forward(self.targets, room, day, record["previous"][day], room.float() * incoming[:, None], hidden)
                q = out[..., :NUM_ENV_ACTIONS]
                # Tomorrow's visitor may tell; the others' only action is "none".
                values.append(torch.where(room.bool(), q.max(dim=2).values, q[..., 0]))
                if self.differentiable:
                    sent = (out[rows, visitor, NUM_ENV_ACTIONS] > 0).float()
                else:
                    sent = torch.from_numpy(record["bit"][day]).float()  # the bit that was played
                # Where the visitor told, the episode is over and the message goes nowhere.
                incoming = torch.where(torch.from_numpy(record["tell"][day] == 0), sent, incoming)
        return torch.stack(values)

    def _loss(self, record: dict[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        """Squared TD errors summed over days and prisoners, averaged over the batch."""
        config = self.config
        days = len(record["q"])
        batch = record["room"][0].shape[0]
        next_values = self._target_values(record)
        total = torch.zeros(())
        abs_td = []
        for day in range(days):
            out, room = record["q"][day], record["room"][day]
            alive = torch.from_numpy(record["alive"][day]).float()
            reward = torch.from_numpy(record["reward"][day]).float()
            terminated = torch.from_numpy(record["terminated"][day]).float()
            bootstrap = next_values[day + 1] if day + 1 < days else torch.zeros(batch, self.n)
            target = reward[:, None] + config.gamma * (1.0 - terminated[:, None]) * bootstrap
            tell = torch.from_numpy(record["tell"][day])
            taken = torch.where(room.bool(), tell[:, None].expand(-1, self.n), torch.zeros_like(room))
            q_taken = out[..., :NUM_ENV_ACTIONS].gather(2, taken[..., None]).squeeze(2)
            td = (q_taken - target) * alive[:, None]
            total = total + td.pow(2).sum()
            abs_td.append(td.detach().abs().sum() / max(1.0, float(alive.sum()) * self.n))
            if not self.differentiable:
                # The message Q-head: only the visitor's bit counts, and only when it did not tell.
                bit = torch.from_numpy(record["bit"][day])
                q_bit = out[..., NUM_ENV_ACTIONS:].gather(2, bit[:, None, None].expand(-1, self.n, 1)).squeeze(2)
                mask = room.float() * alive[:, None] * (tell == 0).float()[:, None]
                total = total + ((q_bit - target) * mask).pow(2).sum()
        loss = total / batch
        return loss, {"td_abs": float(torch.stack(abs_td).mean())}

    # -- SelfCollecting ---------------------------------------------------------------------------

    def train_step(self, max_env_steps: int) -> TrainStep:
        """Play one batch of episodes (epsilon-greedy, noisy DRU) and take one RMSProp step on their TD loss."""
        config = self.config
        episodes = min(config.batch_size, max(1, int(max_env_steps) // self.horizon))
        env = self.env if episodes == config.batch_size else BatchedSwitchRiddle(self.n, episodes, self.rng)
        record = self._play(env, self.nets, train=True, epsilon=config.epsilon)
        loss, extra = self._loss(record)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_value_(self.nets.parameters(), config.grad_clip)
        self.optimizer.step()
        self.train_steps += 1
        self.episodes += episodes
        if self.train_steps % config.target_update_interval == 0:
            self.targets.load_state_dict(self.nets.state_dict())
        returns = env.episode_return.tolist()
        metrics = {
            "shared/losses/td": float(loss.detach()),
            "shared/losses/td_abs": extra["td_abs"],
            "shared/charts/epsilon": config.epsilon,
            "shared/charts/train_steps": float(self.train_steps),
            "shared/charts/days_played": float(env.length.sum()),
            "shared/charts/normalized_train_return": float(np.mean(returns)) / self.oracle,
        }
        return TrainStep(
            env_steps=episodes * self.horizon,
            metrics=metrics,
            returns={agent: list(returns) for agent in self.agents},
            lengths=[float(x) for x in env.length],
        )

    def _greedy_returns(self, visits: np.ndarray) -> np.ndarray:
        """Test-time returns (greedy, hard messages on the env's switch) of the episodes with these schedules."""
        out = []
        with torch.no_grad():
            for start in range(0, len(visits), 1024):
                chunk = visits[start:start + 1024]
                env = BatchedSwitchRiddle(self.n, len(chunk), np.random.default_rng(0))
                self._play(env, self.nets, train=False, visits=chunk)
                out.append(env.episode_return.copy())
        return np.concatenate(out)

    def evaluate(self, num_episodes: int, seed: int) -> dict[str, float]:
        """Test-time play over `num_episodes` seeded schedules: mean and normalised (/ oracle) return; exact when small."""
        visits = np.random.default_rng(seed).integers(0, self.n, size=(max(1, int(num_episodes)), self.horizon))
        returns = self._greedy_returns(visits)
        result = {
            "eval/mean_return": float(returns.mean()),
            "eval/normalized_return": float(returns.mean()) / self.oracle,
            "eval/oracle_value": self.oracle,
        }
        exact = self.exact_return()
        if exact is not None:
            result["eval/exact_return"] = exact
            result["eval/exact_normalized_return"] = exact / self.oracle
        return result

    def _all_schedules(self) -> np.ndarray | None:
        if self.n ** self.horizon > _EXACT_EVAL_LIMIT:
            return None
        grid = np.indices((self.n,) * self.horizon).reshape(self.horizon, -1).T
        return np.ascontiguousarray(grid)

    def exact_return(self) -> float | None:
        """The test-time policy's expected return over every schedule (all n^T equally likely); None when too many."""
        visits = self._all_schedules()
        return None if visits is None else float(self._greedy_returns(visits).mean())

    def describe_protocol(self, num_episodes: int = 4096, seed: int = 0) -> str:
        """The learned test-time protocol in words: what the visitor does by day, switch state and its own visit count."""
        visits = self._all_schedules()
        if visits is None:
            visits = np.random.default_rng(seed).integers(0, self.n, size=(num_episodes, self.horizon))
        env = BatchedSwitchRiddle(self.n, len(visits), np.random.default_rng(0))
        with torch.no_grad():
            record = self._play(env, self.nets, train=False, visits=visits)
        counts: dict[tuple[int, int, int], np.ndarray] = {}
        seen = np.zeros((len(visits), self.n), dtype=np.int64)
        for day in range(len(record["q"])):
            alive = record["alive"][day]
            visitor = visits[:, day]
            switch = record["incoming"][day].sum(dim=1).round().long().numpy()
            before = seen[np.arange(len(visits)), visitor]
            for b in np.flatnonzero(alive):
                key = (day, int(switch[b]), int(min(before[b], 2)))
                tally = counts.setdefault(key, np.zeros(3, dtype=np.int64))
                tally += (1, record["tell"][day][b], record["bit"][day][b] if record["tell"][day][b] == 0 else 0)
            seen[np.arange(len(visits))[alive], visitor[alive]] += 1
        visit_words = {0: "first visit", 1: "second visit", 2: "third or later visit"}
        lines = [f"{type(self).__name__} test-time protocol, n = {self.n} ({'all' if self._all_schedules() is not None else len(visits)} schedules):"]
        for (day, switch, before), (cases, tells, ons) in sorted(counts.items()):
            quiet = cases - tells
            action = f"tells {100 * tells / cases:.0f}%"
            if quiet:
                action += f", otherwise leaves the switch on {100 * ons / quiet:.0f}%"
            lines.append(f"  day {day + 1}, switch {'on ' if switch else 'off'}, {visit_words[before]:<20}: {action}  ({cases} cases)")
        return "\n".join(lines)

    # -- JointLearner -------------------------------------------------------------------------------

    def policies(self, explore: bool = True) -> dict[str, "DIALPolicy"]:
        """Each prisoner's recurrent policy for the PettingZoo env (hard messages; epsilon-greedy when exploring)."""
        epsilon = self.config.epsilon if explore else 0.0
        nets = copy.deepcopy(self.nets).requires_grad_(False)
        return {agent: DIALPolicy(self, nets, index, epsilon) for index, agent in enumerate(self.agents)}

    def observe(self, transitions: Any) -> None:
        """No-op: DIAL plays its own episodes (gradients run through messages while playing; see the module docstring)."""

    def update(self) -> dict[str, float]:
        """No-op ({}): learning happens in `train_step`."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        """Weights, target weights, optimiser, both RNGs and the counters (exact resume)."""
        return {
            "config": {name: getattr(self.config, name) for name in _SHAPING},
            "nets": self.nets.state_dict(),
            "targets": self.targets.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "rng": copy.deepcopy(self.rng.bit_generator.state),
            "noise": self.noise.get_state(),
            "train_steps": self.train_steps,
            "episodes": self.episodes,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`."""
        for name in _SHAPING:
            if state["config"][name] != getattr(self.config, name):
                raise CheckpointError(f"{type(self).__name__.lower()} checkpoint: {name} is {state['config'][name]!r}, the config says {getattr(self.config, name)!r}")
        self.nets.load_state_dict(state["nets"])
        self.targets.load_state_dict(state["targets"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.rng.bit_generator.state = copy.deepcopy(state["rng"])
        self.noise.set_state(torch.as_tensor(state["noise"], dtype=torch.uint8))
        self.train_steps = int(state["train_steps"])
        self.episodes = int(state["episodes"])


class RIAL(DIAL):
    """RIAL: DIAL's network and training with the message bit as a Q-learned action (no gradient across agents)."""

    differentiable = False


class DIALPolicy:
    """One prisoner's learned policy for the PettingZoo `switch_riddle`: actions ``2 * tell + bit``.

    Recurrent: it keeps a hidden state per batch row (row i = env copy i, as a lockstep collector
    calls it) and restarts a row whose observation shows day 0. The incoming message is the
    observation's switch bit, i.e. yesterday's visitor's hard message.
    """

    def __init__(self, owner: DIAL, nets: nn.ModuleList, index: int, epsilon: float) -> None:
        """Prisoner `index` of `owner`'s game played by (its network in) `nets`, ε-greedy with `epsilon`."""
        self.n = owner.n
        self.horizon = owner.horizon
        self.index = index
        self.epsilon = epsilon
        self.differentiable = owner.differentiable
        self.net = nets[0] if len(nets) == 1 else nets[index]
        self.layers = len(self.net.cells)
        self.width = owner.config.hidden_size
        self.hidden: list[torch.Tensor] = []
        self.previous = torch.zeros(0, dtype=torch.long)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """Actions for a batch of observations ``[B, 3]`` (one row per env copy, in the same order every day)."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1, 3)
        batch = len(obs)
        day = np.rint(obs[:, 2] * self.horizon).astype(np.int64)
        if len(self.previous) != batch:
            self.hidden = [torch.zeros(batch, self.width) for _ in range(self.layers)]
            self.previous = torch.zeros(batch, dtype=torch.long)
        restart = torch.from_numpy(day == 0)
        self.hidden = [torch.where(restart[:, None], torch.zeros_like(h), h) for h in self.hidden]
        self.previous = torch.where(restart, torch.zeros_like(self.previous), self.previous)
        room = torch.from_numpy(obs[:, 0] > 0.5).long()
        actions = np.zeros(batch, dtype=np.int64)
        with torch.no_grad():
            # Rows of one day go together; an env copy past its last day is clamped (its action is never used).
            for value in np.unique(np.minimum(day, self.horizon - 1)):
                rows = torch.from_numpy(np.flatnonzero(np.minimum(day, self.horizon - 1) == value))
                out, new = self.net(room[rows], int(value), torch.full((len(rows),), self.index), self.previous[rows],
                                    torch.from_numpy(obs[rows.numpy(), 1]), [h[rows] for h in self.hidden])
                for h, v in zip(self.hidden, new):
                    h[rows] = v
                tell = out[:, :NUM_ENV_ACTIONS].argmax(dim=1)
                bit = (out[:, NUM_ENV_ACTIONS] > 0).long() if self.differentiable else out[:, NUM_ENV_ACTIONS:].argmax(dim=1)
                if self.epsilon > 0:
                    tell = torch.where(torch.from_numpy(rng.random(len(rows)) < self.epsilon),
                                       torch.from_numpy(rng.integers(0, 2, len(rows))), tell)
                code = 2 * tell + (0 if self.differentiable else bit)
                self.previous[rows] = 1 + room[rows] * code
                actions[rows.numpy()] = (2 * tell + bit).numpy()
        return actions
