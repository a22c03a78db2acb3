"""MBPO, model-based policy optimisation (Janner et al. 2019): SAC trained on short branches of a learned model.

The general scheme of A13.208 with a probabilistic ensemble as the world model (A13.203, A13.207,
A13.209: `marl.models.world_model.ProbabilisticEnsemble`) and SAC (A13.193) as the planner that
learns from simulated experience — dreaming in A13.210's sense, in the real observation space.
`MBPO` is a `marl.core.Learner` registered as ``"mbpo"``; it composes a `marl.learners.sac.SAC`
(built from the SAC fields of its config: ``learning_starts``, ``batch_size``, the learning rates,
``gradient_steps`` = G per ``train_frequency`` env steps, ...) and runs, per env step:

1. act with SAC's exploring policy (uniform random for the first ``learning_starts`` steps) and
   store the real transition in SAC's replay D_env (``observe``);
2. every ``model_train_every`` env steps once learning has started (and at its first update),
   retrain the ensemble on all of D_env (A13.208 step 2; holdout early stopping and elites as in
   `ProbabilisticEnsemble.train_on`), then
3. branch: draw ``rollout_batch_size`` states uniformly from D_env and roll the model out from
   each for k steps under SAC's current stochastic policy, one elite per row and step (TS1),
   storing every imagined transition in the model replay D_model; a branch stops where the
   model (or the known ``termination_fn``) says the episode ended. k grows linearly from
   ``rollout_min_length`` at env step ``rollout_length_start`` to ``rollout_max_length`` at
   ``rollout_length_end`` (MBPO's schedule). D_model is a ring of
   ``model_retain_rounds`` × ``rollout_batch_size`` × ``rollout_max_length`` rows, so it keeps
   about the last ``model_retain_rounds`` rounds of branches (MBPO resizes it as k grows and
   keeps a number of epochs' worth);
4. the G SAC gradient steps due (`marl.learners.sac.SAC.update_step`, unchanged), each on a
   minibatch of ``batch_size`` rows: a fraction ``real_ratio`` from D_env, the rest from D_model
   (all from D_env while D_model is empty).

Imagined observations are clipped to the observation Box's finite bounds (a known constraint of
the task, not learned); imagined rows whose prediction is not finite are dropped. The imagined
transitions are never truncated: SAC bootstraps from their s′ unless the model terminated them.
Observations must be a Box (vector observations); actions a bounded Box (SAC's continuous
case) — MBPO's model is a Gaussian over real vectors.

What is kept from the paper: the ensemble of 7 probabilistic networks with 5 elites, learned
log-variance bounds, holdout early stopping, branched rollouts from real states with a linear
length schedule, the real/model mix of 5 %, G gradient steps per env step. What differs: the
defaults are sized for small tasks (3×200 layers, 10,000 branches a round), D_model has a fixed
capacity, and termination is a learned head unless a ``termination_fn`` is given (MBPO uses a
hand-written one per task).

Multi-agent games. Each agent runs its own MBPO (`marl.independent.IndependentLearners`, which
the run builds for ``learner: mbpo``): by default its world model predicts its own next
observation and reward from its own observation and action, the other agents folded into the
dynamics — in a joint game a moving target as they learn. With ``context_key`` set, the model
also takes the other agents' actions as input: the real transitions must carry them as
``info[context_key]`` (a float row per transition), which `with_other_actions` adds to per-agent
batches (rows matched by env copy, episode and step); `JointMBPO` is a joint learner that does
that for every agent before handing each its batch (``train.trainer: joint_mbpo``, with
``trainer_config.context_key`` set; one `MBPOConfig` for every agent). In imagination the other agents' actions are
known only for the first step of a branch (recorded in D_env with the start state), so with
``context_key`` the branches are one step long (``rollout_max_length`` must be 1); longer
branches would need models of the other agents' policies (Zhang et al. 2021, AORPO), which are
not built here.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import torch
from gymnasium import spaces

from marl.buffers import ENV_INDEX, EPISODE_ID, EPISODE_STEP
from marl.core import AgentID, GameHandle, Policy, Transitions
from marl.errors import CheckpointError, ConfigError
from marl.learners.off_policy import (
    AT_LEAST_ONE, NON_NEGATIVE, POSITIVE, UNIT_INTERVAL, TensorBatch, check_config, check_seed, mean_metrics,
    torch_generator,
)
from marl.learners.sac import SAC, SACConfig
from marl.models.world_model import ProbabilisticEnsemble, WorldModelConfig
from marl.envs import seed_int
from marl.networks import encode_obs
from marl.schema import validate

__all__ = ["ImaginedReplay", "JointMBPO", "MBPO", "MBPOConfig", "TerminationFn", "with_other_actions"]

_SEED_STREAM = 0x4B0  # MBPO's own generators come from (seed, this); its SAC gets `seed` itself
_SAC_FIELDS = tuple(f.name for f in dataclasses.fields(SACConfig))

# A known termination rule: (s, a in the unit box, s′) as float arrays [B, ·] -> terminated [B] bool.
TerminationFn = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass
class MBPOConfig(SACConfig):
    """SAC's fields (its update schedule is G = ``gradient_steps`` per env step) plus the model's and the branches'."""

    # The world model (`marl.models.world_model.WorldModelConfig`).
    model_ensemble_size: int = field(default=7, metadata=AT_LEAST_ONE)
    model_num_elites: int = field(default=5, metadata=AT_LEAST_ONE)
    model_hidden_sizes: tuple[int, ...] = field(default=(200, 200, 200), metadata=AT_LEAST_ONE)
    model_learning_rate: float = field(default=1e-3, metadata=POSITIVE)
    model_weight_decay: float = field(default=1e-5, metadata=NON_NEGATIVE)
    model_batch_size: int = field(default=256, metadata=AT_LEAST_ONE)
    model_holdout_ratio: float = field(default=0.2, metadata={"min": 0.0, "max": 0.9})
    model_max_holdout: int = field(default=5000, metadata=AT_LEAST_ONE)
    model_max_epochs: int = field(default=50, metadata=AT_LEAST_ONE)
    model_patience: int = field(default=5, metadata=AT_LEAST_ONE)
    model_predict_termination: bool = True
    model_train_every: int = field(default=250, metadata=AT_LEAST_ONE)  # env steps between retrainings
    # The branches.
    rollout_batch_size: int = field(default=10_000, metadata=AT_LEAST_ONE)  # start states per round
    rollout_min_length: int = field(default=1, metadata=AT_LEAST_ONE)  # k at rollout_length_start
    rollout_max_length: int = field(default=1, metadata=AT_LEAST_ONE)  # k from rollout_length_end on
    rollout_length_start: int = field(default=0, metadata=NON_NEGATIVE)  # env steps
    rollout_length_end: int = field(default=0, metadata=NON_NEGATIVE)
    model_retain_rounds: int = field(default=4, metadata=AT_LEAST_ONE)  # rounds of branches D_model holds
    real_ratio: float = field(default=0.05, metadata=UNIT_INTERVAL)  # share of D_env rows in SAC's minibatches
    context_key: str = ""  # info key of the other agents' actions, model input in joint games ("" = none)

    def __post_init__(self) -> None:
        """Check every field (errors name ``mbpo.<field>``) and the cross-field rules."""
        validate(self, "mbpo")
        if self.log_std_min >= self.log_std_max:
            raise ConfigError(f"mbpo.log_std_min: must be below mbpo.log_std_max, got {self.log_std_min} >= {self.log_std_max}")
        if self.model_num_elites > self.model_ensemble_size:
            raise ConfigError(f"mbpo.model_num_elites: {self.model_num_elites} elites in an ensemble of "
                              f"{self.model_ensemble_size}")
        if self.rollout_min_length > self.rollout_max_length:
            raise ConfigError(f"mbpo.rollout_min_length: {self.rollout_min_length} is above mbpo.rollout_max_length "
                              f"{self.rollout_max_length}")
        if self.rollout_length_end < self.rollout_length_start:
            raise ConfigError(f"mbpo.rollout_length_end: {self.rollout_length_end} is before mbpo.rollout_length_start "
                              f"{self.rollout_length_start}")
        if self.context_key and self.rollout_max_length != 1:
            raise ConfigError("mbpo.rollout_max_length: with a context_key (the other agents' actions) branches are one "
                              f"step long, since later actions of the others are unknown; got {self.rollout_max_length}")

    def sac_config(self) -> SACConfig:
        """The SAC part of this config."""
        return SACConfig(**{name: getattr(self, name) for name in _SAC_FIELDS})

    def model_config(self) -> WorldModelConfig:
        """The world model part of this config."""
        return WorldModelConfig(
            ensemble_size=self.model_ensemble_size, num_elites=self.model_num_elites, hidden_sizes=self.model_hidden_sizes,
            learning_rate=self.model_learning_rate, weight_decay=self.model_weight_decay, batch_size=self.model_batch_size,
            holdout_ratio=self.model_holdout_ratio, max_holdout=self.model_max_holdout, max_epochs=self.model_max_epochs,
            patience=self.model_patience, predict_termination=self.model_predict_termination,
        )

    def rollout_length(self, env_steps: int) -> int:
        """k at `env_steps`: linear from the min length at ``rollout_length_start`` to the max at ``rollout_length_end``."""
        if env_steps >= self.rollout_length_end:
            return self.rollout_max_length
        if env_steps <= self.rollout_length_start:
            return self.rollout_min_length
        fraction = (env_steps - self.rollout_length_start) / (self.rollout_length_end - self.rollout_length_start)
        return int(self.rollout_min_length + fraction * (self.rollout_max_length - self.rollout_min_length))


