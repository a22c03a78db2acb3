"""Files written atomically follow the user's umask, as a plain open() would (shared clusters read them)."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from games.io import atomic_write_bytes, atomic_write_text


@pytest.mark.parametrize("umask, expected", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_atomic_writes_get_the_mode_of_an_ordinary_file(tmp_path: Path, umask: int, expected: int) -> None:
    previous = os.umask(umask)
    try:
        written = atomic_write_text(tmp_path / "report.md", "# report\n")
        atomic_write_bytes(tmp_path / "sub" / "state.bin", b"\x00\x01")  # creates its directory too
        with open(tmp_path / "plain.txt", "w", encoding="utf-8") as plain:
            plain.write("x")
    finally:
        os.umask(previous)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in (written, tmp_path / "sub" / "state.bin", tmp_path / "plain.txt")}
    assert modes == {"report.md": expected, "state.bin": expected, "plain.txt": expected}
    assert written.read_text(encoding="utf-8") == "# report\n"
    assert not [p for p in tmp_path.rglob(".*.tmp")]  # no temporary file left behind


# --- bounded reads ---------------------------------------------------------------------------


class _Refused(ValueError):
    """The error type the readers below are given."""


@pytest.mark.parametrize(
    "text, message",
    [
        ("[" * 100_000, "nested more than 64 levels deep"),
        ("[" * 70 + "]" * 70, "nested more than 64 levels deep"),
        ("[" + "1" * 4301 + "]", "an integer of 4301 digits"),
        ("[" + "1" * 401 + "]", "an integer of 401 digits"),
        ("[1" + "0" * 400 + ".5]", "does not fit a float"),
        ('{"name": "\\ud800"}', "lone surrogate"),
        ('{"\\udfff": 1}', "lone surrogate"),
        ("[1, 2", r"not valid JSON \(line 1, column 6"),
    ],
)
def test_json_reader_refuses_hostile_files_in_one_line(tmp_path: Path, text: str, message: str) -> None:
    from games.io import read_json

    path = tmp_path / "hostile.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(_Refused, match=message) as info:
        read_json(path, _Refused, "results file")
    assert str(info.value).startswith(f"results file {path}: ")
    assert "\n" not in str(info.value)


def test_json_reader_keeps_ordinary_values(tmp_path: Path) -> None:
    from games.io import read_json

    path = tmp_path / "ok.json"
    path.write_text('{"a": [1, 2.5, -3e2, "x\\u00e9"], "b": {"c": null}, "d": ' + "9" * 300 + "}", encoding="utf-8")
    value = read_json(path, _Refused)
    assert value["a"] == [1, 2.5, -300.0, "x\u00e9"] and value["b"] == {"c": None}
    assert value["d"] == int("9" * 300)


def test_reader_size_limit_and_odd_paths(tmp_path: Path) -> None:
    from games.io import display_path, read_text

    path = tmp_path / "big.txt"
    path.write_text("x" * 101, encoding="utf-8")
    with pytest.raises(_Refused, match="the file is 101 bytes, more than the limit of 100"):
        read_text(path, _Refused, max_bytes=100)
    odd = tmp_path / "a\nb.json"
    with pytest.raises(_Refused) as info:
        read_text(odd, _Refused)
    assert "\n" not in str(info.value) and "no such file" in str(info.value)
    assert display_path("plain/x.json") == "plain/x.json"
    assert display_path("a\nb") == "'a\\nb'"
    with pytest.raises(_Refused, match=r"^'a\\x00b': no such file$"):
        read_text("a\0b", _Refused)
