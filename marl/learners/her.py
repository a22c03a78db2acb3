"""Hindsight experience replay (HER, A13.249; Andrychowicz et al. 2017) around an off-policy learner with a replay.

The policy is goal-conditioned, π(a | s, g) (A13.246: the goal is part of the observation). HER's
steps as A13.249 numbers them: 1-3 are the inner learner's (an episode with its goal, every step
stored as it came); 4-5 are this wrapper's hindsight relabelling (A13.248, A13.250): goals the
episode achieved, the rewards recomputed for each, the relabelled steps stored too; 6, minibatches
from the shared replay, is the inner learner's update.

`HindsightLearner` is a `marl.core.Learner` registered as ``"her"``. It builds the learner named
by ``inner`` (the DQN family — ``dqn``, ``twin_dqn``, ``c51``, ... with one-step targets — or
``ddpg``, ``td3``, ``sac``: any learner with ``observe_relabeled``) and
hands it every batch as it comes. It also keeps each (env copy, agent) stream's current episode;
when the episode ends (terminated, truncated, or cut by a new episode id) every step t of it is
stored again with goals the episode did reach:

- ``future``: ``k`` goals, each the goal achieved after a step t′ drawn uniformly from t .. T−1
  (the paper's best strategy, k = 4 there);
- ``episode``: ``k`` goals achieved after steps drawn from the whole episode;
- ``final``: the goal achieved at the episode's end (one per step).

A relabelled step replaces the desired goal in both its observation and its next observation,
and gets the reward and the end of the goal it now has: ``success_reward`` and (with
``terminate_on_success``) termination where the goal achieved after the step is within
``tolerance`` of it in every coordinate, ``failure_reward`` otherwise; a relabelled step that
does not succeed keeps the original step's truncation. These rows reach the inner learner through
its ``observe_relabeled``: they fill its replay without moving its clock (ε, learning starts and
training frequency count env steps only).

Goals in the observation. A goal-conditioned game serves flat observations whose first
``goal_size`` entries are the goal achieved (the state, in bit flipping) and whose last
``goal_size`` are the desired goal (default: half the observation each), as
`games.bit_flipping` does.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from gymnasium import spaces

from marl.buffers import EPISODE_ID, concat_transitions, index_transitions, stream_ids, transitions_from_state, transitions_state
from marl.core import Policy, Transitions
from marl.errors import CheckpointError, ConfigError
from marl.learners.off_policy import check_config, check_seed
from marl.learners.registry import build_inner, learner_config, wrapper_error
from marl.schema import check_value

__all__ = ["HERConfig", "HindsightLearner", "relabel_episode"]

STRATEGIES = ("future", "episode", "final")


@dataclass
class HERConfig:
    """The ``her`` learner: the wrapped learner, the relabelling strategy and the goal layout."""

    section = "her"

    inner: str  # the wrapped learner (a name of marl.learners.registry)
    inner_config: dict[str, Any] = field(default_factory=dict)  # the wrapped learner's config overrides
    strategy: str = field(default="future", metadata={"choices": STRATEGIES})
    k: int = field(default=4, metadata={"min": 1})  # relabelled goals per step (future, episode)
    goal_size: int | None = field(default=None, metadata={"min": 1})  # None: half the observation
    tolerance: float = field(default=0.0, metadata={"min": 0.0})  # reached: every |achieved − desired| <= this
    success_reward: float = field(default=0.0, metadata={"min": -math.inf, "exclusive_min": True,
                                                         "max": math.inf, "exclusive_max": True})
    failure_reward: float = field(default=-1.0, metadata={"min": -math.inf, "exclusive_min": True,
                                                          "max": math.inf, "exclusive_max": True})
    terminate_on_success: bool = True

    def __post_init__(self) -> None:
        """Field checks, then the inner learner's name and config."""
        hints = typing.get_type_hints(HERConfig)
        for f in dataclasses.fields(self):
            setattr(self, f.name, check_value(f"her.{f.name}", getattr(self, f.name), hints[f.name], f.metadata))
        try:
            learner_config(self.inner, self.inner_config, "her")
        except ConfigError as error:
            raise wrapper_error(error, "her") from None


def relabel_episode(episode: Transitions, config: HERConfig, goal_size: int, rng: np.random.Generator) -> Transitions:
    """The relabelled copies of one episode's steps (in time order), as the module docstring describes."""
    T = len(episode)
    obs = np.asarray(episode.obs, dtype=np.float32).reshape(T, -1)
    next_obs = np.asarray(episode.next_obs, dtype=np.float32).reshape(T, -1)
    achieved = next_obs[:, :goal_size]  # the goal reached after each step
    steps = np.arange(T)
    if config.strategy == "final":
        rows, picks = steps, np.full(T, T - 1)
    else:
        rows = np.repeat(steps, config.k)
        low = rows if config.strategy == "future" else np.zeros_like(rows)
        picks = low + np.floor(rng.random(len(rows)) * (T - low)).astype(np.int64)
    goals = achieved[picks]
    new_obs, new_next = obs[rows].copy(), next_obs[rows].copy()
    new_obs[:, -goal_size:] = goals
    new_next[:, -goal_size:] = goals
    success = np.all(np.abs(achieved[rows] - goals) <= config.tolerance, axis=1)
    rewards = np.where(success, config.success_reward, config.failure_reward).astype(np.float32)
    terminated = success if config.terminate_on_success else np.asarray(episode.terminated, dtype=bool)[rows]
    truncated = np.asarray(episode.truncated, dtype=bool)[rows] & ~terminated
    masks = None if episode.legal_mask is None else np.asarray(episode.legal_mask)[rows]
    next_masks = None if episode.next_legal_mask is None else np.asarray(episode.next_legal_mask)[rows]
    info = {key: np.asarray(value)[rows] for key, value in episode.info.items()}  # the original steps' stream ids
    return Transitions(new_obs, np.asarray(episode.actions)[rows], rewards, new_next, terminated, truncated,
                       masks, next_masks, info)


