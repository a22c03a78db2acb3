"""The tabular Markov (stochastic) game model: the tuple (N, S, A, P, R, gamma) of seed A13.259.

A `MarkovGame` is the exact model behind a small simultaneous-move game: a controlled Markov
chain (A13.17) whose action is the joint action of N players, with one expected-reward function
per player (r(s, a) of A13.13, one per player). Exact tools (Shapley value iteration,
best-response value iteration, exploitability) work on its arrays; `parallel_env` samples from
the same model as a PettingZoo `ParallelEnv`.

Conventions:

- ``transitions[s, a_1, ..., a_N, s']`` = P(s' | s, a); every row sums to 1.
- ``rewards[i, s, a_1, ..., a_N]`` = r_i(s, a), player i's *expected* reward for the joint action
  a in state s. The env pays r_i(s, a) on every step, so where a step's outcome is random (the
  move order in soccer) the reward paid is its expectation; values are unchanged by this.
- Terminal states are absorbing and pay nothing; reaching one ends an episode (a termination).
  Running out of ``max_steps`` in the env is a truncation, not a termination.

JSON (`from_json`, ``marl eval markov --file``)::

    {"gamma": 0.9, "players": ["row", "col"], "initial": [1, 0, 0], "name": "...",
     "action_names": [["l", "r"], ["l", "r"]],
     "states": [{"name": "s0", "terminal": false,
                 "rewards": [R_player0 as [A_1][A_2]..., R_player1 ...],
                 "transitions": [A_1][A_2]...[S] probabilities}, ...]}

Only ``gamma`` and ``states`` are required. ``initial`` defaults to all mass on the first state
(it may also be a state's name). ``terminal`` defaults to false; a terminal state may omit
``rewards`` and ``transitions``.

State-dependent action sets A_i(s): each state's arrays have that state's own shape, so a state
may offer a 2x3 stage game beside a 2x2 one, or one action each (an absorbing state). Player i's
actions in state s are its first ``num_actions[s][i]`` actions (``state_actions``), named by the
first entries of ``action_names[i]``. In memory the arrays are padded to the largest count of each
player (``num_actions``, the env's action spaces); padded entries are 0, never legal, and the
masks ``action_masks[i][s]`` say which actions are. A file whose states all have the same shape
is the uniform game it always was.
"""

from __future__ import annotations

import itertools
import json
import math
import numbers
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv

from games.errors import MarkovGameError, PolicyError
from games.io import atomic_write_text, read_json
from games.validation import check_env_options, check_names, is_sequence, joint_action, nested_to_array

PROBABILITY_TOL = 1e-9


def _immutable(array: np.ndarray) -> bool:
    """True when neither `array` nor any array it views can be written (so sharing it is safe)."""
    node: Any = array
    while isinstance(node, np.ndarray):
        if node.flags.writeable:
            return False
        node = node.base
    return node is None


def _float_array(data: Any, label: str) -> np.ndarray:
    if isinstance(data, np.ndarray) and data.dtype == np.float64 and _immutable(data):
        return data  # already an immutable float64 array (soccer's cached arrays in games.markov): no copy
    return nested_to_array(data, MarkovGameError, label)


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


