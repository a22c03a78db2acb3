"""h-DQN (Kulkarni et al. 2016): a meta-controller DQN picks subgoals, a goal-conditioned controller DQN reaches them.

The two-level structure of A13.247: the meta-controller π_high(g | s) chooses a subgoal g from a
finite set G at the slow time scale, and the universal low-level policy π_low(a | s, g) (A13.246)
acts at every step until g is reached or ``option_steps`` steps have passed. Each level is a DQN
(A13.144, `marl.learners.dqn`; its options — double, dueling, prioritised — are available to both
through ``meta`` and ``controller``). One episode, in the paper's order:

1. at the episode's start, and whenever the running subgoal has ended, the meta-controller
   observes s and picks g ε-greedily among the subgoals other than the one s already is;
2. the controller acts on (s, one-hot g); every step gives it the transition
   ((s, g), a, r_int, (s′, g)) with r_int = ``intrinsic_reward`` when s′ is g and 0 otherwise,
   terminated when g is reached or the episode terminates, truncated when the option's step
   budget or the episode's time limit cuts it;
3. when the subgoal ends, the meta-controller gets (s_start, g, Σ extrinsic rewards over the
   option, s_end), terminated or truncated as the episode is (one meta step per option, each
   discounted by the meta-controller's γ, as in the paper);
4. with ``relabel_subgoals`` (an addition to the paper: trajectory relabelling, A13.248) the
   controller's step is stored once more for every other subgoal g′, its reward and end
   recomputed for g′; these rows fill the replay without moving its clock. The controller's
   dynamics do not depend on the goal, so each row is a true transition for its g′;
5. both DQNs learn on their own clocks: the controller's counts env steps, the meta-controller's
   options (``learning_starts``, ``train_frequency`` and the ε decay of each are in those units).

HIRO (A13.253; Nachum et al. 2018), trainer ``hiro`` (`HIROConfig`), changes two things on the
same levels. A subgoal is held for ``option_steps`` steps whether reached or not (the controller
is rewarded at every step it is at g, and only the episode's end stops its return), and the
meta-controller's replayed options are corrected: when a minibatch is drawn, each option's
subgoal is replaced by the subgoal under which the current controller was likeliest to take the
option's actions (`HDQN._correct`), since the controller that acted then is not the one now. HIRO's
high level outputs continuous goal offsets (TD3) and its controller a dense distance reward; here
goals stay the discrete subgoal states of h-DQN, and the likelihood is that of an ε-greedy DQN.

Subgoals are states. The trainer is for single-agent games whose observation is a one-hot state
(the tabular Markov games of `games.markov_model`: `markov/four_rooms` among them), so the state
an observation is, is its argmax, and ``subgoals`` lists state indices (in the four-rooms task, the
hallways and the goal: h-DQN's subgoals are given, as the objects of its Montezuma's Revenge
experiment were). Evaluation plays both levels greedily. Episode e is seeded by (seed, e), the
actions' draws too, so a resumed run is the uninterrupted one; a train step plays whole episodes,
so the last one may pass the run's step budget by less than one episode.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from gymnasium import spaces

from marl.core import AgentID, GameHandle, TrainStep, Transitions
from marl.ctde.spaces import only_agent
from marl.errors import CheckpointError, ConfigError
from marl.learners.dqn import DQN, DQNConfig
from marl.schema import from_dict, validate

__all__ = ["HDQN", "HDQNConfig", "HIROConfig", "HierarchicalPolicy"]

SEGMENT = "hdqn_segment"  # the meta row's info key: the id of its option's states and actions

# What each level's DQN starts from beneath its overrides: the meta-controller's clock counts
# options, a few hundred per thousand env steps, so it starts and decays sooner than DQN's defaults.
META_DEFAULTS = {"hidden_sizes": (64,), "learning_starts": 100, "train_frequency": 1, "epsilon_decay_steps": 2_000,
                 "target_update_interval": 200, "buffer_size": 20_000, "batch_size": 32}
CONTROLLER_DEFAULTS = {"hidden_sizes": (64,), "learning_starts": 500, "train_frequency": 1,
                       "epsilon_decay_steps": 10_000, "target_update_interval": 500, "gamma": 0.95,
                       "epsilon_end": 0.1}


@dataclass
class HDQNConfig:
    """h-DQN: the subgoal states, the option's step budget, the intrinsic reward and each level's DQN overrides."""

    subgoals: list = field(default_factory=list)  # state indices (the argmax of a one-hot observation)
    option_steps: int = field(default=20, metadata={"min": 1})  # controller steps before a subgoal is given up
    intrinsic_reward: float = field(default=1.0, metadata={"min": 0.0, "exclusive_min": True})
    steps_per_train_step: int = field(default=500, metadata={"min": 1})  # env steps of whole episodes per train step
    relabel_subgoals: bool = True  # store every controller step for every subgoal too (A13.248)
    end_on_reach: bool = True  # a subgoal ends when reached (h-DQN); False: held for option_steps (HIRO)
    off_policy_correction: bool = False  # relabel replayed options' subgoals by the controller's likelihood (HIRO)
    meta: dict = field(default_factory=dict)  # DQNConfig overrides of the meta-controller, over META_DEFAULTS
    controller: dict = field(default_factory=dict)  # DQNConfig overrides of the controller, over CONTROLLER_DEFAULTS

    def __post_init__(self) -> None:
        """The field checks, then the subgoals' form (their range is checked against the game)."""
        validate(self, "hdqn")
        if not self.subgoals or any(isinstance(g, bool) or not isinstance(g, int) or g < 0 for g in self.subgoals):
            raise ConfigError("train.trainer_config.subgoals: a non-empty list of state indices (ints >= 0)")
        if len(set(self.subgoals)) != len(self.subgoals):
            raise ConfigError("train.trainer_config.subgoals: a state is listed twice")


