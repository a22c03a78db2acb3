"""The manifest of a league directory: ``league.json`` says which kind of league it holds, in which format version.

The CLI dispatches on it (`league.engine.open_league`), and each engine refuses a directory of
another kind or an unknown version in one line. Directories written before manifests existed
are recognised by their state file (`LEGACY_STATES`) as format version 1 of their kind.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from games.io import atomic_write_text, read_json
from league.errors import LeagueStateError

MANIFEST_FILE = "league.json"
# kind -> the state file its directories held before league.json existed
LEGACY_STATES: dict[str, str] = {"psro": "state.json", "selfplay": "league.pt"}


def write_manifest(out: str | os.PathLike[str], kind: str, format_version: int) -> None:
    """Write ``league.json`` (kind and format version) atomically into the league directory `out`."""
    atomic_write_text(Path(out) / MANIFEST_FILE, json.dumps({"kind": kind, "format_version": format_version}) + "\n")


def read_manifest(out: str | os.PathLike[str]) -> dict[str, Any]:
    """``{"kind", "format_version"}`` of the league directory `out` (LeagueStateError if it is none).

    A directory without ``league.json`` whose state file is one kind's `LEGACY_STATES` entry is
    that kind's format version 1.
    """
    path = Path(out) / MANIFEST_FILE
    if not Path(out).is_dir():
        raise LeagueStateError(f"{out} is not a league directory (no such directory)")
    if not path.exists():
        for name, state_file in LEGACY_STATES.items():
            if (Path(out) / state_file).is_file():
                return {"kind": name, "format_version": 1}
        files = ", ".join([MANIFEST_FILE, *LEGACY_STATES.values()])
        raise LeagueStateError(f"{out} is not a league directory (none of {files})")
    manifest = read_json(path, lambda problem: LeagueStateError(f"unreadable league manifest: {problem}"))
    if not isinstance(manifest, dict) or manifest.get("kind") not in LEGACY_STATES or not isinstance(manifest.get("format_version"), int):
        raise LeagueStateError(f"{path}: not a league manifest (expected kind in {sorted(LEGACY_STATES)} and an integer format_version)")
    return manifest
