"""The kit of the discrete-action value learners: DQN and its distributional heads, R2D2, NEC, NFSP.

`DiscreteValueLearner` holds what they do alike, so that each algorithm file keeps only its own
steps: the uniform constructor's checks and spaces, the linear ε schedule over env steps, the
check of observed actions, the training-round clock (a round at every multiple of
``train_frequency`` env steps from ``learning_starts`` on), action masks as stored rows, the
hard or soft target update θ⁻ ← τθ + (1 − τ)θ⁻ (A13.148), and the frame of ``load_state_dict``
(the saved algorithm and the config fields that shape the state must agree; a malformed state
is a `CheckpointError` naming its first problem).

A subclass sets ``algorithm`` and ``_state_shaping_fields``, calls `_init_spaces` first in its
constructor and keeps ``num_env_steps`` and ``_trained_until`` (both start at 0); ε, the rounds
and the target update read the fields of its config of the same names.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from typing import Any, ClassVar

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from marl.buffers import PrioritizedReplayBuffer
from marl.core import Transitions
from marl.errors import CheckpointError, ConfigError
from marl.learners.off_policy import check_config, check_seed
from marl.networks import encode_obs, obs_size

__all__ = ["DiscreteValueLearner"]


class DiscreteValueLearner:
    """The shared parts of a value learner for one agent with a Discrete action space (module docstring)."""

    algorithm: ClassVar[str]
    _state_shaping_fields: ClassVar[tuple[str, ...]] = ()

    config: Any
    num_env_steps: int
    _trained_until: int

    def _init_spaces(self, config: Any, config_class: type, observation_space: spaces.Space,
                     action_space: spaces.Space, seed: int) -> None:
        """Check the config's type and the Discrete action space; keep the spaces, seed and sizes."""
        check_config(type(self).__name__, config, config_class)
        if not isinstance(action_space, spaces.Discrete):
            raise ConfigError(f"{self.algorithm}: action_space must be gymnasium.spaces.Discrete, got {action_space}")
        self.config = config
        self.observation_space = observation_space
        self.action_space = action_space
        self.seed = check_seed(seed)
        self.obs_dim = obs_size(observation_space)
        self.num_actions = int(action_space.n)
        self.action_start = int(action_space.start)

    @property
    def epsilon(self) -> float:
        """ε of the behaviour policy now: linear from epsilon_start to epsilon_end over epsilon_decay_steps env steps."""
        c = self.config
        if c.epsilon_decay_steps == 0:
            return float(c.epsilon_end)
        fraction = min(1.0, self.num_env_steps / c.epsilon_decay_steps)
        return float(c.epsilon_start + fraction * (c.epsilon_end - c.epsilon_start))

    def _count_steps(self, transitions: Transitions) -> int:
        """Check that the batch's actions are integers `[B]` of the action space, count its env steps, return B."""
        n = self._check_actions(transitions)
        self.num_env_steps += n
        return n

    def _check_actions(self, transitions: Transitions) -> int:
        """B, once the batch's actions are integers `[B]` of the action space (a ConfigError otherwise)."""
        n = len(transitions)
        if n == 0:
            return 0
        actions = np.asarray(transitions.actions)
        if actions.shape != (n,) or not np.issubdtype(actions.dtype, np.integer):
            raise ConfigError(f"{self.algorithm}: actions must be integers [B], got {actions.dtype} {actions.shape}")
        low, high = self.action_start, self.action_start + self.num_actions
        if actions.min() < low or actions.max() >= high:
            raise ConfigError(f"{self.algorithm}: actions must lie in [{low}, {high}), got {actions.min()}..{actions.max()}")
        return n

    def _due_gradient_steps(self) -> int:
        """Gradient steps of the training rounds due since the last call (``gradient_steps`` per round)."""
        c = self.config
        first = max(self._trained_until, c.learning_starts - 1)
        rounds = self.num_env_steps // c.train_frequency - first // c.train_frequency if self.num_env_steps > first else 0
        self._trained_until = max(self._trained_until, self.num_env_steps)
        return max(rounds, 0) * c.gradient_steps

    def _sample_minibatch(self, beta: float) -> tuple[Transitions, torch.Tensor]:
        """``batch_size`` rows of ``self.buffer`` and their importance weights `[B]`.

        Uniform with weights 1, or, from a `PrioritizedReplayBuffer`, drawn ∝ p^α with
        w = (N P(i))^−β over the largest weight (A13.154). Sampling draws from ``self._rng``.
        """
        size = self.config.batch_size
        if isinstance(self.buffer, PrioritizedReplayBuffer):
            batch = self.buffer.sample(size, self._rng, beta=beta)
            return batch, torch.as_tensor(batch.info["weights"], dtype=torch.float32)
        return self.buffer.sample(size, self._rng), torch.ones(size)

    def _round_metrics(self, logs: list[dict[str, float]]) -> dict[str, float]:
        """The gradient steps' logs averaged, with their count and ε."""
        metrics = {key: float(np.mean([log[key] for log in logs])) for key in logs[0]}
        metrics["charts/gradient_steps"] = float(len(logs))
        metrics["charts/epsilon"] = self.epsilon
        return metrics

    def _stored_rows(self, transitions: Transitions, info: dict[str, Any] | None = None) -> Transitions:
        """The rows as replay stores them: flat float32 observations, 0-based int64 actions, int8 masks always present."""
        n = len(transitions)
        obs = encode_obs(np.asarray(transitions.obs), self.observation_space)
        next_obs = encode_obs(np.asarray(transitions.next_obs), self.observation_space)
        if obs.shape != (n, self.obs_dim) or next_obs.shape != (n, self.obs_dim):
            raise ConfigError(f"{self.algorithm}: observations flatten to {obs.shape[1:]}, the observation space to ({self.obs_dim},)")
        return Transitions(
            obs=np.ascontiguousarray(obs, dtype=np.float32),
            actions=np.asarray(transitions.actions, dtype=np.int64) - self.action_start,
            rewards=np.asarray(transitions.rewards, dtype=np.float32),
            next_obs=np.ascontiguousarray(next_obs, dtype=np.float32),
            terminated=np.asarray(transitions.terminated, dtype=bool),
            truncated=np.asarray(transitions.truncated, dtype=bool),
            legal_mask=self._mask(transitions.legal_mask, n),
            next_legal_mask=self._mask(transitions.next_legal_mask, n),
            info={} if info is None else info,
        )

    def _mask(self, mask: np.ndarray | None, n: int) -> np.ndarray:
        """A legal-action mask as stored: int8 `[n, A]`, all ones when the game has none."""
        if mask is None:
            return np.ones((n, self.num_actions), dtype=np.int8)
        mask = np.asarray(mask).reshape(n, -1)
        if mask.shape[1] != self.num_actions:
            raise ConfigError(f"{self.algorithm}: action mask has {mask.shape[1]} entries, the action space {self.num_actions}")
        return mask.astype(bool).astype(np.int8)

    def _update_target(self) -> None:
        """θ⁻ ← τθ + (1 − τ)θ⁻ (A13.148): a hard copy at τ = 1."""
        with torch.no_grad():
            if self.config.tau == 1.0:
                self.target.load_state_dict(self.online.state_dict())
            else:
                for target, online in zip(self.target.parameters(), self.online.parameters()):
                    target.lerp_(online, self.config.tau)
        self.num_target_updates += 1

    def _clip_and_step(self, optimizer: torch.optim.Optimizer, module: nn.Module, loss: torch.Tensor) -> float:
        """One optimiser step on `loss` with `module`'s global gradient norm clipped at ``max_grad_norm``; the norm."""
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        limit = self.config.max_grad_norm
        grad_norm = torch.nn.utils.clip_grad_norm_(module.parameters(), limit if limit is not None else math.inf)
        optimizer.step()
        return float(grad_norm)

    # The counters a state holds (a leading underscore is dropped from the key): NEC counts writes, not target updates.
    _counters: tuple[str, ...] = ("num_env_steps", "num_gradient_steps", "num_target_updates", "_trained_until")

    def _counter_state(self) -> dict[str, int]:
        """The counters for ``state_dict`` (``_trained_until`` as ``trained_until``)."""
        return {name.lstrip("_"): int(getattr(self, name)) for name in self._counters}

    def _load_counters(self, state: dict[str, Any]) -> None:
        """Restore what `_counter_state` saved."""
        for name in self._counters:
            setattr(self, name, int(state[name.lstrip("_")]))

    def _resume_optimizer_settings(self) -> None:
        """Optimiser settings come from this config (a resumed run may change them), its moments from the state."""
        for group in self.optimizer.param_groups:
            group["lr"], group["eps"] = self.config.learning_rate, self.config.adam_eps

    @contextlib.contextmanager
    def _restoring(self, state: dict[str, Any]) -> Iterator[None]:
        """The frame of ``load_state_dict``: check the algorithm and the state-shaping fields, then run the body.

        Errors of a malformed state (a missing key, a wrong shape) become a `CheckpointError`.
        """
        try:
            if state["algorithm"] != self.algorithm:
                raise CheckpointError(f"state is from a {state['algorithm']} learner, this is {self.algorithm}")
            saved = dict(state["config"])
            for name in self._state_shaping_fields:
                mine, theirs = getattr(self.config, name), saved[name]
                if (tuple(theirs) if isinstance(mine, tuple) else theirs) != mine:
                    raise CheckpointError(f"{self.algorithm} state has {name}={theirs!r}, this learner {mine!r}")
            yield
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as error:
            first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise CheckpointError(f"{self.algorithm} state is malformed: {first}") from None
