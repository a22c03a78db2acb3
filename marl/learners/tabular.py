"""Tabular temporal-difference control: Q-learning (A13.124), SARSA (A13.131), Expected SARSA (A13.134).

Each is a `marl.core.Learner` over discrete observations with a discrete action set
``{0, ..., num_actions - 1}``. Observations index the table by value (see `table_keys`): an
integer observation (gymnasium Discrete) is its own key, and a small vector (a one-hot
encoding, a previous joint action, an OpenSpiel information-state tensor) is keyed by its
exact values, so two observations share a row exactly when they are equal. The table grows as
states are met; an unseen state has Q = ``initial_q`` for every action.

All three apply, per transition (s, a, r, s') and in the order transitions arrive,

    Q(s, a) ← Q(s, a) + α [ r + γ (1 − terminated) · V(s') − Q(s, a) ]

and differ only in V(s'): max over the legal a' of Q(s', a') (Q-learning); Q(s', a') for the
action a' the behaviour policy actually took next (SARSA); the expectation of Q(s', ·) under
the ε-greedy policy (Expected SARSA). Truncation bootstraps (a time limit is not the end of
the MDP); termination does not. Legal masks restrict both acting and the bootstrap.

Policies are ε-greedy snapshots of the table (greedy ties split evenly among the tied
actions), implementing `marl.core.DiscretePolicy`; ``policy(explore=False)`` is the greedy one.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from marl.buffers import EPISODE_ID, stream_ids
from marl.core import Transitions
from marl.errors import CheckpointError, ConfigError
from marl.schema import validate

__all__ = ["ExpectedSARSA", "SARSA", "TabularConfig", "TabularLearner", "TabularPolicy", "TabularQLearning", "table_keys"]


@dataclass
class TabularConfig:
    """Hyperparameters of the tabular TD learners."""

    num_actions: int = field(metadata={"min": 1})
    alpha: float = field(default=0.1, metadata={"min": 0.0, "exclusive_min": True, "max": 1.0})  # step size α in (0, 1]
    gamma: float = field(default=0.99, metadata={"min": 0.0, "max": 1.0})  # discount γ
    # Exploration ε of the ε-greedy behaviour policy (and of Expected SARSA's target).
    epsilon: float = field(default=0.1, metadata={"min": 0.0, "max": 1.0})
    # Q of a state not met yet: any finite number.
    initial_q: float = field(default=0.0, metadata={"min": -math.inf, "exclusive_min": True, "max": math.inf, "exclusive_max": True})

    def __post_init__(self) -> None:
        """Check every field against its bounds (errors name ``tabular.<field>``)."""
        validate(self, "tabular")


def table_keys(obs: np.ndarray) -> tuple[list[Any], np.ndarray]:
    """Hashable table keys of a batch of observations `[B, ...]`, and the rows `[B, D]` (float64) they were made from.

    Observations are compared by exact value: each row is cast to float64 (with -0.0 folded into
    0.0) and keyed by its bytes, or by the number itself for one-element rows.
    """
    array = np.asarray(obs)
    if array.ndim == 0:
        raise ConfigError("tabular learners take a batch of observations [B, ...], got a scalar")
    if not (np.issubdtype(array.dtype, np.number) or array.dtype == bool):
        raise ConfigError(f"tabular learners need numeric observations, got dtype {array.dtype}")
    rows = np.ascontiguousarray(array.reshape(len(array), -1), dtype=np.float64) + 0.0
    if np.isnan(rows).any():
        raise ConfigError("tabular learners cannot key a table by NaN observations")
    if rows.shape[1] == 1:
        return rows[:, 0].tolist(), rows
    keys = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).ravel().tolist()
    return keys, rows


def _legal(mask: np.ndarray | None, batch: int, num_actions: int) -> np.ndarray:
    if mask is None:
        return np.ones((batch, num_actions), dtype=bool)
    legal = np.asarray(mask).reshape(batch, -1).astype(bool)
    if legal.shape[1] != num_actions:
        raise ConfigError(f"action mask has {legal.shape[1]} entries, the table {num_actions} actions")
    return legal


def epsilon_greedy(q: np.ndarray, legal: np.ndarray, epsilon: float) -> np.ndarray:
    """ε-greedy probabilities `[B, A]` over legal actions: ε spread uniformly, 1 − ε over the (tied) maximisers."""
    counts = legal.sum(axis=1, keepdims=True)
    if np.any(counts == 0):
        raise ConfigError("a row of the action mask has no legal action")
    masked = np.where(legal, q, -np.inf)
    best = (masked == masked.max(axis=1, keepdims=True)) & legal
    greedy = best / best.sum(axis=1, keepdims=True)
    return (1.0 - epsilon) * greedy + epsilon * (legal / counts)


class TabularPolicy:
    """An ε-greedy policy over a frozen copy of a Q-table (a `marl.core.DiscretePolicy`)."""

    def __init__(self, index: dict[Any, int], q: np.ndarray, epsilon: float, initial_q: float) -> None:
        """Use `q[index[key]]` for known states and `initial_q` elsewhere (the arguments are not copied)."""
        self._index = index
        self._q = q
        self.epsilon = float(epsilon)
        self.initial_q = float(initial_q)
        self.num_actions = int(q.shape[1])

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q-values `[B, A]` of a batch of observations."""
        keys, _ = table_keys(obs)
        out = np.full((len(keys), self.num_actions), self.initial_q, dtype=np.float64)
        rows = [self._index.get(key, -1) for key in keys]
        known = np.fromiter((r >= 0 for r in rows), dtype=bool, count=len(rows))
        if known.any():
            out[known] = self._q[np.asarray(rows)[known]]
        return out

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """ε-greedy probabilities `[B, A]` (zero on illegal actions)."""
        q = self.q_values(obs)
        return epsilon_greedy(q, _legal(legal_mask, len(q), self.num_actions), self.epsilon)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """One action per observation, drawn from `action_probabilities` with `rng`."""
        if len(obs) == 1 and legal_mask is not None:
            return self._act_one(obs, legal_mask, rng)
        probs = self.action_probabilities(obs, legal_mask)
        cumulative = probs.cumsum(axis=1)
        # Scaling the draw by each row's total keeps rounding from ever landing past the last legal action.
        draws = rng.random((len(probs), 1)) * cumulative[:, -1:]
        return (draws < cumulative).argmax(axis=1).astype(np.int64)

    def _act_one(self, obs: np.ndarray, legal_mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """`act` for one observation in plain Python floats: the same key, probabilities, draw and action.

        An RL best-response job (league.rl_oracle) acts one decision at a time, where numpy's
        per-call overhead would dominate. Every operation is the batch path's, in the same order
        and IEEE double precision, so the action is identical for the same `rng` state
        (tests/marl/test_tabular.py checks it).
        """
        array = np.asarray(obs)
        if not (np.issubdtype(array.dtype, np.number) or array.dtype == bool):
            raise ConfigError(f"tabular learners need numeric observations, got dtype {array.dtype}")
        row = np.ascontiguousarray(array.reshape(-1), dtype=np.float64) + 0.0
        if np.isnan(row).any():
            raise ConfigError("tabular learners cannot key a table by NaN observations")
        key = float(row[0]) if row.shape[0] == 1 else row.tobytes()
        legal = [bool(x) for x in np.asarray(legal_mask).reshape(-1)]
        if len(legal) != self.num_actions:
            raise ConfigError(f"action mask has {len(legal)} entries, the table {self.num_actions} actions")
        count = sum(legal)
        if count == 0:
            raise ConfigError("a row of the action mask has no legal action")
        position = self._index.get(key, -1)
        q = self._q[position].tolist() if position >= 0 else [self.initial_q] * self.num_actions
        top = max(v for v, ok in zip(q, legal) if ok)
        best = [ok and v == top for v, ok in zip(q, legal)]
        ties = sum(best)
        epsilon = self.epsilon
        cumulative, total = [], 0.0
        for is_best, ok in zip(best, legal):
            total += (1.0 - epsilon) * ((1.0 if is_best else 0.0) / ties) + epsilon * ((1.0 if ok else 0.0) / count)
            cumulative.append(total)
        draw = float(rng.random((1, 1))[0, 0]) * cumulative[-1]
        action = next((a for a, c in enumerate(cumulative) if draw < c), 0)
        return np.asarray([action], dtype=np.int64)


class TabularLearner:
    """What the tabular TD learners share: the table, ε-greedy policies, the update loop, state dicts.

    Subclasses define V(s') in `_next_value`, or the whole per-row update in `_update_row`.
    """

    algorithm = "tabular"

    def __init__(self, config: TabularConfig) -> None:
        """An empty table for `config.num_actions` actions."""
        self.config = config
        self.epsilon = float(config.epsilon)
        self._index: dict[Any, int] = {}
        self._states = np.zeros((0, 0), dtype=np.float64)
        self._q = np.zeros((0, config.num_actions), dtype=np.float64)
        self._num_states = 0
        self._queue: list[Transitions] = []
        self.num_updates = 0

    # --- the table ---------------------------------------------------------------------------

    @property
    def num_states(self) -> int:
        """Number of distinct observations in the table."""
        return self._num_states

    def _rows_for(self, obs: np.ndarray) -> np.ndarray:
        """Table rows of a batch of observations, adding unseen ones."""
        keys, values = table_keys(obs)
        if self._num_states == 0 and self._states.shape[1] != values.shape[1]:
            self._states = np.zeros((0, values.shape[1]), dtype=np.float64)
        if values.shape[1] != self._states.shape[1]:
            raise ConfigError(f"observations of size {values.shape[1]}; the table holds size {self._states.shape[1]}")
        rows = np.empty(len(keys), dtype=np.int64)
        index = self._index
        for i, key in enumerate(keys):
            row = index.get(key)
            if row is None:
                row = self._add_state(key, values[i])
            rows[i] = row
        return rows

    def _add_state(self, key: Any, value: np.ndarray) -> int:
        row = self._num_states
        if row == len(self._q):
            capacity = max(16, 2 * row)
            q = np.full((capacity, self.config.num_actions), self.config.initial_q, dtype=np.float64)
            q[:row] = self._q[:row]
            states = np.zeros((capacity, len(value)), dtype=np.float64)
            states[:row] = self._states[:row]
            self._q, self._states = q, states
        self._states[row] = value
        self._index[key] = row
        self._num_states += 1
        return row

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q-values `[B, A]` of a batch of observations (unseen states: ``initial_q``)."""
        # A view, not a snapshot: nothing is kept, so the live table can be read without copying.
        return TabularPolicy(self._index, self._q[: self._num_states], 0.0, self.config.initial_q).q_values(obs)

    # --- Learner protocol --------------------------------------------------------------------

    def policy(self, explore: bool = True) -> TabularPolicy:
        """A frozen ε-greedy (explore) or greedy snapshot of the current table."""
        return TabularPolicy(
            dict(self._index), self._q[: self._num_states].copy(), self.epsilon if explore else 0.0, self.config.initial_q
        )

    def observe(self, transitions: Transitions) -> None:
        """Queue a batch; `update()` applies the TD updates in arrival order."""
        if len(transitions):
            actions = np.asarray(transitions.actions)
            if actions.ndim != 1 or not np.issubdtype(actions.dtype, np.integer):
                raise ConfigError(f"tabular learners need integer actions [B], got {actions.dtype} {actions.shape}")
            if actions.min() < 0 or actions.max() >= self.config.num_actions:
                raise ConfigError(f"actions must lie in [0, {self.config.num_actions}), got {actions.min()}..{actions.max()}")
            self._queue.append(transitions)

    def update(self) -> dict[str, float]:
        """Apply the TD update to every queued transition; metrics: mean |δ|, updates made, table size, ε."""
        errors: list[float] = []
        for batch in self._queue:
            errors.extend(self._update_batch(batch))
        self._queue = []
        self.num_updates += len(errors)
        return {
            "losses/td_error": float(np.mean(errors)) if errors else 0.0,
            "charts/updates": float(len(errors)),
            "charts/states": float(self._num_states),
            "charts/epsilon": self.epsilon,
        }

    def _update_batch(self, batch: Transitions) -> list[float]:
        n = len(batch)
        episodes = batch.info.get(EPISODE_ID)
        rows = _Rows(
            s=self._rows_for(batch.obs),
            actions=np.asarray(batch.actions, dtype=np.int64),
            rewards=np.asarray(batch.rewards, dtype=np.float64),
            s_next=self._rows_for(batch.next_obs),
            legal_next=_legal(batch.next_legal_mask, n, self.config.num_actions),
            terminated=np.asarray(batch.terminated, dtype=bool),
            truncated=np.asarray(batch.truncated, dtype=bool),
            streams=stream_ids(batch),
            episodes=np.zeros(n, dtype=np.int64) if episodes is None else np.asarray(episodes, dtype=np.int64),
        )
        errors: list[float] = []
        for i in range(n):
            self._update_row(rows, i, errors)
        return errors

    def _update_row(self, rows: "_Rows", i: int, errors: list[float]) -> None:
        """The update of row i, for rules whose bootstrap depends only on s' (Q-learning, Expected SARSA)."""
        value = 0.0 if rows.terminated[i] else self._next_value(int(rows.s_next[i]), rows.legal_next[i])
        errors.append(self._apply(int(rows.s[i]), int(rows.actions[i]), float(rows.rewards[i]), value))

    def _next_value(self, s_next: int, legal_next: np.ndarray) -> float:
        """V(s') of the update rule."""
        raise NotImplementedError

    def _apply(self, s: int, a: int, r: float, bootstrap: float) -> float:
        q = self._q
        delta = r + self.config.gamma * bootstrap - q[s, a]
        q[s, a] += self.config.alpha * delta
        return abs(float(delta))

    def _max_value(self, row: int, legal: np.ndarray) -> float:
        if not legal.any():
            return 0.0  # a state where nothing is legal has no continuation to value
        return float(self._q[row][legal].max())

    def _expected_value(self, row: int, legal: np.ndarray) -> float:
        if not legal.any():
            return 0.0
        q = self._q[row]
        return float(epsilon_greedy(q[None], legal[None], self.epsilon)[0] @ q)

    # --- state -------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Config, the table (observation rows and Q), ε and counters."""
        return {
            "algorithm": self.algorithm,
            "config": asdict(self.config),
            "epsilon": self.epsilon,
            "num_updates": self.num_updates,
            "states": self._states[: self._num_states].copy(),
            "q": self._q[: self._num_states].copy(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()` (algorithm and number of actions must match)."""
        try:
            algorithm = state["algorithm"]
            num_actions = int(state["config"]["num_actions"])
            states = np.asarray(state["states"], dtype=np.float64)
            q = np.asarray(state["q"], dtype=np.float64)
            epsilon = float(state["epsilon"])
            num_updates = int(state["num_updates"])
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"tabular learner state is malformed: {error}") from None
        if algorithm != self.algorithm:
            raise CheckpointError(f"state is from a {algorithm} learner, this is {self.algorithm}")
        if num_actions != self.config.num_actions or q.ndim != 2 or q.shape != (len(states), num_actions):
            raise CheckpointError(f"tabular state has Q of shape {q.shape} for {num_actions} actions; this table has {self.config.num_actions}")
        self._index, self._num_states = {}, 0
        self._states = np.zeros((0, states.shape[1] if states.ndim == 2 else 0), dtype=np.float64)
        self._q = np.zeros((0, self.config.num_actions), dtype=np.float64)
        if len(states):
            keys, _ = table_keys(states)
            for key, value in zip(keys, states):
                self._add_state(key, value)
            self._q[: self._num_states] = q
        self.epsilon, self.num_updates = epsilon, num_updates
        self._queue = []


@dataclass
class _Rows:
    """A batch resolved to table rows, as the per-row update loop reads it."""

    s: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    s_next: np.ndarray
    legal_next: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    streams: np.ndarray
    episodes: np.ndarray


class TabularQLearning(TabularLearner):
    """Q-learning (A13.124): off-policy, bootstraps from max over legal a' of Q(s', a')."""

    algorithm = "q_learning"

    def _next_value(self, s_next: int, legal_next: np.ndarray) -> float:
        return self._max_value(s_next, legal_next)


class ExpectedSARSA(TabularLearner):
    """Expected SARSA (A13.134): bootstraps from E_{a' ~ ε-greedy(Q)(s')} Q(s', a')."""

    algorithm = "expected_sarsa"

    def _next_value(self, s_next: int, legal_next: np.ndarray) -> float:
        return self._expected_value(s_next, legal_next)


class SARSA(TabularLearner):
    """SARSA (A13.131): on-policy, bootstraps from Q(s', a') with a' the action the behaviour policy took next.

    A transition waits until the same stream's next transition (same env copy, agent and
    episode; see `marl.buffers.stream_ids`) shows a'. Where no next action exists — the episode
    was truncated, or the stream was cut — the update uses the ε-greedy expectation of
    Q(s', ·) instead, which is SARSA's target in expectation. Waiting transitions survive
    `state_dict()`.
    """

    algorithm = "sarsa"

    def __init__(self, config: TabularConfig) -> None:
        """An empty table and no waiting transitions."""
        super().__init__(config)
        # stream -> (s, a, r, s', legal mask at s', episode id) of the transition awaiting its a'.
        self._waiting: dict[int, tuple[int, int, float, int, np.ndarray, int]] = {}

    def _update_row(self, rows: _Rows, i: int, errors: list[float]) -> None:
        stream, episode = int(rows.streams[i]), int(rows.episodes[i])
        s, action, reward = int(rows.s[i]), int(rows.actions[i]), float(rows.rewards[i])
        waiting = self._waiting.pop(stream, None)
        if waiting is not None:
            w_s, w_a, w_r, w_next, w_legal, w_episode = waiting
            if w_episode == episode and w_legal[action]:
                value = float(self._q[w_next, action])  # this row's action is the waiting row's a'
            else:
                value = self._expected_value(w_next, w_legal)  # the stream was cut: no a' will come
            errors.append(self._apply(w_s, w_a, w_r, value))
        if rows.terminated[i]:
            errors.append(self._apply(s, action, reward, 0.0))
        elif rows.truncated[i]:
            errors.append(self._apply(s, action, reward, self._expected_value(int(rows.s_next[i]), rows.legal_next[i])))
        else:
            self._waiting[stream] = (s, action, reward, int(rows.s_next[i]), rows.legal_next[i].copy(), episode)

    def state_dict(self) -> dict[str, Any]:
        """The table plus the transitions waiting for their next action."""
        state = super().state_dict()
        items = list(self._waiting.items())
        state["waiting"] = {
            "streams": np.asarray([k for k, _ in items], dtype=np.int64),
            "s": np.asarray([w[0] for _, w in items], dtype=np.int64),
            "actions": np.asarray([w[1] for _, w in items], dtype=np.int64),
            "rewards": np.asarray([w[2] for _, w in items], dtype=np.float64),
            "next_s": np.asarray([w[3] for _, w in items], dtype=np.int64),
            "next_legal": np.asarray([w[4] for _, w in items], dtype=bool).reshape(len(items), self.config.num_actions),
            "episodes": np.asarray([w[5] for _, w in items], dtype=np.int64),
        }
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the table and the waiting transitions."""
        super().load_state_dict(state)
        try:
            w = state["waiting"]
            columns = [np.asarray(w[name]) for name in ("streams", "s", "actions", "rewards", "next_s", "next_legal", "episodes")]
        except (KeyError, TypeError) as error:
            raise CheckpointError(f"SARSA state is malformed: {error}") from None
        self._waiting = {
            int(stream): (int(s), int(a), float(r), int(ns), np.asarray(legal, dtype=bool), int(ep))
            for stream, s, a, r, ns, legal, ep in zip(*columns)
        }
