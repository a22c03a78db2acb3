"""The one league interface: what every kind of league offers the CLI and the user.

Two kinds implement it: ``psro`` (`league.loop.League`: PSRO and fictitious play over exact or
learned best responses) and ``selfplay`` (`league.selfplay.SelfPlayLeague`: RL learners with
matchmaking roles). `KINDS` declares each kind: its engine, its config loader, the root section
of its config files, the key path of its step budget and whether it runs jobs on an executor.

A league directory records its kind and format version in ``league.json`` (`league.manifest`),
so the CLI dispatches on what the directory declares (`open_league`). A config file declares its kind with a
top-level ``kind:`` key, or by its one root section (``league:`` is psro, ``selfplay:`` is selfplay).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Protocol, runtime_checkable

from league.errors import LeagueConfigError
from league.manifest import read_manifest


@dataclass(frozen=True)
class Kind:
    """What the CLI needs to know of a league kind."""

    engine: Callable[[], type]  # imports and returns the class implementing LeagueEngine
    config_loader: Callable[[], Callable[[Any], Any]]  # imports and returns: raw config data -> the validated config
    root: str  # the root section of its config files
    single_root: bool  # whether every key sits under `root` (then --set paths may leave it out)
    budget: str  # key path of its number of steps (what --generations sets)
    step: str  # what one step is called in its summaries and history ("generation", "round")
    executor: str  # key path of its executor section (where its jobs and learners run)


def _psro_engine() -> type:
    from league.loop import League

    return League


def _psro_config() -> Callable[[Any], Any]:
    from league.config import config_from_dict

    return config_from_dict


def _selfplay_engine() -> type:
    from league.selfplay import SelfPlayLeague

    return SelfPlayLeague


def _selfplay_config() -> Callable[[Any], Any]:
    from league.selfplay_config import config_from_dict

    return config_from_dict


# Each kind's engine and config loader are imported on use, so that the CLI loads only the one it runs.
KINDS: dict[str, Kind] = {
    "psro": Kind(_psro_engine, _psro_config, "league", False, "league.generations", "generation", "executor"),
    "selfplay": Kind(_selfplay_engine, _selfplay_config, "selfplay", True, "selfplay.rounds", "round", "selfplay.executor"),
}
# The root section of a config file of each kind.
ROOT_SECTIONS: dict[str, str] = {name: kind.root for name, kind in KINDS.items()}

Callback = Callable[[Any, dict[str, Any]], None]


@runtime_checkable
class LeagueEngine(Protocol):
    """A resumable league: create it from a config, step it, save after every step, load it back."""

    kind: str  # a key of KINDS
    format_version: int  # of what `save` writes; `load` refuses other versions in one line
    config: Any  # the league's validated config
    history: list[dict[str, Any]]  # one entry per step, as `step` returned them

    @classmethod
    def create(cls, config: Any, out: str | os.PathLike[str], executor: Any = None) -> "LeagueEngine":
        """A new league writing to `out` (refused if `out` already holds a league)."""

    @classmethod
    def read_config(cls, out: str | os.PathLike[str]) -> Any:
        """The config of the league saved in `out`, read and checked without building anything."""

    @classmethod
    def load(cls, out: str | os.PathLike[str], executor: Any = None, generations: int | None = None) -> "LeagueEngine":
        """The league saved in `out`, checked; `generations` raises its budget (to continue a finished run).

        Loading without `generations` writes nothing (``marl league status`` and ``report`` rely on it).
        """

    @property
    def finished(self) -> bool:
        """Whether the league has used its budget (or met its stopping target)."""

    def step(self) -> dict[str, Any]:
        """Run one generation / round, save atomically, and return its history entry."""

    def run(self, callback: Callback | None = None) -> "LeagueEngine":
        """Step until finished, calling `callback(self, entry)` after each step."""

    def summary(self) -> dict[str, Any]:
        """A JSON-safe summary: kind, progress, population sizes, the latest measurements, the directory."""

    def report(self, out: str | os.PathLike[str]) -> list[Path]:
        """Write the league's plots and ``report.md`` under `out` (via `league.report`); return the files."""


def kind_info(kind: str) -> Kind:
    """The declaration of `kind` (LeagueConfigError naming the kinds for an unknown one)."""
    if kind not in KINDS:
        raise LeagueConfigError(f"kind: unknown league kind {kind!r} (choose from {', '.join(KINDS)})")
    return KINDS[kind]


def executor_config(kind: str, config: Any) -> Any:
    """The `marl.config.ExecutorConfig` of a validated config of `kind` (its section at `Kind.executor`)."""
    info = kind_info(kind)
    path = info.executor.split(".")
    if info.single_root:  # the validated config is the root section itself
        path = path[1:]
    for name in path:
        config = getattr(config, name)
    return config


def engine_class(kind: str) -> type:
    """The engine class of `kind` (LeagueConfigError naming the kinds for an unknown one)."""
    return kind_info(kind).engine()


def config_from_data(kind: str, data: Any) -> Any:
    """The validated config of `kind` from a config file's data (the ``kind:`` key, if any, left out)."""
    if isinstance(data, Mapping) and "kind" in data:
        data = {key: value for key, value in data.items() if key != "kind"}
    return kind_info(kind).config_loader()(data)


def config_kind(data: Any, source: str = "the config") -> str:
    """The kind a league config file's data declares: its ``kind:`` key, else its one root section.

    An empty file (None) is a psro config of defaults.
    """
    if data is None:
        return "psro"
    if not isinstance(data, Mapping):
        raise LeagueConfigError(f"{source}: expected a mapping of sections, got {data!r}")
    declared = data.get("kind")
    if declared is not None:
        if declared not in KINDS:
            raise LeagueConfigError(f"kind: unknown league kind {declared!r} (choose from {', '.join(KINDS)})")
        return str(declared)
    roots = [kind for kind, section in ROOT_SECTIONS.items() if section in data]
    if len(roots) == 1:
        return roots[0]
    if roots:
        raise LeagueConfigError(f"{source}: has both a league: and a selfplay: section; give kind: psro or kind: selfplay")
    return "psro"  # every section of a PSRO config is optional


def open_league(out: str | os.PathLike[str], executor: Any = None, generations: int | None = None) -> Any:
    """The league saved in directory `out`, loaded by the engine its manifest names."""
    manifest = read_manifest(out)
    return engine_class(manifest["kind"]).load(out, executor=executor, generations=generations)
