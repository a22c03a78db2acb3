"""marl.ownership: the owner record and lock of a run directory, refusals, take-overs, and the status they give."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from games.errors import GameError
from marl.ownership import (LOCK_FILE, OWNER_FILE, STALE_SECONDS, DirectoryInUseError, Owner, claim, owner_alive,
                            read_owner, run_status)


def _write_record(directory: Path, pid: int, host: str | None = None, heartbeat: float | None = None) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    now = time.time()
    record = {"pid": pid, "host": host or socket.gethostname(), "started": now, "heartbeat": heartbeat or now}
    (directory / OWNER_FILE).write_text(json.dumps(record), encoding="utf-8")


def _dead_pid() -> int:
    """The pid of a process that has exited and been reaped."""
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def test_a_claim_writes_the_record_and_removes_it_with_the_lock_when_released(tmp_path: Path) -> None:
    held = claim(tmp_path / "run")
    owner = read_owner(tmp_path / "run")
    assert owner == held.owner and owner.pid == os.getpid() and owner.host == socket.gethostname()
    assert (tmp_path / "run" / LOCK_FILE).exists()
    assert run_status(tmp_path / "run", finished=False) == ("running", owner)
    before = owner.heartbeat
    time.sleep(0.01)
    held.beat(force=True)
    assert read_owner(tmp_path / "run").heartbeat > before
    held.release()
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == []
    assert run_status(tmp_path / "run", finished=False) == ("stopped", None)
    assert run_status(tmp_path / "run", finished=True) == ("finished", None)


def test_a_directory_whose_owner_is_a_live_other_process_is_refused(tmp_path: Path) -> None:
    sleeper = subprocess.Popen(["sleep", "30"])
    try:
        _write_record(tmp_path / "run", sleeper.pid)
        with pytest.raises(DirectoryInUseError, match=rf"process {sleeper.pid} on .* is running it") as caught:
            claim(tmp_path / "run")
        assert isinstance(caught.value, GameError) and "\n" not in str(caught.value)
        assert read_owner(tmp_path / "run").pid == sleeper.pid  # the live owner's record is left alone
        assert run_status(tmp_path / "run", finished=False)[0] == "running"
    finally:
        sleeper.kill()
        sleeper.wait()


def test_a_lock_held_by_another_process_is_refused_even_without_its_record(tmp_path: Path) -> None:
    directory = tmp_path / "run"
    directory.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import fcntl, os, sys, time\n"
         f"fd = os.open({str(directory / LOCK_FILE)!r}, os.O_RDWR | os.O_CREAT)\n"
         "fcntl.flock(fd, fcntl.LOCK_EX)\nprint('locked', flush=True)\ntime.sleep(30)\n"],
        stdout=subprocess.PIPE, text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(DirectoryInUseError, match="another process is running it"):
            claim(directory)
    finally:
        holder.kill()
        holder.wait()
        holder.stdout.close()
    # The kernel dropped the dead holder's lock: the directory can be claimed now.
    claim(directory).release()


def test_the_record_of_a_dead_process_is_taken_over(tmp_path: Path) -> None:
    dead = _dead_pid()
    _write_record(tmp_path / "run", dead)
    assert run_status(tmp_path / "run", finished=False)[0] == "interrupted"
    held = claim(tmp_path / "run")
    assert held.previous is not None and held.previous.pid == dead
    assert read_owner(tmp_path / "run").pid == os.getpid()
    held.release()


def test_another_hosts_owner_is_judged_by_its_heartbeat() -> None:
    now = time.time()
    fresh = Owner(pid=1, host="elsewhere.invalid", started=now - 100, heartbeat=now - 10)
    stale = Owner(pid=1, host="elsewhere.invalid", started=now - 10_000, heartbeat=now - STALE_SECONDS - 1)
    assert owner_alive(fresh, now) and not owner_alive(stale, now)


def test_claims_are_reentrant_in_one_process_and_released_with_their_holder(tmp_path: Path) -> None:
    first = claim(tmp_path / "run")
    second = claim(tmp_path / "run")
    second.release()
    assert read_owner(tmp_path / "run") is not None  # the first claim still holds
    del first  # collected: its hold ends
    assert read_owner(tmp_path / "run") is None and not (tmp_path / "run" / LOCK_FILE).exists()


@pytest.mark.parametrize("text", ["", "[]", '{"pid": "1", "host": "h", "started": 0, "heartbeat": 0}',
                                  '{"pid": true, "host": "h", "started": 0, "heartbeat": 0}', "x" * 5000])
def test_a_record_that_is_not_one_is_ignored(tmp_path: Path, text: str) -> None:
    (tmp_path / OWNER_FILE).write_text(text, encoding="utf-8")
    assert read_owner(tmp_path) is None
