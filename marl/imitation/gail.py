"""Adversarial imitation (A13.231–A13.233): GAIL and, from observations only, GAIfO, around any marl learner.

`AdversarialImitation` is a `marl.core.Learner` registered as ``"gail"`` (and as ``"gaifo"``,
the same learner with ``state_only`` set). It builds the generator, the learner named by
``inner`` (PPO by default, as in Ho & Ermon 2016, who used TRPO; any registered learner works),
and a discriminator D_ω, an MLP whose logit L_ω is high on expert data. It sits between the
collector and the generator:

  1. ``observe(transitions)`` scores every row with the discriminator as it stands and hands
     the generator the rows with the reward column replaced by A13.231's surrogate reward
     r = −log(1 − D_ω) = softplus(L_ω) (the `imitation` package's GAIL uses the same); the
     optional entropy term λH(π_θ) of A13.231 is the generator's own entropy bonus. The
     environment's reward is never seen by the generator; episode returns in a run stay the
     environment's. A13.232 derives this game from regularised max-ent IRL.
  2. It keeps the rows' discriminator inputs in a buffer of the last ``buffer_rows`` rows.
  3. ``update()`` runs the generator's update, then, once ``round_rows`` new rows have arrived
     since the last round, takes ``disc_updates`` Adam steps on the discriminator's logistic
     loss (A13.231) — each on ``batch_size`` expert rows and ``batch_size`` buffer rows, labels
     1 and 0 — the `imitation` package's round: generator on fresh rows, then discriminator.

What D sees. GAIL: the encoded observation and action (one-hot for Discrete actions), D(s, a).
GAIfO (Torabi, Warnell & Stone 2018; ``state_only``): the encoded observation and the next one,
D(s, s′), so the demonstrations' actions are never read — imitation from observation. Inputs are
standardised by the expert data's mean and standard deviation (fixed when the learner is
built; the `imitation` package keeps running statistics instead).

Bias. softplus(L) > 0, so every step earns reward: in tasks whose episodes end on failure
(CartPole) this is a survival bonus that helps, and in tasks with a goal that ends the episode
it would hold the agent back (Kostrikov et al. 2019). Both implementations share it.

A replay generator (SAC, TD3) works too: its rows keep the reward D gave them when they were
stored, as the `imitation` package's reward wrapper does (DAC, Kostrikov et al. 2019, rescores
them at sampling time instead); set ``round_rows`` then, since such a learner has no rollout.

``round_rows`` defaults to the generator's ``rollout_steps`` (its update period), ``buffer_rows``
to ``round_rows``: the discriminator learns from the generator's latest rollout, as in
`imitation` (``gen_replay_buffer_capacity`` = one round). ``state_dict()`` holds the generator's
state and the discriminator's weights, optimiser, buffer and generator, so a run resumes exactly.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces

from marl.core import Policy, Transitions
from marl.errors import CheckpointError, ConfigError
from marl.imitation.bc import demonstrations_for
from marl.imitation.demonstrations import Demonstrations
from marl.learners.off_policy import adam, build_mlp, check_config, check_seed, torch_generator
from marl.learners.registry import build_inner, learner_config, wrapper_error
from marl.networks import encode_obs
from marl.schema import check_value

__all__ = ["AdversarialImitation", "GAIfOConfig", "GAILConfig", "gail_reward"]

_SEED_STREAM = 0x6A11  # the discriminator's generators come from (seed, this); the generator learner gets `seed`


@dataclass
class GAILConfig:
    """The ``gail`` learner: the generator, the demonstrations, and the discriminator's network and schedule."""

    section: typing.ClassVar[str] = "gail"

    inner: str = "ppo"  # the generator (a name of marl.learners.registry)
    inner_config: dict[str, Any] = field(default_factory=dict)  # the generator's config overrides
    demonstrations: str | None = None  # a demonstrations file; None: handed in from Python
    agent: str | None = None  # imitate this recorded agent's rows only (None: every recorded agent's)
    episodes: int | None = field(default=None, metadata={"min": 1})  # the first N recorded episodes (None: all)
    state_only: bool = False  # GAIfO: D(s, s') instead of D(s, a)
    hidden_sizes: tuple[int, ...] = field(default=(32, 32), metadata={"min": 1})  # the discriminator's ReLU MLP
    learning_rate: float = field(default=1e-3, metadata={"min": 0.0, "exclusive_min": True})
    batch_size: int = field(default=256, metadata={"min": 1})  # expert rows (and as many generated) per step
    disc_updates: int = field(default=4, metadata={"min": 1})  # discriminator steps per round
    round_rows: int | None = field(default=None, metadata={"min": 1})  # None: the generator's rollout_steps
    buffer_rows: int | None = field(default=None, metadata={"min": 1})  # None: round_rows

    def __post_init__(self) -> None:
        """Field checks and the generator's name and config."""
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):
            setattr(self, f.name, check_value(f"{self.section}.{f.name}", getattr(self, f.name), hints[f.name],
                                              f.metadata))
        try:
            learner_config(self.inner, self.inner_config, self.section)
        except ConfigError as error:
            raise wrapper_error(error, self.section) from None