@dataclass
class HIROConfig(HDQNConfig):
    """HIRO's recipe on the same two levels (trainer ``hiro``): subgoals held for ``option_steps`` and corrected in replay."""

    end_on_reach: bool = False
    off_policy_correction: bool = True


def _one_hot(index: int, size: int) -> np.ndarray:
    out = np.zeros(size, dtype=np.float32)
    out[index] = 1.0
    return out


class HierarchicalPolicy:
    """Both levels as one `marl.core.RecurrentPolicy`: the memory is (subgoal index, steps in it, state at its start)."""

    def __init__(self, meta: Any, controller: Any, subgoals: np.ndarray, option_steps: int,
                 end_on_reach: bool = True) -> None:
        """`meta` and `controller` are the two DQNs' policies (exploring or greedy)."""
        self.meta, self.controller = meta, controller
        self.subgoals = subgoals
        self.option_steps = int(option_steps)
        self.end_on_reach = bool(end_on_reach)

    def choose(self, obs: np.ndarray, rng: np.random.Generator) -> int:
        """Step 1: the meta-controller's subgoal for `obs` (a 1-D observation), never the state it already is."""
        mask = (self.subgoals != int(np.argmax(obs))).astype(np.int8)
        if not mask.any():
            mask[:] = 1
        return int(self.meta.act(obs[None], mask[None], rng=rng)[0])

    def controller_obs(self, obs: np.ndarray, goal: int) -> np.ndarray:
        """The controller's input: the observation and the subgoal's one-hot."""
        return np.concatenate([obs.astype(np.float32), _one_hot(goal, len(self.subgoals))])

    def ended(self, obs: np.ndarray, memory: tuple[int, int] | None) -> bool:
        """Whether the running subgoal is over: none yet, reached (with `end_on_reach`), or out of steps."""
        if memory is None or memory[1] >= self.option_steps:
            return True
        return self.end_on_reach and int(np.argmax(obs)) == int(self.subgoals[memory[0]])

    def act_recurrent(self, obs: np.ndarray, legal_mask: np.ndarray | None, states: list[Any], *,
                      rng: np.random.Generator) -> tuple[np.ndarray, list[Any]]:
        """One action per row, a new subgoal first where the row's has ended; the memory is (subgoal, steps taken)."""
        actions, memories = [], []
        for i, row in enumerate(np.asarray(obs)):
            memory = states[i]
            if self.ended(row, memory):
                memory = (self.choose(row, rng), 0)
            mask = None if legal_mask is None else np.asarray(legal_mask)[i : i + 1]
            actions.append(int(self.controller.act(self.controller_obs(row, memory[0])[None], mask, rng=rng)[0]))
            memories.append((memory[0], memory[1] + 1))
        return np.asarray(actions, dtype=np.int64), memories

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """Without memory every step starts a fresh subgoal (use `act_recurrent` to keep it)."""
        return self.act_recurrent(obs, legal_mask, [None] * len(obs), rng=rng)[0]


