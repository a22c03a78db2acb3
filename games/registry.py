"""The game registry: ids -> specs -> PettingZoo environments and exact models.

Ids look like ``family/name`` (``matrix/rps``, ``openspiel/kuhn_poker``, ``mpe/simple_spread``)
or a bare name (``switch_riddle``). Options can be given as keyword arguments or appended to
the id as a query string: ``games.make("openspiel/kuhn_poker?players=3")``. Option values
given as strings are converted to the type of the option's default.

Heavy libraries (pettingzoo, pyspiel, mpe2) are imported only when a game is built, so that
listing games and ``marl --help`` stay fast.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Any, Callable, Literal

from games.errors import GameOptionError, UnknownGameError

Api = Literal["parallel", "aec"]
Kind = Literal["zero-sum", "cooperative", "general-sum"]
ExactModel = Literal["normal-form", "markov", "openspiel", "none"]


@dataclass(frozen=True)
class GameSpec:
    """What a registered game is: players, move structure, payoff structure and exact model."""

    id: str
    description: str
    api: Api
    kind: Kind
    exact_model: ExactModel
    options: dict[str, Any] = field(default_factory=dict)
    players_fn: Callable[[dict[str, Any]], int] = lambda options: 2
    env_fn: Callable[[dict[str, Any]], Any] | None = None
    model_fn: Callable[[dict[str, Any]], Any] | None = None
    open_options: bool = False  # options are validated by the backend (OpenSpiel parameters)

    @property
    def simultaneous(self) -> bool:
        """True when all players move at once (a ParallelEnv), False for turn-based games."""
        return self.api == "parallel"

    def players(self, **options: Any) -> int:
        """Number of players under the given options."""
        return self.players_fn(self.resolve_options(options))

    def resolve_options(self, options: dict[str, Any]) -> dict[str, Any]:
        """Defaults overlaid with `options`, converted to the defaults' types; unknown keys rejected."""
        resolved = dict(self.options)
        for key, value in options.items():
            if key not in self.options and not self.open_options:
                valid = ", ".join(sorted(self.options)) or "none"
                raise GameOptionError(f"game {self.id!r} has no option {key!r} (valid options: {valid})")
            resolved[key] = _convert(self.id, key, value, self.options.get(key))
        return resolved

    def to_dict(self, **options: Any) -> dict[str, Any]:
        """JSON-ready description (used by `marl games info --json`)."""
        resolved = self.resolve_options(options)
        return {
            "id": self.id,
            "description": self.description,
            "players": self.players_fn(resolved),
            "moves": "simultaneous" if self.simultaneous else "turn-based",
            "api": self.api,
            "kind": self.kind,
            "exact_model": self.exact_model,
            "options": resolved,
        }


def _convert(game_id: str, key: str, value: Any, default: Any) -> Any:
    if not isinstance(value, str) or default is None or isinstance(default, str):
        if isinstance(value, str) and default is None:
            return _guess(value)
        if default is not None and not isinstance(value, type(default)) and not (
            isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool)
        ):
            raise GameOptionError(
                f"option {key!r} of game {game_id!r} must be {type(default).__name__}, got {value!r}"
            )
        return value
    try:
        if isinstance(default, bool):
            lowered = value.strip().lower()
            if lowered in ("1", "true", "yes", "on"):
                return True
            if lowered in ("0", "false", "no", "off"):
                return False
            raise ValueError(value)
        return type(default)(value)
    except ValueError:
        raise GameOptionError(
            f"option {key!r} of game {game_id!r} must be {type(default).__name__}, got {value!r}"
        ) from None


def _guess(value: str) -> Any:
    lowered = value.strip().lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    for cast in (int, float):
        try:
            return cast(value)
        except ValueError:
            pass
    return value


_SPECS: dict[str, GameSpec] = {}


def register(spec: GameSpec) -> GameSpec:
    """Add a spec to the registry (ids are unique)."""
    if spec.id in _SPECS:
        raise ValueError(f"game id {spec.id!r} registered twice")
    _SPECS[spec.id] = spec
    return spec


def parse_id(game_id: str) -> tuple[str, dict[str, str]]:
    """Split ``name?key=value&key=value`` into the bare id and its options."""
    if "?" not in game_id:
        return game_id, {}
    bare, query = game_id.split("?", 1)
    options: dict[str, str] = {}
    for part in filter(None, query.split("&")):
        if "=" not in part:
            raise GameOptionError(f"option {part!r} in {game_id!r} is not of the form key=value")
        key, value = part.split("=", 1)
        options[key.strip()] = value.strip()
    return bare, options


def spec(game_id: str) -> GameSpec:
    """The spec of a registered game; unknown ids raise `UnknownGameError` with suggestions."""
    _ensure_loaded()
    bare, _ = parse_id(game_id)
    if bare in _SPECS:
        return _SPECS[bare]
    names = list(_SPECS)
    close = difflib.get_close_matches(bare, names, n=3, cutoff=0.5)
    if not close:
        # Match on the name without its family: "rps" suggests matrix/rps and classic/rps.
        short: dict[str, list[str]] = {}
        for name in names:
            short.setdefault(name.split("/")[-1], []).append(name)
        for match in difflib.get_close_matches(bare.split("/")[-1], list(short), n=3, cutoff=0.5):
            close.extend(short[match])
    hint = f"; did you mean {', '.join(close)}?" if close else "; see `marl games list`"
    raise UnknownGameError(f"unknown game {bare!r}{hint}")


def list_games() -> list[GameSpec]:
    """Every registered spec, sorted by id."""
    _ensure_loaded()
    return [_SPECS[k] for k in sorted(_SPECS)]


def _split(game_id: str, options: dict[str, Any]) -> tuple[GameSpec, dict[str, Any]]:
    bare, query = parse_id(game_id)
    game_spec = spec(bare)
    merged: dict[str, Any] = dict(query)
    merged.update(options)
    return game_spec, game_spec.resolve_options(merged)


def make(game_id: str, **options: Any) -> Any:
    """A fresh PettingZoo environment (ParallelEnv or AECEnv, as `spec(id).api` says)."""
    game_spec, resolved = _split(game_id, options)
    assert game_spec.env_fn is not None
    return game_spec.env_fn(resolved)


def model(game_id: str, **options: Any) -> Any:
    """The exact model behind a game: a NormalFormGame, a MarkovGame or a pyspiel.Game."""
    game_spec, resolved = _split(game_id, options)
    if game_spec.model_fn is None:
        raise UnknownGameError(f"game {game_spec.id!r} has no exact model")
    return game_spec.model_fn(resolved)


_LOADED = False


def _ensure_loaded() -> None:
    global _LOADED
    if not _LOADED:
        _LOADED = True
        from games import catalog  # noqa: F401  (registers the built-in games)