@dataclass
class GAIfOConfig(GAILConfig):
    """The ``gaifo`` learner: `GAILConfig` with the discriminator on (s, s′) — no actions needed."""

    section: typing.ClassVar[str] = "gaifo"

    state_only: bool = True

    def __post_init__(self) -> None:
        """GAILConfig's checks; ``state_only`` must stay true."""
        super().__post_init__()
        if not self.state_only:
            raise ConfigError("gaifo.state_only: GAIfO's discriminator sees states only; use learner gail for D(s, a)")


def gail_reward(logits: torch.Tensor) -> torch.Tensor:
    """r = −log(1 − D) = softplus(L) at discriminator logits L (A13.231's surrogate reward)."""
    return F.softplus(logits)


class AdversarialImitation:
    """GAIL / GAIfO around a generator learner (module docstring)."""

    algorithm = "gail"

    def __init__(self, config: GAILConfig, observation_space: spaces.Space, action_space: spaces.Space, seed: int,
                 *, demonstrations: Demonstrations | None = None) -> None:
        """The generator (built with `seed`), the demonstrations' inputs, and the discriminator."""
        check_config(type(self).__name__, config, GAILConfig)
        self.config = config
        self.observation_space = observation_space
        self.action_space = action_space
        self.seed = check_seed(seed)
        self.algorithm = "gaifo" if config.state_only else "gail"
        if not config.state_only and not isinstance(action_space, (spaces.Discrete, spaces.Box)):
            raise ConfigError(f"{config.section}: D(s, a) needs Discrete or Box actions, got {action_space}")
        self.inner = build_inner(config.section, config.inner, config.inner_config, observation_space, action_space,
                                 self.seed)
        demos = demonstrations_for(config.demonstrations, demonstrations, agent=config.agent, episodes=config.episodes,
                                   section=config.section)
        self.round_rows = config.round_rows or getattr(getattr(self.inner, "config", None), "rollout_steps", None)
        if self.round_rows is None:
            raise ConfigError(f"{config.section}.round_rows: learner {config.inner!r} has no rollout_steps; set round_rows")
        self.buffer_rows = int(config.buffer_rows or self.round_rows)
        expert = self._raw_features(demos.obs, demos.actions, demos.next_obs)
        self.mean = expert.mean(axis=0)
        std = expert.std(axis=0)
        self.std = np.where(std > 1e-8, std, 1.0)
        self.expert = torch.from_numpy(self._standardise(expert))
        sequence = np.random.SeedSequence([self.seed, _SEED_STREAM])
        init_seed, sample_seed = sequence.spawn(2)
        self.discriminator = build_mlp(expert.shape[1], 1, config.hidden_sizes, torch_generator(init_seed))
        self.optimizer = adam(self.discriminator.parameters(), config.learning_rate)
        self.rng = np.random.default_rng(sample_seed)
        self.buffer = np.zeros((0, expert.shape[1]), dtype=np.float32)  # the latest generated rows' inputs
        self.new_rows = 0  # rows observed since the last discriminator round
        self.rounds = 0
        self._reward_sum, self._reward_rows = 0.0, 0

    # --- the discriminator's inputs --------------------------------------------------------------

    def _raw_features(self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """D's input before standardisation: [enc(s), enc(s')] (state only) or [enc(s), action features]."""
        first = encode_obs(np.asarray(obs), self.observation_space).astype(np.float64)
        if self.config.state_only:
            second = encode_obs(np.asarray(next_obs), self.observation_space).astype(np.float64)
        elif isinstance(self.action_space, spaces.Discrete):
            index = np.asarray(actions).astype(np.int64).reshape(-1) - int(self.action_space.start)
            if index.min(initial=0) < 0 or index.max(initial=0) >= int(self.action_space.n):
                raise ConfigError(f"{self.config.section}: actions outside {self.action_space}")
            second = np.eye(int(self.action_space.n))[index]
        else:
            second = np.asarray(actions, dtype=np.float64).reshape(len(first), -1)
            if second.shape[1] != int(np.prod(self.action_space.shape)):
                raise ConfigError(f"{self.config.section}: actions of shape {np.shape(actions)} for {self.action_space}")
        return np.concatenate([first, second], axis=1)

    def _standardise(self, features: np.ndarray) -> np.ndarray:
        return ((features - self.mean) / self.std).astype(np.float32)

    def logits(self, transitions: Transitions) -> np.ndarray:
        """L_ω `[B]` of a batch (float64; high = expert-like)."""
        x = self._standardise(self._raw_features(transitions.obs, transitions.actions, transitions.next_obs))
        with torch.no_grad():
            return self.discriminator(torch.from_numpy(x)).squeeze(-1).double().numpy()

    # --- Learner protocol ------------------------------------------------------------------------

    def policy(self, explore: bool = True) -> Policy:
        """The generator's policy."""
        return self.inner.policy(explore)

    def observe(self, transitions: Transitions) -> None:
        """Hand the generator the batch with softplus(L_ω) as its reward; keep the rows' inputs for D."""
        if len(transitions) == 0:
            self.inner.observe(transitions)
            return
        x = self._standardise(self._raw_features(transitions.obs, transitions.actions, transitions.next_obs))
        with torch.no_grad():
            rewards = gail_reward(self.discriminator(torch.from_numpy(x)).squeeze(-1)).double().numpy()
        self._reward_sum += float(rewards.sum())
        self._reward_rows += len(rewards)
        self.inner.observe(dataclasses.replace(transitions, rewards=rewards))
        self.buffer = np.concatenate([self.buffer, x])[-self.buffer_rows:]
        self.new_rows += len(transitions)

    def update(self) -> dict[str, float]:
        """The generator's update, then a discriminator round once ``round_rows`` new rows have arrived."""
        metrics = dict(self.inner.update())
        if self.new_rows >= self.round_rows:
            metrics.update(self._train_discriminator())
            self.new_rows = 0
            self.rounds += 1
        if metrics and self._reward_rows:
            metrics["charts/imitation_reward"] = self._reward_sum / self._reward_rows
            self._reward_sum, self._reward_rows = 0.0, 0
        return metrics

    def _train_discriminator(self) -> dict[str, float]:
        """``disc_updates`` Adam steps on the logistic loss, expert rows labelled 1 and generated rows 0 (A13.231)."""
        c = self.config
        loss = expert_logits = generated_logits = None
        for _ in range(c.disc_updates):
            expert = self.expert[torch.from_numpy(self.rng.integers(0, len(self.expert), c.batch_size))]
            generated = torch.from_numpy(self.buffer[self.rng.integers(0, len(self.buffer), c.batch_size)])
            expert_logits = self.discriminator(expert).squeeze(-1)
            generated_logits = self.discriminator(generated).squeeze(-1)
            loss = (F.binary_cross_entropy_with_logits(expert_logits, torch.ones_like(expert_logits))
                    + F.binary_cross_entropy_with_logits(generated_logits, torch.zeros_like(generated_logits))) / 2
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
        assert loss is not None and expert_logits is not None and generated_logits is not None
        accuracy = ((expert_logits > 0).float().mean() + (generated_logits < 0).float().mean()) / 2
        return {"losses/discriminator": float(loss.detach()), "charts/discriminator_accuracy": float(accuracy)}

    def state_dict(self) -> dict[str, Any]:
        """The generator's state and the discriminator's: weights, optimiser, buffer, counters, generator."""
        return {
            "algorithm": self.algorithm, "config": asdict(self.config), "inner": self.inner.state_dict(),
            "discriminator": self.discriminator.state_dict(), "optimizer": self.optimizer.state_dict(),
            "buffer": self.buffer.copy(), "new_rows": self.new_rows, "rounds": self.rounds,
            "rng": self.rng.bit_generator.state, "reward_sum": self._reward_sum, "reward_rows": self._reward_rows,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore everything `state_dict` holds; the state must come from the same generator and input size."""
        try:
            if state["algorithm"] != self.algorithm:
                raise CheckpointError(f"state is from a {state['algorithm']} learner, this is {self.algorithm}")
            if state["config"]["inner"] != self.config.inner:
                raise CheckpointError(f"{self.algorithm} state wraps {state['config']['inner']!r}, this learner "
                                      f"{self.config.inner!r}")
            buffer = np.asarray(state["buffer"], dtype=np.float32)
            if buffer.ndim != 2 or buffer.shape[1] != self.expert.shape[1]:
                raise CheckpointError(f"{self.algorithm} state's discriminator inputs have shape {buffer.shape}")
            self.inner.load_state_dict(state["inner"])
            self.discriminator.load_state_dict(state["discriminator"])
            self.optimizer.load_state_dict(state["optimizer"])
            self.buffer = buffer
            self.new_rows, self.rounds = int(state["new_rows"]), int(state["rounds"])
            self.rng.bit_generator.state = state["rng"]
            self._reward_sum, self._reward_rows = float(state["reward_sum"]), int(state["reward_rows"])
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError) as error:
            raise CheckpointError(f"malformed {self.algorithm} state: {error!r}") from None
