"""Printing results and progress: a readable table by default, one JSON document with `--json`, progress lines off a terminal."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Callable, Sequence

from games.io import json_safe
from marl.cli.args import non_negative_float

# Seconds of wall time between two progress lines (`ProgressLines`) unless --log-every says otherwise.
DEFAULT_PROGRESS_SECONDS = 10.0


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


def add_progress_arguments(parser: Any, what: str) -> None:
    """``--quiet`` and ``--log-every SECONDS``: the progress bar and the progress lines off a terminal."""
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no progress lines")
    parser.add_argument("--log-every", dest="progress_every", type=non_negative_float, default=DEFAULT_PROGRESS_SECONDS,
                        metavar="SECONDS",
                        help=f"when the output is not a terminal, print a progress line ({what}) every SECONDS of "
                             f"wall time and at the end (default {DEFAULT_PROGRESS_SECONDS:g}; 0: after every step)")


def duration(seconds: float) -> str:
    """``42 s``, ``3m 05s``, ``2h 07m``."""
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.0f} s"
    minutes, rest = divmod(int(round(seconds)), 60)
    if minutes < 60:
        return f"{minutes}m {rest:02d}s"
    return f"{minutes // 60}h {minutes % 60:02d}m"


def _rate(value: float) -> str:
    return f"{value:.0f}" if value >= 100 else f"{value:.3g}"


class ProgressLines:
    """Progress as plain lines, one every `every` seconds of wall time and one at the end, on a stream that is not a terminal.

    A line reads ``train: env step 12000/200000 (6.0%), 1043 steps/s, eval return -13, ETA 3m 00s``:
    what is done of the total, the rate over this session, the caller's detail and the time
    left at that rate. On a terminal (where the progress bar draws) or when not `enabled` it
    prints nothing. `clock` is the wall clock (tests pass a fake one); nothing here draws
    random numbers, so a run logs without changing its results.
    """

    def __init__(self, stream: Any, name: str, label: str, rate_unit: str, total: int, done: int,
                 every: float = DEFAULT_PROGRESS_SECONDS, *, enabled: bool = True,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """Lines about `name` (``train``) counting `label`s (``env step``) up to `total`, from `done` now."""
        isatty = getattr(stream, "isatty", None)
        self.active = enabled and not (callable(isatty) and isatty())
        self.stream = stream
        self.name, self.label, self.rate_unit = name, label, rate_unit
        self.total, self.every, self.clock = total, every, clock
        self.start = self.last = clock()
        self.first = done
        self.written: tuple[int, str] | None = None  # the count and detail of the last line

    def update(self, done: int, detail: str = "") -> None:
        """Print a line when `every` seconds have passed since the last one (every call when `every` is 0)."""
        if not self.active:
            return
        now = self.clock()
        if self.every > 0 and now - self.last < self.every:
            return
        self._write(done, detail, now, final=False)

    def finish(self, done: int, detail: str = "") -> None:
        """The last line (unless the last update printed this count and detail already)."""
        if self.active and self.written != (done, detail):
            self._write(done, detail, self.clock(), final=True)

    def _write(self, done: int, detail: str, now: float, final: bool) -> None:
        elapsed = now - self.start
        share = f" ({100.0 * done / self.total:.1f}%)" if self.total > 0 else ""
        parts = [f"{self.name}: {self.label} {done}/{self.total}{share}"]
        rate = (done - self.first) / elapsed if elapsed > 0 else None
        if rate is not None:
            parts.append(f"{_rate(rate)} {self.rate_unit}")
        if detail:
            parts.append(detail)
        if final or done >= self.total:
            parts.append(f"done in {duration(elapsed)}")
        elif rate:
            parts.append(f"ETA {duration((self.total - done) / rate)}")
        self.stream.write(", ".join(parts) + "\n")
        self.stream.flush()
        self.last = now
        self.written = (done, detail)
