"""Normal-form games: N payoff tensors, one per player (the one-shot case of seed A13.259).

A `NormalFormGame` holds ``payoffs`` of shape ``[N, A_0, ..., A_{N-1}]``: ``payoffs[p][a_0]...[a_{N-1}]``
is player p's payoff when each player q plays action ``a_q``. The solvers (Nash, NashConv,
alpha-rank, replicator dynamics, regret matching) work on this array; `parallel_env` hands out the
repeated game as a PettingZoo `ParallelEnv` so learners can train on it.

Files (`load_payoffs`):

- ``.json``: ``{"payoffs": [...], "players": [...], "actions": [[...], ...], "name": "..."}``, where
  only ``payoffs`` is required. ``payoffs`` is either the full ``[N, A_0, ..., A_{N-1}]`` nested list
  or a single 2-D matrix ``M``, which means the two-player zero-sum game with row payoffs ``M``
  and column payoffs ``-M``.
- ``.npy``: one numeric array of shape ``[N, A_0, ..., A_{N-1}]`` (loaded without pickle).
- ``.csv``: one line per row action, one cell per column action (no header; blank lines and lines
  starting with ``#`` are skipped). Either every cell holds two numbers separated by whitespace,
  ``"u_row u_col"`` (a bimatrix game), or every cell holds one number ``u_row`` (a zero-sum matrix
  game: the column player gets ``-u_row``).
"""

from __future__ import annotations

import csv
import math
import numbers
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv

from games.errors import GameError, PayoffError, PolicyError, UnknownGameError
from games.io import MAX_FILE_BYTES, display_path, read_json, read_npy_header, read_text
from games.validation import check_env_options, check_names, is_sequence, joint_action, nested_to_array

# Probability vectors from solvers carry round-off; these tolerances accept it and nothing more.
PROBABILITY_SUM_TOL = 1e-6
NEGATIVE_PROBABILITY_TOL = 1e-9


def _player_of_path(path: Sequence[int]) -> str | None:
    return f"player {path[0]}'s payoffs are ragged" if path else None


# --- the model --------------------------------------------------------------------------------


