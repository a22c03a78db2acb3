"""PettingZoo's classic board games that need nothing beyond what marl installs.

`CLASSIC_GAMES` describes each game and is what `games.catalog` registers as
``classic/<name>``; `make_classic` builds the environment through ``pettingzoo.make``.

Included (pettingzoo 1.27): connect_four_v3, tictactoe_v3, go_v5 (turn-based, AEC, with an
``action_mask`` in every observation) and rps_v2 (simultaneous moves, served as a ParallelEnv).
Left out because their imports fail here: chess_v6 (needs python-chess), hanabi_v5 (needs
shimmy + OpenSpiel's hanabi), leduc_holdem_v4 / texas_holdem_v4 / texas_holdem_no_limit_v6
(need rlcard). Leduc hold'em is available exactly as ``openspiel/leduc_poker``.

pettingzoo is imported only inside `make_classic`, so listing games stays fast.
"""

from __future__ import annotations

import functools
import math
from typing import Any

from games.errors import GameOptionError, UnknownGameError


def _two_players(options: dict[str, Any]) -> int:
    return 2


CLASSIC_GAMES: dict[str, dict[str, Any]] = {
    "connect_four": {
        "description": "connect four on a 6x7 board (PettingZoo connect_four_v3); illegal moves lose",
        "api": "aec",
        "kind": "zero-sum",
        "options": {},
        "players": _two_players,
    },
    "tictactoe": {
        "description": "tic-tac-toe (PettingZoo tictactoe_v3); illegal moves lose",
        "api": "aec",
        "kind": "zero-sum",
        "options": {},
        "players": _two_players,
    },
    "go": {
        "description": "Go with Tromp-Taylor scoring (PettingZoo go_v5); ?board_size=9 for a small board",
        "api": "aec",
        "kind": "zero-sum",
        "options": {"board_size": 19, "komi": 7.5},
        "players": _two_players,
    },
    "rps": {
        "description": "repeated rock-paper-scissors, or its odd-sized extensions (PettingZoo rps_v2)",
        # rps_v2's raw env is an AECEnv, but both players move simultaneously and PettingZoo
        # registers a parallel entry point; the parallel form states the move structure honestly.
        "api": "parallel",
        "kind": "zero-sum",
        "options": {"num_actions": 3, "max_cycles": 15},
        "players": _two_players,
    },
}

_IDS: dict[str, str] = {
    "connect_four": "classic/connect_four_v3",
    "tictactoe": "classic/tictactoe_v3",
    "go": "classic/go_v5",
    "rps": "classic/rps_v2",
}

# Go's board is at most 19x19 on real boards; PettingZoo accepts more, but observations grow
# as board_size**2 * 17 and nothing here is tuned for it.
_MAX_GO_BOARD = 25


def make_classic(name: str, options: dict[str, Any]) -> Any:
    """A fresh PettingZoo classic env: an AECEnv for turn-based games, a ParallelEnv for rps."""
    if name not in CLASSIC_GAMES:
        valid = ", ".join(sorted(CLASSIC_GAMES))
        raise UnknownGameError(f"unknown classic game {name!r} (valid: {valid})")
    kwargs = _checked_options(name, options)
    import pettingzoo

    meta = CLASSIC_GAMES[name]
    env = pettingzoo.make(meta["api"], _IDS[name], render_mode=None, **kwargs)
    if name == "go":
        env = _guard_go_board(env)
    return env


def _checked_options(name: str, options: dict[str, Any]) -> dict[str, Any]:
    defaults = CLASSIC_GAMES[name]["options"]
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        valid = ", ".join(sorted(defaults)) or "none"
        raise GameOptionError(f"classic game {name!r} has no option {unknown[0]!r} (valid options: {valid})")
    resolved = {**defaults, **options}
    if name == "go":
        size = resolved["board_size"]
        if isinstance(size, bool) or not isinstance(size, int) or not 2 <= size <= _MAX_GO_BOARD:
            raise GameOptionError(
                f"option 'board_size' of go must be an int in [2, {_MAX_GO_BOARD}], got {size!r}"
            )
        komi = resolved["komi"]
        if isinstance(komi, bool) or not isinstance(komi, (int, float)) or not math.isfinite(komi):
            raise GameOptionError(f"option 'komi' of go must be a finite float, got {komi!r}")
        resolved["komi"] = float(komi)
    if name == "rps":
        actions = resolved["num_actions"]
        # Each action must beat exactly half of the others, which needs an odd count >= 3.
        if isinstance(actions, bool) or not isinstance(actions, int) or actions < 3 or actions % 2 == 0:
            raise GameOptionError(f"option 'num_actions' of rps must be an odd int >= 3, got {actions!r}")
        cycles = resolved["max_cycles"]
        if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
            raise GameOptionError(f"option 'max_cycles' of rps must be an int >= 1, got {cycles!r}")
    return resolved


def _guard_go_board(env: Any) -> Any:
    """Wrap a go_v5 env so that it keeps working next to go envs of another board size.

    PettingZoo's go stores the board size in module globals of ``go_base`` (set in the env's
    constructor), so building a 9x9 env breaks a live 19x19 one with an IndexError. The wrapper
    restores this env's size before every call that touches the board.
    """
    return _go_guard_class()(env)


@functools.lru_cache(maxsize=None)
def _go_guard_class() -> type:
    # Built once, on first use, because its base class lives in pettingzoo (not imported at top).
    from pettingzoo.classic.go import go_base
    from pettingzoo.utils import BaseWrapper

    class GoBoardSizeGuard(BaseWrapper):
        """Re-applies the wrapped go env's board size to ``go_base`` before it is used."""

        def _restore(self) -> None:
            raw = self.unwrapped
            if go_base.N != raw._N:
                raw._overwrite_go_global_variables(board_size=raw._N)

        def reset(self, seed: int | None = None, options: dict | None = None) -> None:
            """Reset, with this env's board size in force."""
            self._restore()
            super().reset(seed=seed, options=options)

        def step(self, action: Any) -> None:
            """Step, with this env's board size in force."""
            self._restore()
            super().step(action)

        def observe(self, agent: str) -> Any:
            """Observe, with this env's board size in force."""
            self._restore()
            return super().observe(agent)

    return GoBoardSizeGuard