class ImaginedReplay:
    """D_model: a fixed-capacity ring of imagined transitions as tensors (unit-box actions, γ(1 − terminated)).

    Not `marl.buffers.ReplayBuffer`: that one stores environment `Transitions` (numpy, raw actions,
    termination flags and stream info); these rows are born as tensors in the world model's rollouts
    and are drawn many times per env step straight into SAC's `TensorBatch`, so they stay tensors.
    """

    _FIELDS = ("obs", "actions", "rewards", "next_obs", "bootstrap")

    def __init__(self, capacity: int, obs_dim: int, action_dim: int) -> None:
        """An empty ring of `capacity` rows."""
        self.capacity = int(capacity)
        shapes = {"obs": (obs_dim,), "actions": (action_dim,), "rewards": (), "next_obs": (obs_dim,), "bootstrap": ()}
        self.data = {name: torch.zeros((self.capacity, *shape)) for name, shape in shapes.items()}
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, rows: Mapping[str, torch.Tensor]) -> None:
        """Append rows (every field the same length; the oldest are overwritten)."""
        n = len(rows["obs"])
        start = max(0, n - self.capacity)
        slots = (self.pos + torch.arange(n - start)) % self.capacity
        for name in self._FIELDS:
            self.data[name][slots] = rows[name][start:].to(torch.float32)
        self.pos = int((self.pos + n - start) % self.capacity)
        self.size = min(self.capacity, self.size + n - start)

    def sample(self, batch_size: int, rng: np.random.Generator) -> TensorBatch:
        """`batch_size` rows drawn uniformly with replacement."""
        index = torch.as_tensor(rng.integers(0, self.size, size=batch_size))
        return TensorBatch(**{name: self.data[name][index] for name in self._FIELDS})

    def state_dict(self) -> dict[str, Any]:
        """The filled rows, position and capacity."""
        return {"capacity": self.capacity, "pos": self.pos, "size": self.size,
                "data": {name: value[: self.size].clone() for name, value in self.data.items()}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()` (the capacity and row shapes must match)."""
        if int(state["capacity"]) != self.capacity:
            raise CheckpointError(f"model replay state has capacity {state['capacity']}, this one {self.capacity}")
        size = int(state["size"])
        for name in self._FIELDS:
            value = torch.as_tensor(state["data"][name])
            if value.shape != (size, *self.data[name].shape[1:]):
                raise CheckpointError(f"model replay field {name} has shape {tuple(value.shape)}")
            self.data[name][:size] = value
        self.pos, self.size = int(state["pos"]), size


def concat_batches(parts: Sequence[TensorBatch]) -> TensorBatch:
    """The rows of `parts` in order (no masks: MBPO's action spaces are Boxes)."""
    return TensorBatch(*(torch.cat([getattr(p, name) for p in parts]) for name in ImaginedReplay._FIELDS))


class MBPO:
    """MBPO (module docstring) for one agent: a SAC learner, a probabilistic ensemble and a model replay."""

    algorithm = "mbpo"

    def __init__(self, config: MBPOConfig, observation_space: Any, action_space: Any, seed: int,
                 termination_fn: TerminationFn | None = None) -> None:
        """SAC (seeded with `seed`), then the ensemble and D_model (from `seed` and a stream of MBPO's own)."""
        check_config(type(self).__name__, config, MBPOConfig)
        if not isinstance(observation_space, spaces.Box):
            raise ConfigError(f"mbpo models vector observations (a Box), got {observation_space}")
        if not isinstance(action_space, spaces.Box):
            raise ConfigError(f"mbpo needs a Box action space (its model is Gaussian over vectors), got {action_space}")
        self.config = config
        self.observation_space, self.action_space = observation_space, action_space
        self.seed = check_seed(seed)
        self.sac = SAC(config.sac_config(), observation_space, action_space, self.seed)
        assert self.sac.scaling is not None
        self.obs_dim, self.action_dim = self.sac.obs_dim, self.sac.scaling.dim
        self.termination_fn = termination_fn
        self.context_dim: int | None = None if config.context_key else 0  # set by the first batch that carries it
        init_seq, noise_seq, rng_seq = np.random.SeedSequence([self.seed, _SEED_STREAM]).spawn(3)
        self._init_generator = torch_generator(init_seq)
        self.generator = torch_generator(noise_seq)  # imagined actions and model noise
        self.rng = np.random.default_rng(rng_seq)  # branch starts, D_model minibatches, holdout splits
        self.model: ProbabilisticEnsemble | None = None if config.context_key else self._build_model(0)
        capacity = config.model_retain_rounds * config.rollout_batch_size * config.rollout_max_length
        self.imagined = ImaginedReplay(capacity, self.obs_dim, self.action_dim)
        low = np.asarray(observation_space.low, np.float32).reshape(-1)
        high = np.asarray(observation_space.high, np.float32).reshape(-1)
        self._obs_low = torch.as_tensor(np.where(np.isfinite(low), low, -np.inf))
        self._obs_high = torch.as_tensor(np.where(np.isfinite(high), high, np.inf))
        self.model_trained_at = -1  # env step of the last retraining (-1: never)
        self.model_trainings = 0
        self.last_rollout: dict[str, float] = {}

    def _build_model(self, context_dim: int) -> ProbabilisticEnsemble:
        self.context_dim = context_dim
        return ProbabilisticEnsemble(self.obs_dim, self.action_dim, context_dim, self.config.model_config(),
                                     self._init_generator)

    # --- Learner protocol ------------------------------------------------------------------------

    @property
    def env_steps(self) -> int:
        """Real transitions observed."""
        return self.sac.replay.env_steps

    def policy(self, explore: bool = True) -> Policy:
        """SAC's policy (uniform random while warming up when exploring)."""
        return self.sac.policy(explore)

    def observe(self, transitions: Transitions) -> None:
        """Store real transitions in D_env (SAC's replay); with a context_key they must carry the other agents' actions."""
        key = self.config.context_key
        if key and len(transitions):
            if key not in transitions.info:
                raise ConfigError(f"mbpo.context_key: the transitions carry no info[{key!r}] (the other agents' actions; "
                                  "see with_other_actions)")
            width = int(np.asarray(transitions.info[key]).reshape(len(transitions), -1).shape[1])
            if self.model is None:
                self.model = self._build_model(width)
            elif width != self.context_dim:
                raise ConfigError(f"mbpo: info[{key!r}] has {width} features, the model takes {self.context_dim}")
        self.sac.observe(transitions)

    def update(self) -> dict[str, float]:
        """Retrain and branch when due (steps 2-3), then SAC's G gradient steps on mixed minibatches (step 4)."""
        metrics: dict[str, float] = {}
        if not self.sac.replay.warming_up and len(self.sac.replay.buffer) >= 2 and (
                self.model_trained_at < 0 or self.env_steps - self.model_trained_at >= self.config.model_train_every):
            metrics.update(self.train_model())
            metrics.update(self.rollout())
        steps = [self.sac.update_step(self.minibatch()) for _ in range(self.sac.replay.due())]
        metrics.update(mean_metrics(steps))
        if metrics:
            metrics["charts/model_replay_rows"] = float(len(self.imagined))
        return metrics

    # --- the model and its branches ------------------------------------------------------------------

    def real_rows(self, transitions: Transitions) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Encoded observations and next observations `[B, D]` and the context `[B, C]` (or None) of real rows."""
        n = len(transitions)
        obs = encode_obs(transitions.obs, self.observation_space)
        next_obs = encode_obs(transitions.next_obs, self.observation_space)
        key = self.config.context_key
        context = np.asarray(transitions.info[key], np.float32).reshape(n, -1) if key else None
        return obs, next_obs, context

    def train_model(self) -> dict[str, float]:
        """Retrain the ensemble on all of D_env (A13.208 step 2)."""
        assert self.model is not None
        buffer = self.sac.replay.buffer
        rows = buffer.get(np.arange(len(buffer)))
        obs, next_obs, context = self.real_rows(rows)
        assert self.sac.scaling is not None
        actions = self.sac.scaling.to_unit(rows.actions)
        metrics = self.model.train_on(obs, actions, rows.rewards, next_obs, rows.terminated, context, self.rng)
        self.model_trained_at = self.env_steps
        self.model_trainings += 1
        return metrics

    def rollout(self) -> dict[str, float]:
        """Step 3: ``rollout_batch_size`` branches of k model steps from states of D_env under SAC's policy, into D_model."""
        assert self.model is not None
        length = self.config.rollout_length(self.env_steps)
        starts = self.sac.replay.buffer.sample(self.config.rollout_batch_size, self.rng)
        obs_np, _, context_np = self.real_rows(starts)
        obs = torch.as_tensor(obs_np)
        context = None if context_np is None else torch.as_tensor(context_np)
        gamma, rows, stored, ended = self.config.gamma, [], 0, 0
        for _ in range(length):
            if not len(obs):
                break
            with torch.no_grad():
                actions, _ = self.sac.actor.sample(obs, self.generator)
            step = self.model.sample(obs, actions, context, self.generator)
            next_obs = torch.clamp(step.next_obs, self._obs_low, self._obs_high)
            terminated = step.terminated
            if self.termination_fn is not None:
                known = self.termination_fn(obs.numpy(), actions.numpy(), next_obs.numpy())
                terminated = torch.as_tensor(np.asarray(known, dtype=bool).reshape(len(obs)))
            finite = torch.isfinite(next_obs).all(dim=1) & torch.isfinite(step.rewards)
            keep = finite
            rows.append({"obs": obs[keep], "actions": actions[keep], "rewards": step.rewards[keep],
                         "next_obs": next_obs[keep], "bootstrap": gamma * (~terminated[keep]).float()})
            stored += int(keep.sum())
            ended += int((terminated & finite).sum())
            going = finite & ~terminated
            obs = next_obs[going]
            context = None if context is None else context[going]
        if rows:
            self.imagined.add({name: torch.cat([r[name] for r in rows]) for name in ImaginedReplay._FIELDS})
        self.last_rollout = {"charts/rollout_length": float(length), "charts/rollout_rows": float(stored),
                             "charts/rollout_terminated": float(ended)}
        return dict(self.last_rollout)

    def minibatch(self) -> TensorBatch:
        """SAC's minibatch of ``batch_size`` rows: ``real_ratio`` of them from D_env, the rest from D_model."""
        size = self.config.batch_size
        n_real = size if not len(self.imagined) else int(round(self.config.real_ratio * size))
        parts = []
        if n_real:
            parts.append(self.sac.batch(self.sac.replay.buffer.sample(n_real, self.sac.replay.rng)))
        if size - n_real:
            parts.append(self.imagined.sample(size - n_real, self.rng))
        return concat_batches([TensorBatch(p.obs, p.actions, p.rewards, p.next_obs, p.bootstrap) for p in parts])

    # --- state -------------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """SAC's state (D_env in it), the ensemble's, D_model, MBPO's generators and counters."""
        return {
            "algorithm": self.algorithm, "config": asdict(self.config), "sac": self.sac.state_dict(),
            "context_dim": self.context_dim, "model": None if self.model is None else self.model.full_state(),
            "imagined": self.imagined.state_dict(), "generator": self.generator.get_state(),
            "init_generator": self._init_generator.get_state(), "rng": copy.deepcopy(self.rng.bit_generator.state),
            "extra": {"model_trained_at": self.model_trained_at, "model_trainings": self.model_trainings,
                      "last_rollout": dict(self.last_rollout)},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()` (CheckpointError when it is another learner's or does not fit)."""
        try:
            if state["algorithm"] != self.algorithm:
                raise CheckpointError(f"state is from a {state['algorithm']} learner, this is {self.algorithm}")
            self.sac.load_state_dict(state["sac"])
            if state["model"] is not None:
                if self.model is None:
                    self.model = self._build_model(int(state["context_dim"]))
                self.model.load_full_state(state["model"])
            self.imagined.load_state_dict(state["imagined"])
            self.generator.set_state(torch.as_tensor(state["generator"], dtype=torch.uint8).clone())
            self._init_generator.set_state(torch.as_tensor(state["init_generator"], dtype=torch.uint8).clone())
            self.rng.bit_generator.state = copy.deepcopy(state["rng"])
            extra = state["extra"]
            self.model_trained_at = int(extra["model_trained_at"])
            self.model_trainings = int(extra["model_trainings"])
            self.last_rollout = {str(k): float(v) for k, v in extra["last_rollout"].items()}
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError) as error:
            first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise CheckpointError(f"mbpo learner state is malformed: {first}") from None


# --- joint games: the other agents' actions as model inputs --------------------------------------------


def with_other_actions(parts: Mapping[AgentID, Transitions], agents: Sequence[AgentID], key: str,
                       unit: Mapping[AgentID, Callable[[np.ndarray], np.ndarray]]) -> dict[AgentID, Transitions]:
    """Each agent's rows with ``info[key]``: the other agents' actions at the same env step, flattened, in `agents` order.

    Rows are matched by (env_index, episode_id, episode_step); `unit` maps an agent's env actions
    to the float vector the models take (e.g. its SAC's unit-box map). Rows some agent lacks raise
    a ConfigError: in a simultaneous-move game every agent acts at every step.
    """
    keyed: dict[AgentID, dict[tuple[int, int, int], int]] = {}
    for agent in agents:
        info = parts[agent].info
        if not all(k in info for k in (ENV_INDEX, EPISODE_ID, EPISODE_STEP)):
            raise ConfigError(f"{agent}'s transitions lack env_index / episode_id / episode_step to match agents by")
        ids = zip(*(np.asarray(info[k]).tolist() for k in (ENV_INDEX, EPISODE_ID, EPISODE_STEP)))
        keyed[agent] = {tuple(row): i for i, row in enumerate(ids)}  # type: ignore[misc]
    flat = {agent: np.asarray(unit[agent](np.asarray(parts[agent].actions)), np.float32).reshape(len(parts[agent]), -1)
            for agent in agents}
    out = {}
    for agent in agents:
        columns = []
        for row_id in keyed[agent]:
            try:
                columns.append(np.concatenate([flat[other][keyed[other][row_id]] for other in agents if other != agent]))
            except KeyError:
                raise ConfigError(f"an env step of {agent} has no matching row of every other agent") from None
        other = np.stack(columns) if columns else np.zeros((0, 0), np.float32)
        out[agent] = dataclasses.replace(parts[agent], info={**parts[agent].info, key: other})
    return out


class JointMBPO:
    """A joint trainer of one MBPO per agent whose models take the other agents' actions (registered as ``joint_mbpo``)."""

    algorithm = "joint_mbpo"

    def __init__(self, config: MBPOConfig, game: GameHandle, seed: int) -> None:
        """One MBPO per agent of `game` from the one `config` (its ``context_key`` must be set), seeded apart from `seed`."""
        check_config(type(self).__name__, config, MBPOConfig)
        if not config.context_key:
            raise ConfigError("mbpo.context_key: joint_mbpo feeds the other agents' actions to each model under an info key; "
                              "set one (e.g. other_actions)")
        self.config = config
        self.game = game
        self.trained_agents = list(game.agents)
        self.learners = {agent: MBPO(config, game.observation_spaces[agent], game.action_spaces[agent],
                                     seed_int(check_seed(seed), _SEED_STREAM, i))
                         for i, agent in enumerate(self.trained_agents)}
        self.key = config.context_key

    def policies(self, explore: bool = True) -> dict[AgentID, Policy]:
        """Every agent's SAC policy."""
        return {agent: learner.policy(explore) for agent, learner in self.learners.items()}

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """Add the other agents' actions to each agent's rows (`with_other_actions`), then hand each its batch."""
        units = {agent: learner.sac.scaling.to_unit for agent, learner in self.learners.items()}  # type: ignore[union-attr]
        joint = with_other_actions(transitions, self.trained_agents, self.key, units)
        for agent, learner in self.learners.items():
            learner.observe(joint[agent])

    def update(self) -> dict[str, float]:
        """Every agent's update, metrics keyed ``<agent>/<metric>``."""
        return {f"{agent}/{k}": v for agent, learner in self.learners.items() for k, v in learner.update().items()}

    def state_dict(self) -> dict[str, Any]:
        """Each agent's MBPO state."""
        return {"algorithm": self.algorithm, "agents": {agent: learner.state_dict() for agent, learner in self.learners.items()}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()` (CheckpointError when it is another trainer's or has other agents)."""
        if not isinstance(state, dict) or state.get("algorithm") != self.algorithm or not isinstance(state.get("agents"), dict):
            raise CheckpointError(f"state is not a {self.algorithm} trainer's")
        if set(state["agents"]) != set(self.learners):
            raise CheckpointError(f"joint MBPO state has agents {sorted(state['agents'])}, this one {sorted(self.learners)}")
        for agent, learner in self.learners.items():
            learner.load_state_dict(state["agents"][agent])