class NormalFormGame:
    """An N-player normal-form game given by payoff tensors of shape [N, A_0, ..., A_{N-1}]."""

    def __init__(
        self,
        payoffs: Any,
        players: Sequence[str] | None = None,
        actions: Sequence[Sequence[str]] | None = None,
        name: str | None = None,
    ) -> None:
        array = nested_to_array(payoffs, PayoffError, "payoffs", _player_of_path)
        if array.ndim == 0:
            raise PayoffError("payoffs are a single number: expected [N, A_0, ..., A_(N-1)], one payoff tensor per player")
        if array.ndim <= 1 and array.size == 0:
            raise PayoffError("payoffs are empty: a normal-form game needs at least 2 players")
        num_players = array.shape[0]
        if num_players < 2:
            raise PayoffError(f"a normal-form game needs at least 2 players, got {num_players}")
        if array.ndim == 1:
            raise PayoffError(
                f"payoffs have shape {array.shape}: expected [N, A_0, ..., A_(N-1)], one payoff tensor per player"
            )
        if array.ndim - 1 != num_players:
            raise PayoffError(
                f"payoffs have shape {array.shape}: {num_players} players need {num_players} action "
                f"dimensions after the first, i.e. shape [{num_players}, A_0, ..., A_{num_players - 1}], "
                f"but there are {array.ndim - 1}"
            )
        for p, count in enumerate(array.shape[1:]):
            if count == 0:
                raise PayoffError(f"player {p} has no actions (payoffs have shape {array.shape})")
        bad = ~np.isfinite(array)
        if bad.any():
            first = tuple(int(i) for i in np.argwhere(bad)[0])
            raise PayoffError(
                f"payoff of player {first[0]} at joint action {first[1:]} is {array[first]}, not a finite number"
            )
        array.flags.writeable = False
        self.payoffs: np.ndarray = array
        self.num_players: int = num_players
        self.num_actions: tuple[int, ...] = tuple(int(a) for a in array.shape[1:])
        if players is None:
            self.players: list[str] = [f"player_{p}" for p in range(num_players)]
        else:
            self.players = check_names(players, num_players, "players", PayoffError)
        if actions is None:
            self.actions: list[list[str]] = [[f"a{i}" for i in range(n)] for n in self.num_actions]
        else:
            if isinstance(actions, str) or not is_sequence(actions):
                raise PayoffError(f"actions must be a list of {num_players} lists of names, got {actions!r}")
            if len(actions) != num_players:
                raise PayoffError(f"actions has {len(actions)} lists of names, expected one per player ({num_players})")
            self.actions = [
                check_names(a, n, f"actions[{p}] (player {p})", PayoffError)
                for p, (a, n) in enumerate(zip(actions, self.num_actions))
            ]
        if name is not None and not isinstance(name, str):
            raise PayoffError(f"name must be a string, got {name!r}")
        self.name: str | None = name

    def __repr__(self) -> str:
        shape = "x".join(str(a) for a in self.num_actions)
        return f"NormalFormGame({self.name or 'unnamed'!r}, {self.num_players} players, {shape})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, NormalFormGame):
            return NotImplemented
        return (
            np.array_equal(self.payoffs, other.payoffs)
            and self.players == other.players
            and self.actions == other.actions
            and self.name == other.name
        )

    # --- structure ---------------------------------------------------------------------------

    def is_zero_sum(self, tol: float = 1e-9) -> bool:
        """True when the players' payoffs sum to 0 at every joint action (within `tol`)."""
        return bool(np.all(np.abs(self.payoffs.sum(axis=0)) <= tol))

    def is_constant_sum(self, tol: float = 1e-9) -> bool:
        """True when the players' payoffs sum to the same constant at every joint action."""
        total = self.payoffs.sum(axis=0)
        return bool(total.max() - total.min() <= tol)

    def is_cooperative(self, tol: float = 1e-9) -> bool:
        """True when every player gets the same payoff at every joint action (a team game)."""
        return bool(np.all(np.abs(self.payoffs - self.payoffs[0]) <= tol))

    def player_index(self, player: int | str) -> int:
        """The integer index of `player`, given as an index or a name."""
        if isinstance(player, str):
            if player not in self.players:
                raise PolicyError(f"unknown player {player!r}; the players are {self.players}")
            return self.players.index(player)
        if isinstance(player, bool) or not isinstance(player, numbers.Integral):
            raise PolicyError(f"player must be an index or a name, got {player!r}")
        if not 0 <= int(player) < self.num_players:
            raise PolicyError(f"player index {player} is out of range for a {self.num_players}-player game")
        return int(player)

    # --- payoffs of mixed profiles ------------------------------------------------------------

    def _profile(self, profile: Any) -> list[np.ndarray]:
        """Validate a mixed profile: one probability vector per player, in player order or by name."""
        if isinstance(profile, Mapping):
            keys = set(profile)
            if keys != set(self.players):
                missing = [p for p in self.players if p not in keys]
                extra = sorted(str(k) for k in keys - set(self.players))
                raise PolicyError(f"profile must have one entry per player; missing {missing}, unknown {extra}")
            profile = [profile[p] for p in self.players]
        if isinstance(profile, np.ndarray) and profile.ndim == 2:
            profile = list(profile)
        if isinstance(profile, str) or not is_sequence(profile):
            raise PolicyError(f"profile must be a list of {self.num_players} probability vectors, got {profile!r}")
        if len(profile) != self.num_players:
            raise PolicyError(f"profile has {len(profile)} strategies, expected {self.num_players} (one per player)")
        out = []
        for p, (strategy, n) in enumerate(zip(profile, self.num_actions)):
            try:
                vector = np.asarray(strategy, dtype=np.float64)
            except (TypeError, ValueError):
                raise PolicyError(f"strategy of player {p} is not a vector of numbers: {strategy!r}") from None
            if vector.shape != (n,):
                raise PolicyError(f"strategy of player {p} has shape {vector.shape}, expected ({n},)")
            if not np.all(np.isfinite(vector)):
                raise PolicyError(f"strategy of player {p} contains a non-finite probability: {vector.tolist()}")
            if vector.min() < -NEGATIVE_PROBABILITY_TOL:
                a = int(np.argmin(vector))
                raise PolicyError(f"strategy of player {p} gives action {a} the negative probability {vector[a]}")
            total = float(vector.sum())
            if abs(total - 1.0) > PROBABILITY_SUM_TOL:
                raise PolicyError(f"strategy of player {p} sums to {total:.10g}, not 1")
            out.append(np.clip(vector, 0.0, None))
        return out

    def expected_payoffs(self, profile: Any) -> np.ndarray:
        """Expected payoff of every player under a mixed profile -> array of shape [N]."""
        strategies = self._profile(profile)
        values = self.payoffs
        # Contract the last action axis first so the remaining axis numbers stay valid.
        for p in reversed(range(self.num_players)):
            values = np.tensordot(values, strategies[p], axes=([p + 1], [0]))
        return np.asarray(values, dtype=np.float64)

    def deviation_payoffs(self, profile: Any, player: int | str) -> np.ndarray:
        """Payoff to `player` of each of its pure actions against the others' mixture -> [A_player]."""
        p = self.player_index(player)
        strategies = self._profile(profile)
        values = self.payoffs[p]
        for q in reversed(range(self.num_players)):
            if q != p:
                values = np.tensordot(values, strategies[q], axes=([q], [0]))
        return np.asarray(values, dtype=np.float64)

    # --- (de)serialisation --------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: {"payoffs", "players", "actions", "name"} (the `.json` file format)."""
        d: dict[str, Any] = {
            "payoffs": self.payoffs.tolist(),
            "players": list(self.players),
            "actions": [list(a) for a in self.actions],
        }
        if self.name is not None:
            d["name"] = self.name
        return d

    @staticmethod
    def from_dict(d: Any) -> "NormalFormGame":
        """Inverse of `to_dict`; a single 2-D matrix under "payoffs" means a two-player zero-sum game."""
        if not isinstance(d, Mapping):
            raise PayoffError(f"a normal-form game must be a JSON object with a 'payoffs' key, got {type(d).__name__}")
        unknown = sorted(set(d) - {"payoffs", "players", "actions", "name"})
        if unknown:
            raise PayoffError(f"unknown key {unknown[0]!r} (valid keys: payoffs, players, actions, name)")
        if "payoffs" not in d:
            raise PayoffError("missing the 'payoffs' key")
        payoffs = d["payoffs"]
        if _matrix_depth(payoffs) == 2:
            matrix = nested_to_array(
                payoffs, PayoffError, "payoffs", lambda path: "the payoff matrix is ragged" if path else None
            )
            if matrix.size == 0:
                raise PayoffError("the payoff matrix is empty")
            payoffs = np.stack([matrix, -matrix])
        return NormalFormGame(payoffs, players=d.get("players"), actions=d.get("actions"), name=d.get("name"))

    # --- environments -------------------------------------------------------------------------

    def parallel_env(self, rounds: int = 1, render_mode: str | None = None) -> "RepeatedMatrixEnv":
        """The game repeated `rounds` times as a PettingZoo ParallelEnv (observation: last joint action)."""
        return RepeatedMatrixEnv(self, rounds=rounds, render_mode=render_mode)

    def env(self, rounds: int = 1, render_mode: str | None = None) -> AECEnv:
        """The AEC version of `parallel_env` (players act in turn; payoffs arrive after the last)."""
        from pettingzoo.utils.conversions import parallel_to_aec

        return parallel_to_aec(self.parallel_env(rounds=rounds, render_mode=render_mode))


