"""Who runs a directory: the owner record of a training run or a league, and the lock that makes it exclusive.

While a process runs a directory (``marl train``, ``marl league run|resume``) the directory holds

- ``owner.json``  the owner record: ``pid``, ``host``, ``started`` and ``heartbeat`` (Unix times),
  written atomically (`games.io.atomic_write_text`) and rewritten at most every
  `HEARTBEAT_SECONDS` while the run makes progress (`Claim.beat`);
- ``.owner.lock`` an empty file the owner holds an exclusive ``fcntl.flock`` on.

Both are removed when the run ends (finished, failed or interrupted by an exception); a killed
process (SIGKILL, a lost machine) leaves the record behind, which is how `run_status` tells an
interrupted run from a stopped one.

Exclusion is ``flock``, not ``os.open(O_CREAT | O_EXCL)``: the kernel drops a flock when its
process dies, however it dies, so a dead owner's lock never has to be stolen. With an O_EXCL
lock file a newcomer must delete a dead owner's file and create its own, and two newcomers can
interleave those steps so that both believe they won; with flock only one of them gets the lock.
The record is checked as well (`owner_alive`: on this host the pid with ``os.kill(pid, 0)``; on
another host the heartbeat's age), so a record naming a live process is refused even where the
lock does not reach (a filesystem without flock), and a dead process's record is taken over.

Claims are re-entrant within one process: a directory this process already holds is not refused
(an engine created and then run, a run resumed from the object that created it); only another
process is. A claim is released explicitly (`Claim.release`) or when its holder is collected.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import time
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from games.io import atomic_write_text, parse_json
from marl.errors import MarlError

__all__ = ["Claim", "DirectoryInUseError", "HEARTBEAT_SECONDS", "LOCK_FILE", "OWNER_FILE", "Owner", "STALE_SECONDS",
           "claim", "owner_alive", "pid_alive", "read_owner", "run_owned", "run_status"]

OWNER_FILE = "owner.json"
LOCK_FILE = ".owner.lock"
HEARTBEAT_SECONDS = 30.0
# An owner on another host whose heartbeat is older than this is taken for gone. It is long
# because a heartbeat is written between steps, and one step of a league may take minutes.
STALE_SECONDS = 900.0

# flock errors that mean "this filesystem does not lock", not "someone holds the lock".
_NO_LOCKING = (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL)


class DirectoryInUseError(MarlError):
    """Another live process runs the directory."""


@dataclass(frozen=True)
class Owner:
    """The owner record of a directory: which process on which host, since when, last seen when."""

    pid: int
    host: str
    started: float
    heartbeat: float

    def describe(self) -> str:
        """``process N on HOST``."""
        return f"process {self.pid} on {self.host}"


def _host() -> str:
    return socket.gethostname()


def read_owner(directory: str | os.PathLike[str]) -> Owner | None:
    """The owner record of `directory`, or None when there is none (or it is not a record this module wrote)."""
    path = Path(directory) / OWNER_FILE
    try:
        if path.stat().st_size > 4096:
            return None
        data = parse_json(path.read_text(encoding="utf-8"), ValueError, str(path))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if not isinstance(data, dict):
        return None
    pid, host, started, heartbeat = (data.get(k) for k in ("pid", "host", "started", "heartbeat"))
    if type(pid) is not int or pid <= 0 or not isinstance(host, str):
        return None
    if not all(isinstance(t, (int, float)) and not isinstance(t, bool) for t in (started, heartbeat)):
        return None
    return Owner(pid, host, float(started), float(heartbeat))


def _process_start(pid: int) -> float | None:
    """When process `pid` started (Unix time, from /proc), or None where /proc does not say."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        boot = next(line for line in Path("/proc/stat").read_text().splitlines() if line.startswith("btime "))
        ticks = int(stat.rsplit(")", 1)[1].split()[19])  # field 22, starttime, in clock ticks since boot
        return int(boot.split()[1]) + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def pid_alive(pid: int, since: float) -> bool:
    """Whether process `pid` of this host exists and is not a newer process that reused the number."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by another user
        pass
    start = _process_start(pid)
    # A process that started after the record was written is another one with a reused pid.
    return start is None or start <= since + 2.0


def owner_alive(owner: Owner, now: float | None = None) -> bool:
    """Whether `owner` still runs: on this host its pid is checked, on another its heartbeat's age."""
    if owner.host == _host():
        return pid_alive(owner.pid, owner.started)
    now = time.time() if now is None else now
    return now - owner.heartbeat < STALE_SECONDS


def run_status(directory: str | os.PathLike[str], finished: bool) -> tuple[str, Owner | None]:
    """Where the run in `directory` stands: ``finished``, ``running``, ``interrupted`` or ``stopped``, and its owner.

    ``running``: the owner record names a live process. ``interrupted``: it names a process that is
    gone (killed without cleaning up). ``stopped``: unfinished with no record (the process ended
    on its own: Ctrl-C, an error). A finished run is ``finished`` whatever its record says.
    """
    owner = read_owner(directory)
    if owner is not None and owner_alive(owner):
        return ("finished" if finished else "running"), owner
    if finished:
        return "finished", owner
    return ("interrupted" if owner is not None else "stopped"), owner


# --- claims ------------------------------------------------------------------------------------------