class MarkovGame:
    """A tabular N-player stochastic game (S, A_1..A_N, P, R, gamma) with absorbing terminal states."""

    def __init__(
        self,
        transitions: Any,
        rewards: Any,
        gamma: float,
        initial: Any,
        terminal: Any,
        num_actions: Sequence[int] | None = None,
        players: Sequence[str] | None = None,
        state_names: Sequence[str] | None = None,
        action_names: Sequence[Sequence[str]] | None = None,
        name: str | None = None,
    ) -> None:
        P = _float_array(transitions, "transitions")
        R = _float_array(rewards, "rewards")
        if P.ndim < 3:
            raise MarkovGameError(
                f"transitions have shape {P.shape}; expected [S, A_1, ..., A_N, S] (at least 3 dimensions)"
            )
        if P.shape[0] == 0:
            raise MarkovGameError("transitions are empty: a Markov game needs at least one state")
        S = P.shape[0]
        counts: np.ndarray | None = None
        if num_actions is not None and is_sequence(num_actions) and len(num_actions) and is_sequence(num_actions[0]):
            # Per-state counts [S][N]: the arrays are padded to each player's largest count.
            counts = self._check_state_actions(num_actions, S)
            num_actions = tuple(int(n) for n in counts.max(axis=0))
        if num_actions is not None:
            num_actions = self._check_num_actions(num_actions)
            # A flattened joint-action axis ([S, A_1*...*A_N, S]) is unfolded when num_actions is given.
            if P.ndim == 3 and len(num_actions) > 1 and P.shape[1] == math.prod(num_actions):
                P = P.reshape((S, *num_actions, P.shape[-1]))
            if R.ndim == 3 and len(num_actions) > 1 and R.shape[2] == math.prod(num_actions):
                R = R.reshape((R.shape[0], R.shape[1], *num_actions))
            if P.shape[1:-1] != num_actions:
                raise MarkovGameError(
                    f"transitions have shape {P.shape}, which does not match num_actions {num_actions}: "
                    f"expected {(S, *num_actions, S)}"
                )
        actions = tuple(int(a) for a in P.shape[1:-1])
        if P.shape[-1] != S:
            raise MarkovGameError(
                f"transitions have shape {P.shape}: the last dimension (next state) must equal the "
                f"first (state), {S}"
            )
        for i, count in enumerate(actions):
            if count == 0:
                raise MarkovGameError(f"player {i} has no actions (transitions have shape {P.shape})")
        N = len(actions)
        if R.shape != (N, S, *actions):
            raise MarkovGameError(
                f"rewards have shape {R.shape}, expected {(N, S, *actions)} = [N, S, A_1, ..., A_N] "
                f"to match transitions of shape {P.shape}"
            )

        if counts is not None and counts.shape[1] != N:
            raise MarkovGameError(f"num_actions gives {counts.shape[1]} counts per state, but the game has {N} players")
        self.num_states: int = S
        self.num_players: int = N
        self.num_actions: tuple[int, ...] = actions  # each player's largest action count (the action spaces)
        full = counts is None or bool(np.all(counts == np.asarray(actions)))
        self.uniform_actions: bool = full  # every state offers every action
        self.state_actions: np.ndarray = _read_only(
            np.tile(np.asarray(actions, dtype=np.int64), (S, 1)) if counts is None else counts
        )
        self.action_masks: list[np.ndarray] = [
            _read_only(np.arange(n)[None, :] < self.state_actions[:, i : i + 1]) for i, n in enumerate(actions)
        ]
        joint = np.ones((S, *actions), dtype=bool)
        for i, mask in enumerate(self.action_masks):
            joint = joint & mask.reshape((S,) + (1,) * i + (actions[i],) + (1,) * (N - i - 1))
        self.joint_action_mask: np.ndarray = _read_only(joint)  # [S, A_1..A_N]: the legal joint actions
        if not full:
            # Entries outside a state's action sets are ignored and stored as 0.
            P = np.where(joint[..., None], P, 0.0)
            R = np.where(joint[None], R, 0.0)
        self.players: list[str] = (
            [f"player_{i}" for i in range(N)]
            if players is None
            else check_names(players, N, "players", MarkovGameError)
        )
        self.state_names: list[str] = (
            [f"s{s}" for s in range(S)]
            if state_names is None
            else check_names(state_names, S, "state_names", MarkovGameError)
        )
        self._custom_action_names = action_names is not None
        if action_names is None:
            self.action_names: list[list[str]] = [[f"a{j}" for j in range(n)] for n in actions]
        else:
            if isinstance(action_names, str) or not is_sequence(action_names) or len(action_names) != N:
                raise MarkovGameError(f"action_names must be {N} lists of names, one per player, got {action_names!r}")
            self.action_names = [
                check_names(names, n, f"action_names[{i}] (player {self.players[i]!r})", MarkovGameError)
                for i, (names, n) in enumerate(zip(action_names, actions))
            ]
        if name is not None and not isinstance(name, str):
            raise MarkovGameError(f"name must be a string, got {name!r}")
        self.name: str | None = name

        self.terminal: np.ndarray = _read_only(self._check_terminal(terminal))
        self.transitions: np.ndarray = _read_only(self._check_transitions(P))
        self.rewards: np.ndarray = _read_only(self._check_rewards(R))
        self.gamma: float = self._check_gamma(gamma)
        self.initial: np.ndarray = _read_only(self._check_initial(initial))

    # --- validation ----------------------------------------------------------------------------

    @staticmethod
    def _check_num_actions(num_actions: Any) -> tuple[int, ...]:
        if isinstance(num_actions, str) or not is_sequence(num_actions) or len(num_actions) == 0:
            raise MarkovGameError(f"num_actions must be a non-empty list of action counts, got {num_actions!r}")
        for i, n in enumerate(num_actions):
            if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
                raise MarkovGameError(f"num_actions[{i}] must be a positive integer, got {n!r}")
        return tuple(int(n) for n in num_actions)

    @staticmethod
    def _check_state_actions(num_actions: Any, S: int) -> np.ndarray:
        if len(num_actions) != S:
            raise MarkovGameError(f"num_actions has {len(num_actions)} rows, expected {S} (one per state)")
        width = len(num_actions[0])
        for s, row in enumerate(num_actions):
            if isinstance(row, str) or not is_sequence(row) or len(row) != width or width == 0:
                raise MarkovGameError(f"num_actions[{s}] must be {width} positive action counts, got {row!r}")
            for i, n in enumerate(row):
                if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
                    raise MarkovGameError(f"num_actions[{s}][{i}] must be a positive integer, got {n!r}")
        return np.asarray(num_actions, dtype=np.int64)

    def describe_state(self, s: int) -> str:
        """A state as it appears in messages: "'name' (index s)"."""
        return f"{self.state_names[s]!r} (index {s})"

    def describe_joint_action(self, joint: Sequence[int]) -> str:
        """A joint action as it appears in messages: "(1, 0)", plus the action names where given."""
        text = "(" + ", ".join(str(int(a)) for a in joint) + ")"
        if self._custom_action_names:
            text += " [" + ", ".join(self.action_names[i][int(a)] for i, a in enumerate(joint)) + "]"
        return text

    def _check_terminal(self, terminal: Any) -> np.ndarray:
        S = self.num_states
        flags = np.asarray(terminal)
        if flags.shape != (S,):
            raise MarkovGameError(f"terminal must be {S} booleans, one per state, got shape {flags.shape}")
        if flags.dtype != bool:
            if not np.issubdtype(flags.dtype, np.number) or not np.all((flags == 0) | (flags == 1)):
                raise MarkovGameError(f"terminal must hold booleans, got {flags.tolist()!r}")
        flags = flags.astype(bool)
        if flags.all():
            raise MarkovGameError("every state is terminal: a Markov game needs a non-terminal state")
        return flags

    def _check_transitions(self, P: np.ndarray) -> np.ndarray:
        bad = ~np.isfinite(P)
        if bad.any():
            s, *joint, t = (int(i) for i in np.argwhere(bad)[0])
            raise MarkovGameError(
                f"transition probability from state {self.describe_state(s)} under joint action "
                f"{self.describe_joint_action(joint)} to state {self.describe_state(t)} is {P[(s, *joint, t)]}"
            )
        negative = P < 0
        if negative.any():
            s, *joint, t = (int(i) for i in np.argwhere(negative)[0])
            raise MarkovGameError(
                f"transition probability from state {self.describe_state(s)} under joint action "
                f"{self.describe_joint_action(joint)} to state {self.describe_state(t)} is "
                f"{P[(s, *joint, t)]:.10g}, negative"
            )
        legal = self.joint_action_mask
        terminal_states = np.flatnonzero(self.terminal)
        if terminal_states.size:
            empty = (P[terminal_states].sum(axis=-1) == 0) & legal[terminal_states]
            if empty.any():
                # A terminal state given no transitions is absorbing by definition: fill in its self-loop.
                if not P.flags.writeable:
                    P = P.copy()
                for k, s in enumerate(terminal_states):
                    for joint in np.argwhere(empty[k]):
                        P[(int(s), *joint, int(s))] = 1.0
            for s in terminal_states:
                loops = P[int(s), ..., int(s)]
                off = (np.abs(loops - 1.0) > PROBABILITY_TOL) & legal[int(s)]
                if off.any():
                    joint = [int(i) for i in np.argwhere(off)[0]]
                    raise MarkovGameError(
                        f"terminal state {self.describe_state(int(s))} must be absorbing, but under joint action "
                        f"{self.describe_joint_action(joint)} it stays with probability {loops[tuple(joint)]:.10g}, not 1"
                    )
        sums = P.sum(axis=-1)
        off = (np.abs(sums - 1.0) > PROBABILITY_TOL) & legal
        if off.any():
            s, *joint = (int(i) for i in np.argwhere(off)[0])
            raise MarkovGameError(
                f"transition probabilities from state {self.describe_state(s)} under joint action "
                f"{self.describe_joint_action(joint)} sum to {sums[(s, *joint)]:.10g}, not 1"
            )
        return P

    def _check_rewards(self, R: np.ndarray) -> np.ndarray:
        bad = ~np.isfinite(R)
        if bad.any():
            i, s, *joint = (int(k) for k in np.argwhere(bad)[0])
            raise MarkovGameError(
                f"reward of player {self.players[i]!r} in state {self.describe_state(s)} under joint action "
                f"{self.describe_joint_action(joint)} is {R[(i, s, *joint)]}, not a finite number"
            )
        paying = (R[:, self.terminal] != 0)
        if paying.any():
            i, k, *joint = (int(x) for x in np.argwhere(paying)[0])
            s = int(np.flatnonzero(self.terminal)[k])
            raise MarkovGameError(
                f"terminal state {self.describe_state(s)} pays player {self.players[i]!r} "
                f"{R[(i, s, *joint)]:.10g} under joint action {self.describe_joint_action(joint)}; "
                "terminal states pay nothing (put the reward on the transition into them)"
            )
        return R

    @staticmethod
    def _check_gamma(gamma: Any) -> float:
        if isinstance(gamma, bool) or not isinstance(gamma, numbers.Real):
            raise MarkovGameError(f"gamma must be a number in [0, 1], got {gamma!r}")
        if not (0.0 <= float(gamma) <= 1.0):
            raise MarkovGameError(f"gamma must be in [0, 1], got {gamma}")
        return float(gamma)

    def _check_initial(self, initial: Any) -> np.ndarray:
        S = self.num_states
        if initial is None:
            return np.eye(S)[0]
        dist = nested_to_array(initial, MarkovGameError, "initial")
        if dist.shape != (S,):
            raise MarkovGameError(f"initial must be a distribution over the {S} states, got shape {dist.shape}")
        if not np.all(np.isfinite(dist)):
            raise MarkovGameError(f"initial distribution has a non-finite entry: {dist.tolist()}")
        if dist.min() < 0:
            s = int(np.argmin(dist))
            raise MarkovGameError(f"initial distribution gives state {self.describe_state(s)} the negative probability {dist[s]:.10g}")
        total = float(dist.sum())
        if abs(total - 1.0) > PROBABILITY_TOL:
            raise MarkovGameError(f"initial distribution sums to {total:.10g}, not 1")
        on_terminal = np.flatnonzero(self.terminal & (dist > 0))
        if on_terminal.size:
            s = int(on_terminal[0])
            raise MarkovGameError(
                f"initial distribution puts probability {dist[s]:.10g} on terminal state {self.describe_state(s)}"
            )
        return dist

    # --- structure -------------------------------------------------------------------------------

    def __repr__(self) -> str:
        shape = "x".join(str(a) for a in self.num_actions)
        if not self.uniform_actions:
            shape = f"up to {shape}, state-dependent"
        return (
            f"MarkovGame({self.name or 'unnamed'!r}, {self.num_players} players, {self.num_states} states, "
            f"actions {shape}, gamma={self.gamma})"
        )

    def is_zero_sum(self, tol: float = 1e-9) -> bool:
        """True when the players' rewards sum to 0 in every state under every joint action."""
        return bool(np.all(np.abs(self.rewards.sum(axis=0)) <= tol))

    def state_index(self, state: int | str) -> int:
        """The index of a state given by name or index."""
        if isinstance(state, str):
            if state not in self.state_names:
                raise MarkovGameError(f"unknown state {state!r}")
            return self.state_names.index(state)
        if isinstance(state, bool) or not isinstance(state, numbers.Integral) or not 0 <= state < self.num_states:
            raise MarkovGameError(f"state index {state!r} is out of range for {self.num_states} states")
        return int(state)

    def joint_actions(self, state: int | str | None = None) -> list[tuple[int, ...]]:
        """Every joint action (legal in `state` when given), in the order of the arrays' action axes (row-major)."""
        counts = self.num_actions if state is None else self.state_actions[self.state_index(state)]
        return list(itertools.product(*(range(int(n)) for n in counts)))

    def legal_actions(self, state: int | str, player: int) -> list[int]:
        """The actions A_player(state) of `player` in `state`: its first ``state_actions[state, player]``."""
        return list(range(int(self.state_actions[self.state_index(state), player])))

    # --- (de)serialisation -------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (the `from_json` format); terminal states omit rewards and transitions."""
        states = []
        for s in range(self.num_states):
            entry: dict[str, Any] = {"name": self.state_names[s], "terminal": bool(self.terminal[s])}
            # A terminal state with every action is written without arrays (it is filled in on loading).
            if not self.terminal[s] or not np.array_equal(self.state_actions[s], self.num_actions):
                own = tuple(slice(0, int(n)) for n in self.state_actions[s])
                entry["rewards"] = self.rewards[(slice(None), s, *own)].tolist()
                entry["transitions"] = self.transitions[(s, *own)].tolist()
            states.append(entry)
        d: dict[str, Any] = {
            "gamma": self.gamma,
            "players": list(self.players),
            "action_names": [list(a) for a in self.action_names],
            "initial": self.initial.tolist(),
            "states": states,
        }
        if self.name is not None:
            d["name"] = self.name
        return d

    @staticmethod
    def from_dict(d: Any) -> "MarkovGame":
        """Build a game from the JSON format described in the module docstring."""
        if not isinstance(d, Mapping):
            raise MarkovGameError(f"a Markov game must be a JSON object, got {type(d).__name__}")
        known = {"gamma", "players", "initial", "states", "name", "action_names"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise MarkovGameError(f"unknown key {unknown[0]!r} (valid keys: {', '.join(sorted(known))})")
        for key in ("gamma", "states"):
            if key not in d:
                raise MarkovGameError(f"missing the {key!r} key")
        states = d["states"]
        if not isinstance(states, list) or not states:
            raise MarkovGameError("'states' must be a non-empty list of state objects")
        S = len(states)
        names: list[str] = []
        terminal: list[bool] = []
        for s, state in enumerate(states):
            if not isinstance(state, Mapping):
                raise MarkovGameError(f"states[{s}] must be an object, got {type(state).__name__}")
            extra = sorted(set(state) - {"name", "terminal", "rewards", "transitions"})
            if extra:
                raise MarkovGameError(
                    f"states[{s}]: unknown key {extra[0]!r} (valid keys: name, terminal, rewards, transitions)"
                )
            names.append(state.get("name", f"s{s}"))
            flag = state.get("terminal", False)
            if not isinstance(flag, bool):
                raise MarkovGameError(f"states[{s}]: 'terminal' must be true or false, got {flag!r}")
            terminal.append(flag)
        check_names(names, S, "state names", MarkovGameError)

        def where(s: int) -> str:
            return f"state {names[s]!r} (index {s})"

        rewards_list: list[np.ndarray | None] = []
        transitions_list: list[np.ndarray | None] = []
        for s, state in enumerate(states):
            if "rewards" not in state and not terminal[s]:
                raise MarkovGameError(f"{where(s)} is not terminal but has no 'rewards'")
            if "transitions" not in state and not terminal[s]:
                raise MarkovGameError(f"{where(s)} is not terminal but has no 'transitions'")
            rewards_list.append(_state_array(state["rewards"], "rewards", where(s)) if "rewards" in state else None)
            transitions_list.append(
                _state_array(state["transitions"], "transitions", where(s)) if "transitions" in state else None
            )
        # The number of players comes from the first non-terminal state; each state has its own action counts.
        live = [s for s in range(S) if not terminal[s]]
        if not live:
            raise MarkovGameError("every state is terminal: a Markov game needs a non-terminal state")
        first = rewards_list[live[0]]
        assert first is not None
        if first.ndim < 2:
            raise MarkovGameError(
                f"{where(live[0])}: rewards have shape {first.shape}; expected one [A_1]...[A_N] table per player"
            )
        N = first.shape[0]
        if first.ndim - 1 != N:
            raise MarkovGameError(
                f"{where(live[0])}: rewards have shape {first.shape}: {N} player(s) need {N} action "
                f"dimensions, got {first.ndim - 1} (expected [N][A_1]...[A_N])"
            )
        counts: list[tuple[int, ...] | None] = []
        for s in range(S):
            r, t = rewards_list[s], transitions_list[s]
            own: tuple[int, ...] | None = None
            if r is not None:
                if r.ndim != N + 1 or r.shape[0] != N:
                    raise MarkovGameError(
                        f"{where(s)}: rewards have shape {r.shape}, expected {N} tables [A_1]...[A_{N}], one per player"
                    )
                own = tuple(int(n) for n in r.shape[1:])
            if t is not None:
                if own is None and t.ndim == N + 1:
                    own = tuple(int(n) for n in t.shape[:-1])
                if own is None or t.shape != (*own, S):
                    expected = f"{(*own, S)}" if own is not None else f"[A_1]...[A_{N}][{S}]"
                    raise MarkovGameError(
                        f"{where(s)}: transitions have shape {t.shape}, expected {expected} "
                        f"(one probability per next state for each joint action)"
                    )
            if own is not None and min(own) == 0:
                raise MarkovGameError(f"{where(s)}: player {own.index(0)} has no actions there")
            counts.append(own)
        actions = tuple(max(c[i] for c in counts if c is not None) for i in range(N))
        full = [actions if c is None else c for c in counts]  # a terminal state without arrays has every action
        P = np.zeros((S, *actions, S))
        R = np.zeros((N, S, *actions))
        for s in range(S):
            own_slices = tuple(slice(0, n) for n in full[s])
            if rewards_list[s] is not None:
                R[(slice(None), s, *own_slices)] = rewards_list[s]
            if transitions_list[s] is not None:
                P[(s, *own_slices)] = transitions_list[s]
        initial = d.get("initial")
        if isinstance(initial, str):
            if initial not in names:
                raise MarkovGameError(f"'initial' names the unknown state {initial!r}")
            initial = np.eye(S)[names.index(initial)]
        return MarkovGame(
            P,
            R,
            gamma=d["gamma"],
            initial=initial,
            terminal=terminal,
            num_actions=None if all(c == actions for c in full) else [list(c) for c in full],
            players=d.get("players"),
            state_names=names,
            action_names=d.get("action_names"),
            name=d.get("name"),
        )

    @staticmethod
    def from_json(path: str | Path) -> "MarkovGame":
        """Load a game from a JSON file; any problem raises MarkovGameError naming the file."""
        path = Path(path)
        data = read_json(path, MarkovGameError)
        if isinstance(data, Mapping) and "name" not in data:
            data = {**data, "name": path.stem}
        try:
            return MarkovGame.from_dict(data)
        except MarkovGameError as e:
            raise MarkovGameError(f"{path}: {e}") from None

    def to_json(self, path: str | Path) -> None:
        """Write the game as JSON, atomically (`games.io.atomic_write_text`)."""
        atomic_write_text(path, json.dumps(self.to_dict()))

    # --- environments ------------------------------------------------------------------------------

    def parallel_env(self, max_steps: int = 100, render_mode: str | None = None) -> "MarkovGameEnv":
        """A PettingZoo ParallelEnv that samples episodes from this model."""
        return MarkovGameEnv(self, max_steps=max_steps, render_mode=render_mode)

    def env(self, max_steps: int = 100, render_mode: str | None = None) -> AECEnv:
        """The AEC version of `parallel_env` (via pettingzoo's parallel_to_aec)."""
        from pettingzoo.utils.conversions import parallel_to_aec

        return parallel_to_aec(self.parallel_env(max_steps=max_steps, render_mode=render_mode))


def _state_array(data: Any, label: str, where: str) -> np.ndarray:
    """One state's nested list as an array; errors are prefixed with the state they are in."""
    try:
        return nested_to_array(data, MarkovGameError, label)
    except MarkovGameError as e:
        raise MarkovGameError(f"{where}: {e}") from None


class MarkovGameEnv(ParallelEnv):
    """Episodes of a MarkovGame: every player observes the state one-hot and acts simultaneously.

    The initial state is drawn from ``game.initial`` and each next state from
    ``game.transitions[s, a]`` with a `np.random.Generator` seeded by ``reset(seed=...)``. Each step
    pays ``game.rewards[:, s, a]``. Reaching a terminal state terminates the episode; reaching
    `max_steps` steps first truncates it. ``infos[agent]["state"]`` is the state's index.

    Where the action sets depend on the state, each action space is the player's largest set and
    observations follow PettingZoo's (and the OpenSpiel env's) convention
    ``{"observation": one-hot, "action_mask": int8, 1 = legal in the current state}``, which marl's
    collector splits into ``obs`` and ``legal_mask``; an illegal action is a PolicyError. Games
    whose states all offer every action keep the plain one-hot observation.
    """

    metadata = {"render_modes": ["human", "ansi"], "name": "markov_game_v0", "is_parallelizable": True}

    def __init__(self, game: MarkovGame, max_steps: int = 100, render_mode: str | None = None) -> None:
        self.max_steps = check_env_options("max_steps", max_steps, render_mode, self.metadata["render_modes"])
        self.game = game
        self.render_mode = render_mode
        self.possible_agents = list(game.players)
        self.agents: list[str] = []
        S = game.num_states
        # Created once: the API requires the same space object on every call.
        one_hot = {a: spaces.Box(0.0, 1.0, shape=(S,), dtype=np.float32) for a in self.possible_agents}
        self._observation_spaces: dict[str, spaces.Space] = one_hot if game.uniform_actions else {
            a: spaces.Dict({"observation": one_hot[a], "action_mask": spaces.Box(0, 1, shape=(n,), dtype=np.int8)})
            for a, n in zip(self.possible_agents, game.num_actions)
        }
        self._action_spaces = {a: spaces.Discrete(n) for a, n in zip(self.possible_agents, game.num_actions)}
        self.state_space = spaces.Box(0.0, 1.0, shape=(S,), dtype=np.float32)
        self._rng: np.random.Generator | None = None
        self._state = 0
        self._steps = 0
        self._last: tuple[tuple[int, ...], np.ndarray] | None = None

    def observation_space(self, agent: str) -> spaces.Space:
        """The observation space of `agent` (the same object on every call)."""
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        """The action space of `agent` (the same object on every call)."""
        return self._action_spaces[agent]

    def _one_hot(self) -> np.ndarray:
        obs = np.zeros(self.game.num_states, dtype=np.float32)
        obs[self._state] = 1.0
        return obs

    def _sample(self, probabilities: np.ndarray) -> int:
        assert self._rng is not None
        cumulative = np.cumsum(probabilities)
        index = int(np.searchsorted(cumulative, self._rng.random() * cumulative[-1], side="right"))
        return min(index, len(probabilities) - 1)

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start an episode in a state drawn from the initial distribution -> (observations, infos)."""
        if seed is not None or self._rng is None:
            self._rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self._state = self._sample(self.game.initial)
        self._steps = 0
        self._last = None
        return self._observations(self.agents), {a: {"state": self._state} for a in self.agents}

    def _observations(self, agents: list[str]) -> dict[str, Any]:
        obs = self._one_hot()
        if self.game.uniform_actions:
            return {a: obs.copy() for a in agents}
        masks = self.game.action_masks
        return {
            a: {"observation": obs.copy(), "action_mask": masks[i][self._state].astype(np.int8)}
            for i, a in enumerate(self.possible_agents) if a in agents
        }

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """One simultaneous move of every player -> (obs, rewards, terminations, truncations, infos)."""
        if not self.agents:
            raise PolicyError("step() called on a finished episode; call reset() first")
        joint_t = joint_action(actions, self.agents, self.game.num_actions, "step")
        if not self.game.uniform_actions:
            for agent, action, n in zip(self.agents, joint_t, self.game.state_actions[self._state]):
                if action >= n:
                    raise PolicyError(
                        f"action {action} of agent {agent!r} is not legal in state "
                        f"{self.game.describe_state(self._state)}, which offers it actions [0, {int(n)})"
                    )
        stage = self.game.rewards[(slice(None), self._state, *joint_t)]
        self._last = (joint_t, stage)
        self._state = self._sample(self.game.transitions[(self._state, *joint_t)])
        self._steps += 1
        terminated = bool(self.game.terminal[self._state])
        truncated = not terminated and self._steps >= self.max_steps
        agents = self.agents
        observations = self._observations(agents)
        rewards = {a: float(stage[i]) for i, a in enumerate(agents)}
        terminations = {a: terminated for a in agents}
        truncations = {a: truncated for a in agents}
        infos = {a: {"state": self._state} for a in agents}
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The global state, one-hot (the same as every observation)."""
        return self._one_hot()

    def render(self) -> str | None:
        """Describe the current state and the last step ("ansi" returns the text, "human" prints it)."""
        if self.render_mode is None:
            return None
        text = f"step {self._steps}: state {self.game.state_names[self._state]!r}"
        if self._last is not None:
            joint, stage = self._last
            moves = ", ".join(
                f"{agent}: {self.game.action_names[i][a]} ({r:+g})"
                for i, (agent, a, r) in enumerate(zip(self.possible_agents, joint, stage))
            )
            text += f" after {moves}"
        if self.render_mode == "human":
            print(text)
            return None
        return text

    def close(self) -> None:
        """Nothing to release."""