class HindsightLearner:
    """A replay learner (DQN family, DDPG, TD3, SAC), also fed the hindsight-relabelled steps of every episode."""

    algorithm = "her"

    def __init__(self, config: HERConfig, observation_space: spaces.Space, action_space: spaces.Space, seed: int) -> None:
        """The inner learner (built with `seed`), the goal layout and the relabelling generator."""
        check_config(type(self).__name__, config, HERConfig)
        self.config = config
        self.observation_space = observation_space
        self.action_space = action_space
        self.seed = check_seed(seed)
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ConfigError(f"her: goals live in a flat Box observation, got {observation_space}")
        size = int(observation_space.shape[0])
        self.goal_size = config.goal_size if config.goal_size is not None else size // 2
        if self.goal_size < 1 or 2 * self.goal_size > size:
            raise ConfigError(f"her.goal_size: {self.goal_size} achieved and {self.goal_size} desired entries do not "
                              f"fit an observation of {size}")
        self.inner = build_inner("her", config.inner, config.inner_config, observation_space, action_space, self.seed)
        if not hasattr(self.inner, "observe_relabeled"):
            raise ConfigError(f"her.inner: learner {config.inner!r} cannot take relabelled rows into a replay "
                              "(the DQN family and DDPG, TD3 and SAC can)")
        self.rng = np.random.default_rng(np.random.SeedSequence([self.seed, 1]))
        self._episodes: dict[int, tuple[int | None, list[Transitions]]] = {}  # stream -> (episode id, its steps)
        self.num_relabeled = 0

    # --- Learner protocol ------------------------------------------------------------------------

    def policy(self, explore: bool = True) -> Policy:
        """The inner learner's policy."""
        return self.inner.policy(explore)

    def observe(self, transitions: Transitions) -> None:
        """Hand the batch to the inner learner; relabel and add every episode that ends in it."""
        self.inner.observe(transitions)
        n = len(transitions)
        if n == 0:
            return
        streams = stream_ids(transitions)
        episodes = transitions.info.get(EPISODE_ID)
        done = np.asarray(transitions.terminated, dtype=bool) | np.asarray(transitions.truncated, dtype=bool)
        finished: list[Transitions] = []
        for i in range(n):
            stream = int(streams[i])
            episode = None if episodes is None else int(episodes[i])
            current = self._episodes.get(stream)
            if current is not None and current[0] != episode:  # a new episode id without a flag: a cut
                finished.append(concat_transitions(self._episodes.pop(stream)[1]))
                current = None
            if current is None:
                current = self._episodes[stream] = (episode, [])
            current[1].append(index_transitions(transitions, np.array([i])))
            if done[i]:
                finished.append(concat_transitions(self._episodes.pop(stream)[1]))
        for episode_steps in finished:
            relabeled = relabel_episode(episode_steps, self.config, self.goal_size, self.rng)
            self.inner.observe_relabeled(relabeled)
            self.num_relabeled += len(relabeled)

    def update(self) -> dict[str, float]:
        """The inner learner's update, and how many relabelled rows it has been given."""
        metrics = self.inner.update()
        if metrics:
            metrics["charts/relabeled_rows"] = float(self.num_relabeled)
        return metrics

    def state_dict(self) -> dict[str, Any]:
        """The inner learner's state, the relabelling generator and the episodes in flight."""
        pending = [[stream, episode, transitions_state(concat_transitions(steps))]
                   for stream, (episode, steps) in self._episodes.items()]
        return {"algorithm": self.algorithm, "config": asdict(self.config), "inner": self.inner.state_dict(),
                "rng": self.rng.bit_generator.state, "pending": pending, "num_relabeled": self.num_relabeled}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the inner learner, the generator and the episodes in flight; the saved wrapped learner must be this config's."""
        try:
            if state["algorithm"] != self.algorithm:
                raise CheckpointError(f"state is from a {state['algorithm']} learner, this is {self.algorithm}")
            if state["config"]["inner"] != self.config.inner:
                raise CheckpointError(f"her state wraps {state['config']['inner']!r}, this learner {self.config.inner!r}")
            self.inner.load_state_dict(state["inner"])
            self.rng.bit_generator.state = state["rng"]
            self._episodes = {int(stream): (None if episode is None else int(episode), [transitions_from_state(steps)])
                              for stream, episode, steps in state["pending"]}
            self.num_relabeled = int(state["num_relabeled"])
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"malformed her state: {error!r}") from None
