"""Printing results: a readable table by default, one JSON document with `--json`."""

from __future__ import annotations

import json
import sys
from typing import Any, Sequence

from games.io import json_safe


def emit(document: dict[str, Any], text: str, as_json: bool) -> None:
    """Print `document` as JSON when `as_json`, else the human-readable `text`."""
    if as_json:
        sys.stdout.write(json.dumps(json_safe(document), indent=2) + "\n")
    else:
        sys.stdout.write(text.rstrip("\n") + "\n")


def table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A plain aligned text table."""

    def fmt(cell: Any) -> str:
        if isinstance(cell, float):
            return f"{cell:.6g}"
        return str(cell)

    cells = [[fmt(c) for c in row] for row in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(headers)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(headers, widths))]
    lines.append("  ".join("-" * w for w in widths))
    lines.extend("  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in cells)
    return "\n".join(lines)