class _Hold:
    """This process's hold on one directory: the locked file, the record, how many claims share it."""

    def __init__(self, directory: Path, fd: int | None, owner: Owner) -> None:
        self.directory = directory
        self.fd = fd
        self.owner = owner
        self.count = 0
        self.last_beat = time.monotonic()


_HELD: dict[str, _Hold] = {}


def _lock(directory: Path) -> int | None:
    """An fd of ``.owner.lock`` with an exclusive flock on it; None where the filesystem has no flock.

    Raises `DirectoryInUseError` when another process holds the lock. The file is unlinked when a
    hold ends, so a lock taken on a file that was unlinked meanwhile is dropped and taken again.
    """
    path = directory / LOCK_FILE
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as error:
            os.close(fd)
            if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise DirectoryInUseError(_busy_message(directory, read_owner(directory))) from None
            if error.errno in _NO_LOCKING:
                return None
            raise
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)


def _busy_message(directory: Path, owner: Owner | None) -> str:
    who = owner.describe() if owner is not None else "another process"
    return f"{directory} is in use: {who} is running it; two processes cannot run one directory at once"


def _write_record(directory: Path, owner: Owner) -> None:
    record = {"pid": owner.pid, "host": owner.host, "started": owner.started, "heartbeat": owner.heartbeat}
    atomic_write_text(directory / OWNER_FILE, json.dumps(record) + "\n")


def _release(key: str) -> None:
    hold = _HELD.get(key)
    if hold is None:
        return
    hold.count -= 1
    if hold.count > 0:
        return
    del _HELD[key]
    if read_owner(hold.directory) == hold.owner:  # never remove a record another process wrote
        try:
            os.unlink(hold.directory / OWNER_FILE)
        except OSError:
            pass
    if hold.fd is not None:
        try:  # unlinked before it is unlocked: a newcomer that opened the old file retries (`_lock`)
            os.unlink(hold.directory / LOCK_FILE)
        except OSError:
            pass
        os.close(hold.fd)


class Claim:
    """One claim on a directory this process runs; `release` (or collecting the claim) gives it up."""

    def __init__(self, key: str, previous: Owner | None) -> None:
        """A claim on the hold `key`; `previous` is the gone owner whose record it took over, if any."""
        self.key = key
        self.previous = previous
        self._finalizer = weakref.finalize(self, _release, key)

    @property
    def owner(self) -> Owner:
        """This process's owner record."""
        return _HELD[self.key].owner

    @property
    def held(self) -> bool:
        """Whether the claim has not been released."""
        return self._finalizer.alive

    def beat(self, force: bool = False) -> None:
        """Refresh the record's heartbeat when `HEARTBEAT_SECONDS` have passed since the last (or when `force`)."""
        hold = _HELD.get(self.key) if self.held else None
        if hold is None:
            return
        now = time.monotonic()
        if not force and now - hold.last_beat < HEARTBEAT_SECONDS:
            return
        hold.last_beat = now
        hold.owner = Owner(hold.owner.pid, hold.owner.host, hold.owner.started, time.time())
        try:
            _write_record(hold.directory, hold.owner)
        except OSError:  # a full disk costs the heartbeat, not the run
            pass

    def release(self) -> None:
        """Give the claim up; the last claim of this process removes the record and the lock."""
        self._finalizer()

    def __enter__(self) -> "Claim":
        """``with claim(directory):`` holds the claim through the block and releases it if the block raises."""
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, traceback: object) -> None:
        """Release on an exception (a start that failed leaves the directory unclaimed); keep the claim otherwise."""
        if kind is not None:
            self.release()


def claim(directory: str | os.PathLike[str]) -> Claim:
    """Claim `directory` (created if missing) for this process; `DirectoryInUseError` if another live process runs it."""
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise MarlError(f"{directory} exists and is not a directory")
    key = os.path.realpath(directory)
    hold = _HELD.get(key)
    if hold is not None:
        hold.count += 1
        return Claim(key, None)
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd = _lock(directory)
    except OSError as error:
        raise MarlError(f"{directory}: cannot lock the directory ({error.strerror})") from None
    try:
        previous = read_owner(directory)
        if previous is not None and previous.pid != os.getpid() and owner_alive(previous):
            raise DirectoryInUseError(_busy_message(directory, previous))
        now = time.time()
        owner = Owner(os.getpid(), _host(), now, now)
        _write_record(directory, owner)
    except BaseException:
        if fd is not None:
            os.close(fd)
        raise
    hold = _HELD[key] = _Hold(directory, fd, owner)
    hold.count = 1
    return Claim(key, previous)



def run_owned(engine: Any, callback: Callable[[Any, Any], None] | None = None, limit: int | None = None) -> None:
    """Step `engine` until it is finished (or `limit` steps), beating its claim after each step and releasing it at the end.

    `engine` has ``finished``, ``step()`` and ``claim`` (a `Claim` or None), as the league engines do;
    `callback(engine, entry)` runs after each step with the step's result.
    """
    try:
        steps = 0
        while not engine.finished and (limit is None or steps < limit):
            entry = engine.step()
            steps += 1
            if engine.claim is not None:
                engine.claim.beat()
            if callback is not None:
                callback(engine, entry)
    finally:
        if engine.claim is not None:
            engine.claim.release()
