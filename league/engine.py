"""The one league interface: what every kind of league offers the CLI and the user.

Two kinds implement it: ``psro`` (`league.loop.League`: PSRO and fictitious play over exact or
learned best responses) and ``selfplay`` (`league.selfplay.SelfPlayLeague`: RL learners with
matchmaking roles). A league directory records its kind and format version in ``league.json``
(`write_manifest` / `read_manifest`), so the CLI dispatches on what the directory declares; a
config file declares its kind with a top-level ``kind:`` key, or by its one root section
(``league:`` is ``psro``, ``selfplay:`` is ``selfplay``).
"""

from __future__ import annotations

import importlib
import json
import os
from pathlib import Path
from typing import Any, Callable, Mapping, Protocol, runtime_checkable

from league.errors import LeagueConfigError, LeagueStateError

MANIFEST_FILE = "league.json"

# kind -> "module:Class" of its engine; imported on use so that the CLI loads only the one it runs.
KINDS: dict[str, str] = {
    "psro": "league.loop:League",
    "selfplay": "league.selfplay:SelfPlayLeague",
}
# The root section of a config file of each kind.
ROOT_SECTIONS: dict[str, str] = {"psro": "league", "selfplay": "selfplay"}

Callback = Callable[[Any, dict[str, Any]], None]


@runtime_checkable
class LeagueEngine(Protocol):
    """A resumable league: create it from a config, step it, save after every step, load it back."""

    kind: str  # a key of KINDS
    format_version: int  # of what `save` writes; `load` refuses other versions in one line

    @classmethod
    def create(cls, config: Any, out: str | os.PathLike[str], executor: Any = None) -> "LeagueEngine":
        """A new league writing to `out` (refused if `out` already holds a league)."""

    @classmethod
    def load(cls, out: str | os.PathLike[str], executor: Any = None, generations: int | None = None) -> "LeagueEngine":
        """The league saved in `out`; `generations` raises its budget (to continue a finished run)."""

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


def engine_class(kind: str) -> type:
    """The engine class of `kind` (LeagueConfigError naming the kinds for an unknown one)."""
    if kind not in KINDS:
        raise LeagueConfigError(f"kind: unknown league kind {kind!r} (choose from {', '.join(KINDS)})")
    module, name = KINDS[kind].split(":")
    return getattr(importlib.import_module(module), name)


def config_kind(data: Any, source: str = "the config") -> str:
    """The kind a league config file's data declares: its ``kind:`` key, else its one root section."""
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


def write_manifest(out: str | os.PathLike[str], kind: str, format_version: int) -> None:
    """Write ``league.json`` (kind and format version) atomically into the league directory `out`."""
    path = Path(out) / MANIFEST_FILE
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps({"kind": kind, "format_version": format_version}) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def read_manifest(out: str | os.PathLike[str]) -> dict[str, Any]:
    """``{"kind", "format_version"}`` of the league directory `out` (LeagueStateError if it declares none)."""
    path = Path(out) / MANIFEST_FILE
    if not Path(out).is_dir():
        raise LeagueStateError(f"{out}: no such league directory")
    if not path.exists():
        raise LeagueStateError(f"{out}: not a league directory of this version of marl (no {MANIFEST_FILE})")
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise LeagueStateError(f"{path}: unreadable league manifest ({error})") from None
    if not isinstance(manifest, dict) or manifest.get("kind") not in KINDS or not isinstance(manifest.get("format_version"), int):
        raise LeagueStateError(f"{path}: not a league manifest (expected kind in {sorted(KINDS)} and an integer format_version)")
    return manifest


def open_league(out: str | os.PathLike[str], executor: Any = None, generations: int | None = None) -> Any:
    """The league saved in directory `out`, loaded by the engine its manifest names."""
    manifest = read_manifest(out)
    return engine_class(manifest["kind"]).load(out, executor=executor, generations=generations)