class HDQN:
    """A `marl.core.SelfCollecting` trainer: h-DQN's meta-controller and controller on a one-hot-state game."""

    def __init__(self, config: HDQNConfig, game: GameHandle, seed: int) -> None:
        """The two DQNs for the one agent of `game`; its observation must be a flat Box, its actions Discrete."""
        self.agent: AgentID = only_agent(game, "hdqn")
        observation_space, action_space = game.observation_spaces[self.agent], game.action_spaces[self.agent]
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ConfigError(f"train.trainer: hdqn needs a flat one-hot state observation, got {observation_space}")
        if not isinstance(action_space, spaces.Discrete):
            raise ConfigError(f"train.trainer: hdqn needs Discrete actions, got {action_space}")
        size = int(observation_space.shape[0])
        if max(config.subgoals) >= size:
            raise ConfigError(f"train.trainer_config.subgoals: state {max(config.subgoals)} is not one of the game's "
                              f"{size} states")
        self.config, self.handle, self.seed = config, game, int(seed)
        self.trained_agents: list[AgentID] = [self.agent]
        self.subgoals = np.asarray(config.subgoals, dtype=np.int64)
        k = len(self.subgoals)
        goal_space = spaces.Box(0.0, 1.0, shape=(size + k,), dtype=np.float32)
        meta = from_dict(DQNConfig, {**META_DEFAULTS, **config.meta}, "train.trainer_config.meta")
        controller = from_dict(DQNConfig, {**CONTROLLER_DEFAULTS, **config.controller}, "train.trainer_config.controller")
        self.meta = DQN(meta, observation_space, spaces.Discrete(k), self.seed)
        self.controller = DQN(controller, goal_space, action_space, self.seed + 1)
        self.env = game.make_env()
        self.episodes = 0
        self.env_steps = 0
        # HIRO's correction: each option's states and actions, by the id its meta row carries.
        self.segments: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.next_segment = 0
        self.relabelled = [0, 0]  # replayed meta rows whose subgoal the correction changed, and all it saw
        if config.off_policy_correction:
            self.meta.kept_info = (SEGMENT,)
            self.meta.minibatch_transform = self._correct

    def policy(self, explore: bool) -> HierarchicalPolicy:
        """Both levels' current policies as one recurrent policy."""
        return HierarchicalPolicy(self.meta.policy(explore), self.controller.policy(explore), self.subgoals,
                                  self.config.option_steps, self.config.end_on_reach)

    def _episode(self, seed_words: list[int], learn: bool, explore: bool,
                 logs: dict[str, list[float]] | None = None) -> tuple[float, int, int]:
        """One episode (steps 1-5 when `learn`) -> (extrinsic return, length, subgoals reached).

        `logs` collects the two DQNs' update metrics as ``hdqn_controller/<key>`` and ``hdqn_meta/<key>``.
        """
        logs = {} if logs is None else logs
        rng = np.random.default_rng([*seed_words, 1])
        observations, _ = self.env.reset(seed=int(np.random.SeedSequence(seed_words).generate_state(1)[0] >> 1))
        obs = np.asarray(observations[self.agent], dtype=np.float32)
        total, length, reached = 0.0, 0, 0
        hierarchy = self.policy(explore)
        memory = None
        option_start, option_return = obs, 0.0
        option_states: list[int] = []
        option_actions: list[int] = []
        end_on_reach = self.config.end_on_reach
        done = False
        while not done:
            if hierarchy.ended(obs, memory):  # 1. a new subgoal
                memory = (hierarchy.choose(obs, rng), 0)
                option_start, option_return = obs, 0.0
                option_states, option_actions = [], []
            goal = memory[0]
            x = hierarchy.controller_obs(obs, goal)
            action = int(hierarchy.controller.act(x[None], None, rng=rng)[0])
            option_states.append(int(np.argmax(obs)))
            option_actions.append(action)
            observations, rewards, terms, truncs, _ = self.env.step({self.agent: action})
            next_obs = np.asarray(observations[self.agent], dtype=np.float32)
            reward = float(rewards[self.agent])
            terminated, truncated = bool(terms[self.agent]), bool(truncs[self.agent])
            done = terminated or truncated
            total += reward
            length += 1
            option_return += reward
            memory = (goal, memory[1] + 1)
            hit = int(np.argmax(next_obs)) == int(self.subgoals[goal])
            reached += int(hit)
            ends = (hit and end_on_reach) or terminated  # the controller's return for g stops here
            option_over = ends or memory[1] >= self.config.option_steps or done
            if learn:  # 2. the controller's intrinsic transition (and the other subgoals' with relabelling)
                self.controller.observe(_transition(x, action, self.config.intrinsic_reward if hit else 0.0,
                                                    hierarchy.controller_obs(next_obs, goal), ends,
                                                    not ends and option_over))
                if self.config.relabel_subgoals:
                    self.controller.observe_relabeled(self._relabelled(obs, action, next_obs, goal, terminated,
                                                                       truncated, hierarchy))
                _log(logs, "hdqn_controller", self.controller.update())
                if option_over:  # 3. the meta-controller's option transition
                    row = _transition(option_start, goal, option_return, next_obs, terminated,
                                      truncated and not terminated)
                    if self.config.off_policy_correction:
                        row.info[SEGMENT] = np.asarray([self._store_segment(option_states, option_actions)])
                    self.meta.observe(row)
                    _log(logs, "hdqn_meta", self.meta.update())
                    hierarchy = self.policy(explore)  # 4. new weights and ε for the next subgoal
            obs = next_obs
        return total, length, reached

    def _relabelled(self, obs: np.ndarray, action: int, next_obs: np.ndarray, goal: int, terminated: bool,
                    truncated: bool, hierarchy: HierarchicalPolicy) -> Transitions:
        """The step as it would be for every other subgoal j: reward and end by whether s′ is j (A13.248)."""
        others = [j for j in range(len(self.subgoals)) if j != goal]
        hits = [int(np.argmax(next_obs)) == int(self.subgoals[j]) for j in others]
        ends = [(h and self.config.end_on_reach) or terminated for h in hits]
        return Transitions(
            obs=np.stack([hierarchy.controller_obs(obs, j) for j in others]),
            actions=np.full(len(others), action, dtype=np.int64),
            rewards=np.asarray([self.config.intrinsic_reward if h else 0.0 for h in hits], dtype=np.float32),
            next_obs=np.stack([hierarchy.controller_obs(next_obs, j) for j in others]),
            terminated=np.asarray(ends),
            truncated=np.asarray([not e and truncated for e in ends]))

    def _store_segment(self, states: list[int], actions: list[int]) -> int:
        """Keep an option's states and actions for the correction; forget those the meta replay has dropped."""
        key = self.next_segment
        self.segments[key] = (np.asarray(states, dtype=np.int64), np.asarray(actions, dtype=np.int64))
        self.next_segment += 1
        self.segments.pop(key - self.meta.config.buffer_size, None)
        return key

    def _correct(self, batch: Transitions) -> Transitions:
        """HIRO's off-policy correction (A13.253) on a replayed minibatch of the meta-controller.

        Each row's subgoal becomes the one under which the current controller was likeliest to
        take the option's actions: ε-greedy with the controller's ε, the likelihood grows with the
        number of steps whose action is the greedy one for g, so g̃ maximises that count over the
        subgoals; the stored subgoal is kept on ties.
        """
        k = len(self.subgoals)
        size = self.controller.obs_dim - k
        segments = [self.segments[int(key)] for key in np.asarray(batch.info[SEGMENT]).tolist()]
        states = np.concatenate([states for states, _ in segments])  # every row's steps, one after another
        taken = np.concatenate([taken for _, taken in segments])
        inputs = np.zeros((k, len(states), size + k), dtype=np.float32)  # each step under each subgoal
        inputs[:, np.arange(len(states)), states] = 1.0
        inputs[np.arange(k), :, size + np.arange(k)] = 1.0
        greedy = self.controller.policy(explore=False)  # one network call for the whole minibatch
        chosen = greedy.act(inputs.reshape(-1, size + k), None, rng=np.random.default_rng(0)).reshape(k, len(states))
        hits = (chosen == taken).astype(np.int64)
        bounds = np.cumsum([0, *(len(t) for _, t in segments)])
        actions = batch.actions.copy()
        for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
            matches = hits[:, a:b].sum(axis=1)
            best = int(actions[i]) if matches[int(actions[i])] == matches.max() else int(np.argmax(matches))
            self.relabelled[0] += int(best != int(actions[i]))
            self.relabelled[1] += 1
            actions[i] = best
        return dataclasses.replace(batch, actions=actions)

    def train_step(self, max_env_steps: int) -> TrainStep:
        """Whole episodes until ``steps_per_train_step`` env steps (or the run's remainder) have been taken."""
        budget = max(1, min(self.config.steps_per_train_step, int(max_env_steps)))
        returns, lengths, reached = [], [], []
        logs: dict[str, list[float]] = {}
        steps = 0
        while steps < budget:
            total, length, hits = self._episode([self.seed, 0, self.episodes], learn=True, explore=True, logs=logs)
            self.episodes += 1
            steps += length
            returns.append(total)
            lengths.append(float(length))
            reached.append(hits)
        self.env_steps += steps
        metrics = {"hdqn/charts/subgoals_reached_per_episode": float(np.mean(reached)),
                   "hdqn/charts/meta_epsilon": float(self.meta.epsilon),
                   "hdqn/charts/controller_epsilon": float(self.controller.epsilon),
                   **({"hdqn/charts/relabelled_fraction": self.relabelled[0] / self.relabelled[1]}
                      if self.relabelled[1] else {}),
                   **{key: float(np.mean(values)) for key, values in logs.items()}}
        return TrainStep(env_steps=steps, metrics=metrics, returns={self.agent: returns}, lengths=lengths)

    def evaluate(self, num_episodes: int, seed: int) -> dict[str, float]:
        """Both levels greedy over `num_episodes` episodes seeded by (seed, episode); nothing is learned."""
        results = [self._episode([int(seed), 1, e], learn=False, explore=False) for e in range(max(num_episodes, 1))]
        return {"eval/mean_return": float(np.mean([r[0] for r in results])),
                "eval/mean_length": float(np.mean([r[1] for r in results])),
                "eval/subgoals_reached": float(np.mean([r[2] for r in results]))}

    # --- JointLearner ---------------------------------------------------------------------------

    def policies(self, explore: bool = True) -> dict[AgentID, Any]:
        """The hierarchy as one recurrent policy."""
        return {self.agent: self.policy(explore)}

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """No-op: h-DQN plays its own episodes."""

    def update(self) -> dict[str, float]:
        """No-op: h-DQN learns in `train_step`."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        """Both DQNs' states (networks, optimisers, replays) and the counters."""
        keys = sorted(self.segments)
        return {"meta": self.meta.state_dict(), "controller": self.controller.state_dict(), "episodes": self.episodes,
                "env_steps": self.env_steps, "next_segment": self.next_segment, "relabelled": list(self.relabelled),
                "segment_keys": np.asarray(keys, dtype=np.int64),
                "segment_lengths": np.asarray([len(self.segments[k][0]) for k in keys], dtype=np.int64),
                "segment_states": np.concatenate([self.segments[k][0] for k in keys] or [np.zeros(0, np.int64)]),
                "segment_actions": np.concatenate([self.segments[k][1] for k in keys] or [np.zeros(0, np.int64)])}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore `state_dict()`."""
        try:
            self.meta.load_state_dict(state["meta"])
            self.controller.load_state_dict(state["controller"])
            self.episodes = int(state["episodes"])
            self.env_steps = int(state["env_steps"])
            self.next_segment = int(state["next_segment"])
            self.relabelled = [int(v) for v in state["relabelled"]]
            bounds = np.cumsum([0, *np.asarray(state["segment_lengths"]).tolist()])
            states, actions = np.asarray(state["segment_states"]), np.asarray(state["segment_actions"])
            self.segments = {int(k): (states[a:b].copy(), actions[a:b].copy())
                             for k, a, b in zip(np.asarray(state["segment_keys"]).tolist(), bounds[:-1], bounds[1:])}
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"hdqn: not a saved h-DQN state ({error})") from None


def _log(logs: dict[str, list[float]], group: str, metrics: Mapping[str, float]) -> None:
    """Append one update's metrics to `logs` under ``<group>/<key>``."""
    for key, value in metrics.items():
        logs.setdefault(f"{group}/{key}", []).append(float(value))


def _transition(obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray, terminated: bool,
                truncated: bool) -> Transitions:
    """One transition as a batch of one."""
    return Transitions(obs=obs[None].astype(np.float32), actions=np.asarray([action], dtype=np.int64),
                       rewards=np.asarray([reward], dtype=np.float32), next_obs=next_obs[None].astype(np.float32),
                       terminated=np.asarray([terminated]), truncated=np.asarray([truncated]))
