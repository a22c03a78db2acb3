"""Sequence replay for recurrent Q-learning: R2D2's stored sequences (A13.257) with their start states.

`SequenceWriter` cuts each stream's steps into fixed-length sequences of L steps that start every
P = L / 2 steps of an episode (adjacent sequences overlap by L / 2) and never cross an episode
boundary: a sequence that reaches its episode's end is padded to L with zeros and a mask of 0.
With each sequence it stores the recurrent state the acting network had just before the
sequence's first step (R2D2's "stored state" strategy; zeros at an episode's first step), which
the learner unrolls from. Sequences then live in an ordinary `marl.buffers.ReplayBuffer` or
`PrioritizedReplayBuffer` (its sum-tree, stratified sampling and importance weights), one
sequence per replay row, in this layout (`Transitions` fields, each with a leading row axis):

    obs [L, D]          the observations of the L slots
    next_obs [D]        slot L: the observation after the L-th slot
    actions, rewards, terminated, truncated [L]
    legal_mask [L, A], next_legal_mask [A]  the action masks of slots 0..L-1 and of slot L
    info["mask"] [L]    1 on the real steps, 0 on padding
    info["state"] [S]   the stored recurrent state at the sequence's start
    info["start"]       the episode step of the sequence's first slot
    info["episode_id"], info["stream"]   where it came from (-1: the data carried no episode id)

Slot k+1 holds the observation after step k: the next step's observation inside the episode and,
after the episode's last real step k, that step's ``next_obs`` (the bootstrap observation of a
truncation or a cut; a termination's, never bootstrapped from). `sequence_slots` joins the two
parts into the L + 1 slots a network unrolls over.

Which sequences exist. An episode of E steps yields the sequences starting at 0, P, 2P, ...: the
one at 0 always, and the one at s > 0 only if it holds steps the sequence at s − P did not
(E > s + L − P); a sequence whose real steps all lie in its burn-in would train nothing and is
not stored. Episodes end at a terminated or truncated step, or are cut when a stream's episode
id changes without a flag (the last step then bootstraps from its ``next_obs`` like a truncation).

Streams are `marl.buffers.stream_ids` (env copy, agent); the writer's state (steps of the
sequences not yet complete, their stored states, each stream's current recurrent state) is part
of `state_dict`, numpy arrays and plain values only.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from marl.core import Transitions
from marl.errors import CheckpointError, ConfigError

__all__ = ["MASK", "START", "STATE", "STREAM", "SequenceWriter", "sequence_priorities", "sequence_slots", "stream_waves"]

MASK = "mask"  # info key: 1 on a sequence's real steps
STATE = "state"  # info key: the stored recurrent state at the sequence's start
START = "start"  # info key: the episode step of the sequence's first slot
STREAM = "stream"  # info key: the stream the sequence came from
EPISODE = "episode_id"

# Per-step fields a stream keeps until its sequences are complete, in this order.
_STEP_FIELDS = ("obs", "action", "reward", "terminated", "truncated", "legal", "next_obs", "next_legal")


def stream_waves(streams: np.ndarray) -> list[np.ndarray]:
    """The rows of a batch in waves: wave k holds the k-th row of every stream (`stream_ids`), one step per stream.

    Rows of a stream are in time order, so stepping a recurrent network wave by wave visits each
    stream's steps in order while batching across streams.
    """
    position = np.empty(len(streams), dtype=np.int64)
    seen: dict[int, int] = {}
    for i, stream in enumerate(np.asarray(streams).tolist()):
        position[i] = seen.get(stream, 0)
        seen[stream] = int(position[i]) + 1
    return [np.flatnonzero(position == wave) for wave in range(int(position.max()) + 1)] if len(position) else []


def sequence_slots(batch: Transitions) -> tuple[np.ndarray, np.ndarray]:
    """The L + 1 observation slots `[B, L+1, D]` and action-mask slots `[B, L+1, A]` of stored sequences."""
    obs = np.concatenate([batch.obs, batch.next_obs[:, None]], axis=1)
    assert batch.legal_mask is not None and batch.next_legal_mask is not None
    legal = np.concatenate([batch.legal_mask, batch.next_legal_mask[:, None]], axis=1)
    return obs, legal


def sequence_priorities(abs_td: np.ndarray, mask: np.ndarray, eta: float) -> np.ndarray:
    """R2D2's sequence priority p = η max_t |δ_t| + (1 − η) mean_t |δ_t| over the steps where `mask` is set, `[B]`.

    `abs_td` and `mask` are `[B, T]`; a row without a masked step gets priority 0.
    """
    abs_td = np.asarray(abs_td, dtype=np.float64)
    mask = np.asarray(mask, dtype=bool)
    if abs_td.shape != mask.shape or abs_td.ndim != 2:
        raise ConfigError(f"sequence_priorities: |δ| {abs_td.shape} and mask {mask.shape} must be equal [B, T]")
    counts = mask.sum(axis=1)
    masked = np.where(mask, abs_td, 0.0)
    mean = masked.sum(axis=1) / np.maximum(counts, 1)
    return eta * masked.max(axis=1, initial=0.0) + (1.0 - eta) * mean


class _Stream:
    """One stream's episode in flight: its steps since the oldest open sequence's start and their stored states."""

    __slots__ = ("stream", "episode", "steps", "base", "count", "starts", "carried")

    def __init__(self, stream: int, episode: int | None, state_size: int) -> None:
        self.stream = stream
        self.episode = episode
        self.steps: list[tuple[Any, ...]] = []  # rows of _STEP_FIELDS for episode steps base, base + 1, ...
        self.base = 0  # episode step of steps[0]
        self.count = 0  # steps of the episode seen
        self.starts: dict[int, np.ndarray] = {}  # open sequences: start step -> stored state
        self.carried = np.zeros(state_size, dtype=np.float32)  # the recurrent state after the last step


class SequenceWriter:
    """Cuts streams of steps into the stored sequences of the module docstring (for one learner)."""

    def __init__(self, length: int, state_size: int, burn_in: int, burn_in_at_episode_start: bool) -> None:
        """Sequences of `length` (even, >= 2) steps every length / 2, stored states of `state_size` floats.

        A sequence trains the steps after its first `burn_in` ones (after none when it starts an
        episode and not `burn_in_at_episode_start`); one that would train nothing is not stored.
        """
        if length < 2 or length % 2:
            raise ConfigError(f"sequence length must be even and at least 2, got {length}")
        if not 0 <= burn_in <= length // 2:
            raise ConfigError(f"burn-in must lie in [0, {length // 2}] for sequences of {length}, got {burn_in}")
        self.length = int(length)
        self.period = self.length // 2
        self.state_size = int(state_size)
        self.burn_in = int(burn_in)
        self.burn_in_at_episode_start = bool(burn_in_at_episode_start)
        self._streams: dict[int, _Stream] = {}
        self._ready: list[dict[str, Any]] = []

    # --- writing ---------------------------------------------------------------------------------

    def begin(self, streams: np.ndarray, episodes: np.ndarray | None) -> np.ndarray:
        """The recurrent state `[n, S]` before each row's step: the stream's carried state, or zeros where an episode begins.

        Rows must be of distinct streams. A stream whose episode id changed without a flag has
        its old episode cut first (its sequences stored as they stand).
        """
        out = np.zeros((len(streams), self.state_size), dtype=np.float32)
        for i, stream in enumerate(np.asarray(streams).tolist()):
            episode = None if episodes is None else int(episodes[i])
            current = self._streams.get(stream)
            if current is not None and current.episode != episode:
                self._end(stream, current)
                current = None
            if current is None:
                self._streams[stream] = _Stream(stream, episode, self.state_size)
            else:
                out[i] = current.carried
        return out

    def append(self, streams: np.ndarray, steps: Transitions, states_in: np.ndarray, states_out: np.ndarray) -> None:
        """Add one step per row (encoded: flat obs, 0-based actions, int8 masks), after `begin` for the same rows.

        `states_in` / `states_out` are the recurrent states before and after each row's step.
        """
        assert steps.legal_mask is not None and steps.next_legal_mask is not None
        for i, stream in enumerate(np.asarray(streams).tolist()):
            current = self._streams[stream]
            t = current.count
            if t % self.period == 0:
                current.starts[t] = np.array(states_in[i], dtype=np.float32)
            current.steps.append((
                steps.obs[i], int(steps.actions[i]), float(steps.rewards[i]), bool(steps.terminated[i]),
                bool(steps.truncated[i]), steps.legal_mask[i], steps.next_obs[i], steps.next_legal_mask[i],
            ))
            current.count = t + 1
            current.carried = np.array(states_out[i], dtype=np.float32)
            oldest = min(current.starts)
            if current.count == oldest + self.length:  # a full sequence: store it, keep the steps still open
                self._emit(current, oldest)
                del current.starts[oldest]
                keep_from = min(current.starts) if current.starts else current.count
                del current.steps[: keep_from - current.base]
                current.base = keep_from
            if steps.terminated[i] or steps.truncated[i]:
                self._end(stream, current)

    def take(self) -> Transitions | None:
        """The sequences completed since the last call, stacked in the replay layout (None if there are none)."""
        if not self._ready:
            return None
        ready, self._ready = self._ready, []

        def column(name: str) -> np.ndarray:
            return np.stack([item[name] for item in ready])

        return Transitions(
            obs=column("obs"), actions=column("actions"), rewards=column("rewards"), next_obs=column("next_obs"),
            terminated=column("terminated"), truncated=column("truncated"), legal_mask=column("legal_mask"),
            next_legal_mask=column("next_legal_mask"),
            info={MASK: column(MASK), STATE: column(STATE), START: column(START), EPISODE: column(EPISODE),
                  STREAM: column(STREAM)},
        )

    def _end(self, stream: int, current: _Stream) -> None:
        """The episode of `stream` ended (flag or cut): store its open sequences that hold new steps, forget it."""
        for start in sorted(current.starts):
            if start == 0 or current.count > start + self.length - self.period:
                self._emit(current, start)
        del self._streams[stream]

    def _emit(self, current: _Stream, start: int) -> None:
        rows = current.steps[start - current.base : start - current.base + self.length]
        n = len(rows)
        trained = n - (self.burn_in if start > 0 or self.burn_in_at_episode_start else 0)
        if trained <= 0:
            return
        length = self.length
        obs0, legal0 = rows[0][0], rows[0][5]
        slots = np.zeros((length + 1, *np.shape(obs0)), dtype=np.float32)
        legal = np.zeros((length + 1, *np.shape(legal0)), dtype=np.int8)
        slots[:n] = np.stack([row[0] for row in rows])
        slots[n] = rows[-1][6]
        legal[:n] = np.stack([row[5] for row in rows])
        legal[n] = rows[-1][7]

        def padded(index: int, dtype: Any) -> np.ndarray:
            out = np.zeros(length, dtype=dtype)
            out[:n] = [row[index] for row in rows]
            return out

        mask = np.zeros(length, dtype=np.int8)
        mask[:n] = 1
        self._ready.append({
            "obs": slots[:length], "next_obs": slots[length], "legal_mask": legal[:length], "next_legal_mask": legal[length],
            "actions": padded(1, np.int64), "rewards": padded(2, np.float32), "terminated": padded(3, bool),
            "truncated": padded(4, bool), MASK: mask, STATE: current.starts[start].copy(), START: np.int64(start),
            EPISODE: np.int64(-1 if current.episode is None else current.episode),
            STREAM: np.int64(current.stream),
        })

    # --- state -----------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Every stream's episode in flight: its kept steps (stacked arrays), open starts with their states, counters."""
        streams = []
        for stream, current in self._streams.items():
            entry: dict[str, Any] = {
                "stream": stream, "episode": -1 if current.episode is None else current.episode,
                "has_episode": current.episode is not None, "base": current.base, "count": current.count,
                "carried": current.carried.copy(), "starts": sorted(current.starts),
                "start_states": np.stack([current.starts[s] for s in sorted(current.starts)])
                if current.starts else np.zeros((0, self.state_size), dtype=np.float32),
            }
            if current.steps:
                entry["steps"] = {name: np.stack([np.asarray(row[k]) for row in current.steps])
                                  for k, name in enumerate(_STEP_FIELDS)}
            streams.append(entry)
        return {"length": self.length, "state_size": self.state_size, "streams": streams}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()` (the sequence length and state size must match)."""
        try:
            length, size = int(state["length"]), int(state["state_size"])
            if (length, size) != (self.length, self.state_size):
                raise CheckpointError(f"sequence writer state has length {length} and state size {size}, "
                                      f"this writer {self.length} and {self.state_size}")
            streams: dict[int, _Stream] = {}
            for entry in state["streams"]:
                stream = int(entry["stream"])
                current = _Stream(stream, int(entry["episode"]) if entry["has_episode"] else None, self.state_size)
                current.base, current.count = int(entry["base"]), int(entry["count"])
                current.carried = np.asarray(entry["carried"], dtype=np.float32).reshape(self.state_size)
                states = np.asarray(entry["start_states"], dtype=np.float32).reshape(-1, self.state_size)
                current.starts = {int(s): states[k].copy() for k, s in enumerate(entry["starts"])}
                if "steps" in entry:
                    columns = [np.asarray(entry["steps"][name]) for name in _STEP_FIELDS]
                    current.steps = [
                        (columns[0][j], int(columns[1][j]), float(columns[2][j]), bool(columns[3][j]), bool(columns[4][j]),
                         columns[5][j], columns[6][j], columns[7][j])
                        for j in range(len(columns[0]))
                    ]
                streams[stream] = current
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError, IndexError) as error:
            raise CheckpointError(f"sequence writer state is malformed: {error}") from None
        self._streams = streams
        self._ready = []