def _matrix_depth(data: Any) -> int:
    depth = 0
    while is_sequence(data):
        depth += 1
        if len(data) == 0:
            break
        data = data[0]
    return depth


# --- the repeated-game environment -------------------------------------------------------------


class RepeatedMatrixEnv(ParallelEnv):
    """A normal-form game played `rounds` times; each player observes the previous joint action.

    The observation is the one-hot encoding of every player's previous action, concatenated in
    player order (all zeros in the first round). Rewards are the stage payoffs. The game ends on
    its own after `rounds` rounds, so the last step is a termination, not a truncation: there is
    no value beyond it to bootstrap. There is no randomness; `reset(seed=...)` is accepted for
    the API's sake.
    """

    metadata = {"render_modes": ["human", "ansi"], "name": "repeated_matrix_v0", "is_parallelizable": True}

    def __init__(self, game: NormalFormGame, rounds: int = 1, render_mode: str | None = None) -> None:
        self.rounds = check_env_options("rounds", rounds, render_mode, self.metadata["render_modes"])
        self.game = game
        self.render_mode = render_mode
        self.possible_agents = list(game.players)
        self.agents: list[str] = []
        size = int(sum(game.num_actions))
        self._offsets = np.concatenate([[0], np.cumsum(game.num_actions)[:-1]]).astype(int)
        # Spaces are created once: the API requires the same object on every call, and seeding a
        # space must stick.
        self._observation_spaces = {
            a: spaces.Box(0.0, 1.0, shape=(size,), dtype=np.float32) for a in self.possible_agents
        }
        self._action_spaces = {a: spaces.Discrete(n) for a, n in zip(self.possible_agents, game.num_actions)}
        self.state_space = spaces.Box(0.0, 1.0, shape=(size,), dtype=np.float32)
        self._observation = np.zeros(size, dtype=np.float32)
        self._last_joint: tuple[int, ...] | None = None
        self._last_rewards: list[float] | None = None
        self._round = 0

    def observation_space(self, agent: str) -> spaces.Box:
        """The observation space of `agent` (the same object on every call)."""
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        """The action space of `agent` (the same object on every call)."""
        return self._action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start a new repeated game: returns (observations, infos) with all-zero observations."""
        self.agents = list(self.possible_agents)
        self._round = 0
        self._observation = np.zeros_like(self._observation)
        self._last_joint = None
        self._last_rewards = None
        observations = {a: self._observation.copy() for a in self.agents}
        infos: dict[str, dict] = {a: {"round": 0} for a in self.agents}
        return observations, infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Play one round: every live agent's action -> (obs, rewards, terminations, truncations, infos)."""
        if not self.agents:
            raise PolicyError("step() called on a finished game; call reset() first")
        joint_t = joint_action(actions, self.agents, self.game.num_actions, "round")
        stage = self.game.payoffs[(slice(None),) + joint_t]
        self._round += 1
        self._last_joint = joint_t
        self._last_rewards = [float(r) for r in stage]
        self._observation = np.zeros_like(self._observation)
        self._observation[self._offsets + np.asarray(joint_t)] = 1.0
        done = self._round >= self.rounds
        agents = self.agents
        observations = {a: self._observation.copy() for a in agents}
        rewards = {a: float(stage[p]) for p, a in enumerate(agents)}
        terminations = {a: done for a in agents}
        truncations = {a: False for a in agents}
        infos = {a: {"round": self._round, "joint_action": joint_t} for a in agents}
        if done:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The global state: the previous joint action, one-hot (the same as every observation)."""
        return self._observation.copy()

    def render(self) -> str | None:
        """Describe the last round ("ansi" returns the text, "human" prints it)."""
        if self.render_mode is None:
            return None
        if self._last_joint is None:
            text = f"round 0/{self.rounds}"
        else:
            moves = ", ".join(
                f"{agent}: {self.game.actions[p][a]} ({r:+g})"
                for p, (agent, a, r) in enumerate(zip(self.possible_agents, self._last_joint, self._last_rewards or []))
            )
            text = f"round {self._round}/{self.rounds}: {moves}"
        if self.render_mode == "human":
            print(text)
            return None
        return text

    def close(self) -> None:
        """Nothing to release."""


# --- files ---------------------------------------------------------------------------------------


def load_payoffs(path: str | Path) -> NormalFormGame:
    """Load a normal-form game from a .json, .npy or .csv file (formats in the module docstring)."""
    path = Path(path)
    shown = display_path(path)
    suffix = path.suffix.lower()
    loaders = {".json": _load_json, ".npy": _load_npy, ".csv": _load_csv}
    if suffix not in loaders:
        raise PayoffError(f"{shown}: unknown payoff file type {suffix or '(no suffix)'!r} (expected .json, .npy or .csv)")
    try:
        if not path.exists():
            raise PayoffError(f"{shown}: no such file")
        if not path.is_file():
            raise PayoffError(f"{shown}: not a regular file")
        if path.stat().st_size > MAX_FILE_BYTES:
            raise PayoffError(f"{shown}: the file is {path.stat().st_size} bytes, more than the limit of {MAX_FILE_BYTES}")
        return loaders[suffix](path)
    except PayoffError as e:
        message = str(e)
        if shown != str(path):
            message = message.replace(str(path), shown)
        if message.startswith(f"{shown}:"):
            raise PayoffError(message) from None
        raise PayoffError(f"{shown}: {message}") from None
    except GameError:
        raise
    except (OSError, ValueError) as e:
        raise PayoffError(f"{shown}: cannot read the file ({getattr(e, 'strerror', None) or e})") from None


def _load_json(path: Path) -> NormalFormGame:
    data = read_json(path, PayoffError)
    if isinstance(data, Mapping) and "name" not in data:
        data = {**data, "name": path.stem}
    return NormalFormGame.from_dict(data)


# A payoff array larger than this is refused from its header, before any memory is allocated.
MAX_PAYOFF_ENTRIES = 50_000_000
# Payoff tensors have one dimension per player and one for the players: [N, A_0, ..., A_(N-1)].
_MAX_PAYOFF_DIMENSIONS = 33


def _npy_header(path: Path) -> tuple[tuple[int, ...], np.dtype, int]:
    """The shape, dtype and data offset of a .npy file, read from its header alone."""
    with path.open("rb") as f:
        if not f.read(1):
            raise PayoffError(f"{path}: the file is empty")
        f.seek(0)
        return read_npy_header(f, lambda problem: PayoffError(f"{path}: {problem}"))


def _load_npy(path: Path) -> NormalFormGame:
    shape, dtype, offset = _npy_header(path)
    if dtype.hasobject:
        # Object arrays need pickle, which is refused: nothing loaded from disk may run code.
        raise PayoffError(f"{path}: not a numeric .npy array (it holds pickled objects, which are not loaded)")
    if dtype.kind not in "biuf":
        raise PayoffError(f"{path}: a payoff array must hold numbers, not dtype {dtype}")
    if not shape:
        raise PayoffError(f"{path}: a single number (a 0-d array), not payoffs of shape [N, A_0, ..., A_(N-1)]")
    if len(shape) > _MAX_PAYOFF_DIMENSIONS:
        raise PayoffError(f"{path}: an array of {len(shape)} dimensions (at most {_MAX_PAYOFF_DIMENSIONS} are read)")
    entries = math.prod(shape)
    if entries > MAX_PAYOFF_ENTRIES:
        raise PayoffError(
            f"{path}: the header claims shape {shape} ({entries} entries); at most {MAX_PAYOFF_ENTRIES} are read"
        )
    size = path.stat().st_size
    if offset + entries * dtype.itemsize > size:
        raise PayoffError(
            f"{path}: the header claims shape {shape} ({entries * dtype.itemsize} bytes of data) "
            f"but the file holds {max(size - offset, 0)} bytes after it"
        )
    try:
        array = np.load(path, allow_pickle=False)
    except ValueError as e:
        if "pickle" in str(e):
            raise PayoffError(f"{path}: not a numeric .npy array (it holds pickled objects, which are not loaded)") from None
        raise PayoffError(f"{path}: not a valid .npy file ({e})") from None
    except (OSError, EOFError) as e:
        raise PayoffError(f"{path}: not a valid .npy file ({e})") from None
    return NormalFormGame(array, name=path.stem)


def _shown(cell: str) -> str:
    """A cell as quoted in an error line: repr, cut to 40 characters."""
    text = cell.strip()
    return repr(text) if len(text) <= 40 else repr(text[:37]) + "..."


def _load_csv(path: Path) -> NormalFormGame:
    text = read_text(path, PayoffError)
    rows: list[tuple[int, list[str]]] = []
    reader = csv.reader(text.splitlines())
    try:
        for line_number, cells in enumerate(reader, start=1):
            if not cells or all(not c.strip() for c in cells) or cells[0].lstrip().startswith("#"):
                continue
            rows.append((line_number, cells))
    except csv.Error as e:
        raise PayoffError(f"{path}: not a valid CSV file (line {reader.line_num}: {e})") from None
    if len(rows) * max((len(cells) for _, cells in rows), default=0) > MAX_PAYOFF_ENTRIES:
        raise PayoffError(f"{path}: more than {MAX_PAYOFF_ENTRIES} payoff cells")
    if not rows:
        raise PayoffError(f"{path}: the file has no payoff rows")
    width = len(rows[0][1])
    row_payoffs = np.empty((len(rows), width))
    col_payoffs = np.empty((len(rows), width))
    numbers_per_cell: int | None = None
    first_cell = ""
    for r, (line_number, cells) in enumerate(rows):
        if len(cells) != width:
            raise PayoffError(
                f"{path}: line {line_number} has {len(cells)} cells, expected {width} (as line {rows[0][0]} has)"
            )
        for c, cell in enumerate(cells):
            parts = cell.split()
            where = f"{path}: line {line_number}, cell {c + 1}"
            if len(parts) not in (1, 2):
                raise PayoffError(f"{where}: {_shown(cell)} must be one number or two numbers separated by a space")
            if numbers_per_cell is None:
                numbers_per_cell, first_cell = len(parts), f"line {line_number}, cell {c + 1}"
            elif len(parts) != numbers_per_cell:
                raise PayoffError(
                    f"{where}: {_shown(cell)} has {len(parts)} number(s) but {first_cell} has {numbers_per_cell}; "
                    "use one number per cell (zero-sum) or two (bimatrix) throughout"
                )
            try:
                values = [float(x) for x in parts]
            except ValueError:
                raise PayoffError(f"{where}: {_shown(cell)} is not a number") from None
            for v in values:
                if not math.isfinite(v):
                    raise PayoffError(f"{where}: {_shown(cell)} is not a finite number")
            row_payoffs[r, c] = values[0]
            col_payoffs[r, c] = values[1] if len(values) == 2 else -values[0]
    return NormalFormGame(np.stack([row_payoffs, col_payoffs]), name=path.stem)


# --- the catalogue ------------------------------------------------------------------------------

# Every game below uses OpenSpiel's payoffs and action names (pyspiel.load_game("matrix_...")), so
# each can be cross-checked against pyspiel; the OpenSpiel name is given with each.
_RPS = ["rock", "paper", "scissors"]
_CATALOGUE: dict[str, tuple[list, list, list[str]]] = {
    # matrix_rps: unique Nash equilibrium uniform, value 0.
    "rps": ([[0, -1, 1], [1, 0, -1], [-1, 1, 0]], [[0, 1, -1], [-1, 0, 1], [1, -1, 0]], _RPS),
    # matrix_brps: unique Nash equilibrium (1/16, 5/8, 5/16) for both players, value 0.
    "biased_rps": ([[0, -25, 50], [25, 0, -5], [-50, 5, 0]], [[0, 25, -50], [-25, 0, 5], [50, -5, 0]], _RPS),
    # matrix_mp: unique Nash equilibrium (1/2, 1/2).
    "matching_pennies": ([[1, -1], [-1, 1]], [[-1, 1], [1, -1]], ["heads", "tails"]),
    # matrix_pd: defect strictly dominates, so (defect, defect) is the unique Nash equilibrium.
    "prisoners_dilemma": ([[5, 0], [10, 1]], [[5, 10], [0, 1]], ["cooperate", "defect"]),
    # matrix_bos: equilibria (B, B), (S, S) and the mixed one (row B 3/5, column B 2/5).
    "battle_of_sexes": ([[3, 0], [0, 2]], [[2, 0], [0, 3]], ["bach", "stravinsky"]),
    # matrix_sh: equilibria (stag, stag), (hare, hare) and a mixed one (stag 1/2).
    "stag_hunt": ([[2, 0], [1, 1]], [[2, 1], [0, 1]], ["stag", "hare"]),
    # matrix_cd: equilibria (dare, chicken), (chicken, dare) and a mixed one (dare 1/2).
    "chicken": ([[0, 4], [1, 3]], [[0, 1], [4, 3]], ["dare", "chicken"]),
    # matrix_shapleys_game: unique Nash equilibrium uniform; fictitious play cycles around it.
    "shapley": ([[0, 0, 1], [1, 0, 0], [0, 1, 0]], [[0, 1, 0], [0, 0, 1], [1, 0, 0]], _RPS),
    # matrix_coordination: identical payoffs (a team game); (left, left) and (right, right) pay 1.
    "coordination": ([[1, 0], [0, 1]], [[1, 0], [0, 1]], ["left", "right"]),
}
MATRIX_GAMES: tuple[str, ...] = tuple(_CATALOGUE)
OPENSPIEL_NAMES: dict[str, str] = {
    "rps": "matrix_rps",
    "biased_rps": "matrix_brps",
    "matching_pennies": "matrix_mp",
    "prisoners_dilemma": "matrix_pd",
    "battle_of_sexes": "matrix_bos",
    "stag_hunt": "matrix_sh",
    "chicken": "matrix_cd",
    "shapley": "matrix_shapleys_game",
    "coordination": "matrix_coordination",
}


def matrix_game(name: str) -> NormalFormGame:
    """A fresh catalogue game by name (see MATRIX_GAMES)."""
    if name not in _CATALOGUE:
        raise UnknownGameError(f"unknown matrix game {name!r}; the matrix games are {', '.join(MATRIX_GAMES)}")
    row, col, actions = _CATALOGUE[name]
    return NormalFormGame([row, col], actions=[list(actions), list(actions)], name=name)


def parallel_env(name: str = "rps", rounds: int = 1, render_mode: str | None = None) -> RepeatedMatrixEnv:
    """The repeated catalogue game `name` as a PettingZoo ParallelEnv."""
    return matrix_game(name).parallel_env(rounds=rounds, render_mode=render_mode)


def env(name: str = "rps", rounds: int = 1, render_mode: str | None = None) -> AECEnv:
    """The repeated catalogue game `name` as a PettingZoo AECEnv (via parallel_to_aec)."""
    return matrix_game(name).env(rounds=rounds, render_mode=render_mode)
