"""The on-disk state of a league: written atomically after every generation, loaded with full checks.

A league directory holds::

    league.json            the manifest: kind "psro" and format version (`league.manifest`)
    config.yaml            the resolved config (every key, defaults included)
    state.json             populations (metadata), counters, RNG state, meta-strategy, file checksums
    members/<id>.json      one frozen policy per member, written once when the member joins
    payoffs/payoffs-NNNNNN.npz  the payoff table's arrays (numpy, loaded without pickle)
    history.jsonl          one line per step, i.e. per generation or fictitious-play block
                           (exploitability, wall time, meta-strategy, ...)

Every file is written to a temporary file in the same directory, fsync'ed and renamed over its
target (`os.replace` is atomic), so a reader sees the old file or the new one, never a mix.
Members and payoff arrays get new names when they change, and `state.json`, which names them
with their SHA-256, is replaced last: until it is, the previous state stays complete. The history
is an append-only log (rewriting it every generation would cost O(generations^2)); `state.json`
records how many of its lines belong to the state, and lines after those (a run killed between
the two writes) are dropped by the first save after a load. Loading checks every file and
checksum and the type and range of every field, and writes nothing, so a corrupt or crafted
directory raises `LeagueStateError` naming the field and is left untouched. The first write after
a load removes the temporary files a killed write left (`LeagueDirectory.remove_stale_temporaries`).

Member files hold a policy record's JSON (`league.population.policy_to_json`); member metadata
of states written before ``parent`` was dropped still carries ``"parent": null``, which loading ignores.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from games.io import atomic_write_bytes, atomic_write_text, load_npz_bytes, parse_json
from league.errors import LeagueError, LeagueStateError
from league.manifest import MANIFEST_FILE
from league.payoffs import PayoffTable
from league.population import Member, Population, policy_to_json, require_fields
from marl.ownership import LOCK_FILE, OWNER_FILE

STATE_FORMAT = "marl.league_state/1"
MEMBER_FORMAT = "marl.league_member/1"
STATE_FILE = "state.json"
CONFIG_FILE = "config.yaml"
HISTORY_FILE = "history.jsonl"
MEMBERS_DIR = "members"
PAYOFFS_DIR = "payoffs"
STATUSES = ("running", "finished")


# --- serialisation helpers ------------------------------------------------------------------------


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _dumps(document: Any) -> str:
    # allow_nan=False: a NaN in the state is a bug to surface, not a non-JSON token to write.
    return json.dumps(document, allow_nan=False, separators=(",", ":"))


def _int_at_least(value: Any, minimum: int, where: str, name: str) -> int:
    """`value` if it is an int >= `minimum` (not a bool); LeagueStateError naming `name` otherwise."""
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise LeagueStateError(f"{where}: {name}: expected an int >= {minimum}, got {value!r:.80}")
    return value


def _finite_number(value: Any, where: str, name: str, minimum: float | None = None) -> float:
    """`value` as a float if it is a finite JSON number (>= `minimum` when given); LeagueStateError otherwise."""
    bound = "" if minimum is None else f" >= {minimum:g}"
    if (not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value)
            or (minimum is not None and value < minimum)):
        raise LeagueStateError(f"{where}: {name}: expected a finite number{bound}, got {value!r:.80}")
    return float(value)


def _distribution(value: Any, size: int, where: str, name: str) -> None:
    """LeagueStateError naming `name` unless `value` is a list of `size` non-negative numbers summing to 1."""
    if (
        not isinstance(value, list)
        or len(value) != size
        or not all(isinstance(w, (int, float)) and not isinstance(w, bool) and math.isfinite(w) and w >= -1e-9
                   for w in value)
        or abs(math.fsum(value) - 1.0) > 1e-6
    ):
        raise LeagueStateError(f"{where}: {name}: expected a probability distribution over {size} members, "
                               f"got {value!r:.80}")


# Counters that count jobs; every other counter (elapsed_seconds) is a non-negative number.
_INTEGER_COUNTERS = ("oracle_jobs", "payoff_jobs")
# History entry fields the status and report read, and their types (beside "generation").
_HISTORY_NUMBERS = ("exploitability", "nash_conv", "wall_time")


def _check_history_entry(entry: dict[str, Any], where: str) -> None:
    """LeagueStateError naming the field unless the entry's fields that status and report read have their types."""
    for key in _HISTORY_NUMBERS:
        value = entry.get(key)
        if not isinstance(value, (int, float)) or isinstance(value, bool) or math.isnan(value):
            raise LeagueStateError(f"{where}: {key}: expected a number, got {value!r:.80}")
    sizes = entry.get("population_sizes")
    if not isinstance(sizes, list) or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in sizes):
        raise LeagueStateError(f"{where}: population_sizes: expected a list of ints >= 0, got {sizes!r:.80}")
    meta = entry.get("meta_strategy")
    if not isinstance(meta, list) or len(meta) != len(sizes) or not all(
        isinstance(m, list) and len(m) == n for m, n in zip(meta, sizes)
    ):
        raise LeagueStateError(f"{where}: meta_strategy: expected one list per population of its size, got {meta!r:.80}")
    for index, (weights, size) in enumerate(zip(meta, sizes)):
        _distribution(weights, size, where, f"meta_strategy[{index}]")


def _check_document(document: dict[str, Any], where: str) -> None:
    """LeagueStateError naming the field unless every field of a state.json document has its type and range."""
    require_fields(document, {"generation": int, "status": str, "stop_reason": (type(None), str),
                              "seat_population": list, "populations": list, "payoffs": dict, "meta_strategy": list,
                              "rng_state": dict, "counters": dict, "history_length": int, "history_sha256": str},
                   where)
    _int_at_least(document["generation"], 0, where, "generation")
    _int_at_least(document["history_length"], 0, where, "history_length")
    if document["status"] not in STATUSES:
        raise LeagueStateError(f"{where}: status: expected one of {', '.join(STATUSES)}, got {document['status']!r:.80}")
    for position, data in enumerate(document["populations"]):
        at = f"{where}: populations[{position}]"
        if not isinstance(data, dict):
            raise LeagueStateError(f"{at}: expected an object, got {data!r:.80}")
        require_fields(data, {"index": int, "seats": list, "members": list, "files": dict}, at)
        if data["index"] != position:
            raise LeagueStateError(f"{at}: index: expected {position}, got {data['index']}")
        seats = data["seats"]
        if not seats or not all(isinstance(seat, int) and not isinstance(seat, bool) and seat >= 0 for seat in seats):
            raise LeagueStateError(f"{at}: seats: expected a non-empty list of ints >= 0, got {seats!r:.80}")
        for member_id, entry in data["files"].items():
            if not isinstance(entry, dict):
                raise LeagueStateError(f"{at}.files[{member_id!r}]: expected an object, got {entry!r:.80}")
            require_fields(entry, {"file": str, "sha256": str}, f"{at}.files[{member_id!r}]")
    payoffs = document["payoffs"]
    require_fields(payoffs, {"version": int, "file": str, "sha256": str}, f"{where}: payoffs")
    _int_at_least(payoffs["version"], 0, where, "payoffs.version")
    for key, value in document["counters"].items():
        if key in _INTEGER_COUNTERS:
            _int_at_least(value, 0, where, f"counters.{key}")
        else:
            _finite_number(value, where, f"counters.{key}", minimum=0.0)


# Temporary files `games.io.atomic_write_bytes` leaves when a process dies mid-write: ".<name>.<random>.tmp".
_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]+\.tmp$")


def _is_own_temporary(entry: Path) -> bool:
    """True for a temporary file of state.json, config.yaml or league.json that a killed write left."""
    match = _TEMPORARY.match(entry.name)
    return match is not None and match["name"] in (STATE_FILE, CONFIG_FILE, MANIFEST_FILE) and entry.is_file()


# --- the state ------------------------------------------------------------------------------------


@dataclass
class LeagueState:
    """Everything a league needs to continue: populations, payoffs, meta-strategy, RNG, counters, history."""

    generation: int
    seat_population: list[int]
    populations: list[Population]
    payoffs: PayoffTable
    meta_strategy: list[list[float]]
    rng_state: dict[str, Any]
    history: list[dict[str, Any]]
    counters: dict[str, Any] = field(default_factory=dict)
    status: str = "running"
    stop_reason: str | None = None
    payoffs_version: int = 0


class LeagueDirectory:
    """A league's output directory: creates it, saves states into it, loads and checks them."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._member_files: dict[str, tuple[str, str]] = {}  # member id -> (file name, sha256)
        self._payoff_file: tuple[int, str, str] | None = None  # (version, file name, sha256)
        self._history_lines = 0
        # Running SHA-256 of the recorded history lines, so that an edited line is caught on load.
        self._history_hash = hashlib.sha256()
        # After a load: cut history lines past the state before the next append.
        self._trim_history = False
        # Whether stale temporary files have been removed (done before the first write).
        self._cleaned = False

    @property
    def state_file(self) -> Path:
        """Path of state.json."""
        return self.path / STATE_FILE

    @property
    def config_file(self) -> Path:
        """Path of config.yaml."""
        return self.path / CONFIG_FILE

    def is_league(self) -> bool:
        """True when the directory holds a league state file."""
        return self.state_file.is_file()

    def has_manifest(self) -> bool:
        """True when the directory holds its league.json."""
        return (self.path / MANIFEST_FILE).is_file()

    # --- creating ---------------------------------------------------------------------------

    def create(self, config_yaml: str) -> None:
        """Claim a new or empty directory for a league and write its resolved config."""
        if self.path.exists():
            if not self.path.is_dir():
                raise LeagueStateError(f"{self.path} exists and is not a directory")
            if self.is_league():
                raise LeagueStateError(
                    f"{self.path} already holds a league; continue it with `marl league resume {self.path}`"
                )
            # A start that died before its first state left only config.yaml (and the manifest): that may be reclaimed.
            # So may the temporary files of those writes, which the first save removes.
            if any(entry.name not in (CONFIG_FILE, MANIFEST_FILE, OWNER_FILE, LOCK_FILE) and not _is_own_temporary(entry)
                   for entry in self.path.iterdir()):
                raise LeagueStateError(f"{self.path} is not empty; a new league needs a new or empty directory")
        self.path.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.config_file, config_yaml)

    def write_config(self, config_yaml: str) -> None:
        """Replace the resolved config (when a resume extends the number of generations)."""
        self._clean_once()
        atomic_write_text(self.config_file, config_yaml)

    def _clean_once(self) -> None:
        """`remove_stale_temporaries` before this object's first write into an existing league."""
        if not self._cleaned:
            self._cleaned = True
            self.remove_stale_temporaries()

    def read_config_text(self) -> str:
        """The text of config.yaml (LeagueStateError if absent or unreadable)."""
        try:
            return self.config_file.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise LeagueStateError(f"{self.path} is not a league directory (no {CONFIG_FILE})") from None
        except (OSError, UnicodeDecodeError) as error:
            raise LeagueStateError(f"cannot read {self.config_file}: {error}") from None

    # --- saving -------------------------------------------------------------------------------

    def remove_stale_temporaries(self) -> list[Path]:
        """Delete the temporary files a killed write left (``.state.json.<random>.tmp`` and the like); return them.

        Only temporaries of the files this class and the manifest write are touched: those of
        state.json, config.yaml and league.json, and of member and payoff files. Call it only
        while this process owns the directory, since another writer's temporary looks the same.
        """
        removed = []
        places = ((self.path, (STATE_FILE, CONFIG_FILE, MANIFEST_FILE)), (self.path / MEMBERS_DIR, None),
                  (self.path / PAYOFFS_DIR, None))
        for folder, names in places:
            try:
                entries = list(folder.iterdir())
            except (FileNotFoundError, NotADirectoryError):
                continue
            for entry in entries:
                match = _TEMPORARY.match(entry.name)
                if match is None or (names is not None and match["name"] not in names) or not entry.is_file():
                    continue
                try:
                    entry.unlink()
                except FileNotFoundError:
                    continue
                removed.append(entry)
        return removed

    def save(self, state: LeagueState) -> None:
        """Write the state: new member files, new payoff arrays, new history lines, then state.json.

        The first save of this object (or `write_config` before it) first removes the temporary
        files a killed writer left.
        """
        self._clean_once()
        members_dir = self.path / MEMBERS_DIR
        for population in state.populations:
            for member in population:
                if member.id in self._member_files:
                    continue
                document = {"format": MEMBER_FORMAT, "id": member.id, "population": member.population,
                            "policy": policy_to_json(member.policy)}
                data = _dumps(document).encode("utf-8")
                name = f"{member.id}.json"
                atomic_write_bytes(members_dir / name, data)
                self._member_files[member.id] = (name, _sha256(data))

        if self._payoff_file is None or self._payoff_file[0] != state.payoffs_version:
            buffer = io.BytesIO()
            np.savez(buffer, **state.payoffs.to_arrays())
            data = buffer.getvalue()
            name = f"payoffs-{state.payoffs_version:06d}.npz"
            atomic_write_bytes(self.path / PAYOFFS_DIR / name, data)
            previous = self._payoff_file
            self._payoff_file = (state.payoffs_version, name, _sha256(data))
        else:
            previous = None

        if self._trim_history:
            self.drop_unrecorded_history()
            self._trim_history = False
        if len(state.history) > self._history_lines:
            lines = "".join(_dumps(entry) + "\n" for entry in state.history[self._history_lines :])
            with open(self.path / HISTORY_FILE, "a", encoding="utf-8") as stream:
                stream.write(lines)
                stream.flush()
                os.fsync(stream.fileno())
            self._history_hash.update(lines.encode("utf-8"))
            self._history_lines = len(state.history)

        assert self._payoff_file is not None
        document = {
            "format": STATE_FORMAT,
            "generation": state.generation,
            "status": state.status,
            "stop_reason": state.stop_reason,
            "seat_population": list(state.seat_population),
            "populations": [
                {
                    **population.metadata(),
                    "files": {m.id: {"file": self._member_files[m.id][0], "sha256": self._member_files[m.id][1]}
                              for m in population},
                }
                for population in state.populations
            ],
            "payoffs": {"version": state.payoffs_version, "file": self._payoff_file[1], "sha256": self._payoff_file[2]},
            "meta_strategy": state.meta_strategy,
            "rng_state": state.rng_state,
            "counters": state.counters,
            "history_length": len(state.history),
            "history_sha256": self._history_hash.hexdigest(),
        }
        atomic_write_text(self.state_file, _dumps(document))
        # Only now is the previous payoff file unreferenced.
        if previous is not None and previous[1] != self._payoff_file[1]:
            try:
                (self.path / PAYOFFS_DIR / previous[1]).unlink()
            except FileNotFoundError:
                pass

    # --- loading ------------------------------------------------------------------------------

    def load(self) -> LeagueState:
        """Read and check the whole state (members, payoffs, history); writes nothing."""
        if not self.path.exists():
            raise LeagueStateError(f"{self.path} does not exist")
        if not self.path.is_dir():
            raise LeagueStateError(f"{self.path} is not a directory")
        if not self.is_league():
            raise LeagueStateError(f"{self.path} is not a league directory (no {STATE_FILE})")
        where = str(self.state_file)
        try:
            text = self.state_file.read_bytes().decode("utf-8")
        except (OSError, UnicodeDecodeError) as error:
            raise LeagueStateError(f"cannot read league state {where}: {error}") from None
        document = parse_json(text, lambda problem: LeagueStateError(f"league state {where} is truncated or corrupt ({problem})"), "its JSON")
        if not isinstance(document, dict) or document.get("format") != STATE_FORMAT:
            found = document.get("format") if isinstance(document, dict) else type(document).__name__
            raise LeagueStateError(f"{where} is not a {STATE_FORMAT} file (format: {found!r})")
        _check_document(document, where)

        member_files: dict[str, tuple[str, str]] = {}
        populations = []
        for position, data in enumerate(document["populations"]):
            at = f"{where}: populations[{position}]"
            population = Population(position, tuple(data["seats"]))
            for number, meta in enumerate(data["members"]):
                member_at = f"{at}.members[{number}]"
                if not isinstance(meta, dict) or not isinstance(meta.get("id"), str):
                    raise LeagueStateError(f"{member_at}: id: expected str, got "
                                           f"{(meta.get('id') if isinstance(meta, dict) else meta)!r:.80}")
                member_id = meta["id"]
                entry = data["files"].get(member_id)
                if entry is None:
                    raise LeagueStateError(f"{at}.files: no policy file recorded for member {member_id!r}")
                policy = self._read_member(entry["file"], entry["sha256"], member_id, position)
                member = Member.from_metadata(meta, policy, member_at)
                try:
                    population.add(member)
                except LeagueError as error:
                    raise LeagueStateError(f"{member_at}: {error}") from None
                member_files[member_id] = (entry["file"], entry["sha256"])
            populations.append(population)

        seat_population = document["seat_population"]
        if not seat_population or any(
            not isinstance(p, int) or isinstance(p, bool) or not 0 <= p < len(populations) for p in seat_population
        ):
            raise LeagueStateError(f"{where}: seat_population: expected a list of population indices "
                                   f"(0 to {len(populations) - 1}), got {seat_population!r:.80}")

        payoff_entry = document["payoffs"]
        payoffs = self._read_payoffs(payoff_entry["file"], payoff_entry["sha256"])
        sizes = tuple(len(populations[p]) for p in seat_population)
        if payoffs.sizes != sizes:
            raise LeagueStateError(
                f"{where}: the payoff table has sizes {payoffs.sizes} but the populations have {sizes}"
            )

        history, history_hash = self._read_history(document["history_length"])
        if history_hash.hexdigest() != document["history_sha256"]:
            raise LeagueStateError(f"history file {self.path / HISTORY_FILE} does not match the state (checksum mismatch)")
        if history and history[-1]["generation"] != document["generation"]:
            raise LeagueStateError(
                f"{where}: generation {document['generation']} but the history ends at generation {history[-1]['generation']}"
            )
        try:
            generator = np.random.default_rng()
            generator.bit_generator.state = document["rng_state"]
        except (TypeError, ValueError, KeyError, OverflowError) as error:
            raise LeagueStateError(f"{where}: rng_state: not a PCG64 state ({str(error).splitlines()[0] if str(error) else type(error).__name__})") from None

        meta = document["meta_strategy"]
        if len(meta) != len(populations):
            raise LeagueStateError(f"{where}: meta_strategy: expected {len(populations)} distributions (one per "
                                   f"population), got {len(meta)}")
        for index, weights in enumerate(meta):
            _distribution(weights, len(populations[index]), where, f"meta_strategy[{index}]")

        self._member_files = member_files
        self._payoff_file = (payoff_entry["version"], payoff_entry["file"], payoff_entry["sha256"])
        self._history_lines = len(history)
        self._history_hash = history_hash
        self._trim_history = True
        return LeagueState(
            generation=document["generation"],
            seat_population=list(seat_population),
            populations=populations,
            payoffs=payoffs,
            meta_strategy=meta,
            rng_state=document["rng_state"],
            history=history,
            counters=document["counters"],
            status=document["status"],
            stop_reason=document["stop_reason"],
            payoffs_version=payoff_entry["version"],
        )

    def _read_checked(self, relative: Path, sha256: Any, what: str) -> bytes:
        path = self.path / relative
        if relative.is_absolute() or ".." in relative.parts:
            raise LeagueStateError(f"{self.state_file}: {what} file name {str(relative)!r} leaves the league directory")
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise LeagueStateError(f"{what} file {path} is missing") from None
        except (OSError, ValueError) as error:
            raise LeagueStateError(f"cannot read {what} file {path}: {error}") from None
        if not isinstance(sha256, str) or _sha256(data) != sha256:
            raise LeagueStateError(f"{what} file {path} is truncated or corrupt (checksum mismatch)")
        return data

    def _read_member(self, name: str, sha256: Any, member_id: Any, population: int) -> Any:
        data = self._read_checked(Path(MEMBERS_DIR) / name, sha256, "member")
        where = self.path / MEMBERS_DIR / name
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as error:
            raise LeagueStateError(f"member file {where} is corrupt ({error})") from None
        document = parse_json(text, lambda problem: LeagueStateError(f"member file {where} is corrupt ({problem})"), "its JSON")
        if not isinstance(document, dict):
            raise LeagueStateError(f"member file {where}: expected an object, got {type(document).__name__}")
        if document.get("format") != MEMBER_FORMAT:
            raise LeagueStateError(f"member file {where}: format: expected {MEMBER_FORMAT!r}, got {document.get('format')!r:.80}")
        for key, expected in (("id", member_id), ("population", population)):
            value = document.get(key)
            if type(value) is not type(expected) or value != expected:
                raise LeagueStateError(f"member file {where}: {key}: expected {expected!r}, got {value!r:.80}")
        if "policy" not in document:
            raise LeagueStateError(f"member file {where}: policy: missing")
        return document["policy"]

    def _read_payoffs(self, name: str, sha256: Any) -> PayoffTable:
        data = self._read_checked(Path(PAYOFFS_DIR) / name, sha256, "payoff")
        where = str(self.path / PAYOFFS_DIR / name)
        arrays = load_npz_bytes(data, lambda problem: LeagueStateError(f"payoff file {where} is corrupt: {problem}"))
        return PayoffTable.from_arrays(arrays, where)

    def _read_history(self, length: int) -> tuple[list[dict[str, Any]], Any]:
        path = self.path / HISTORY_FILE
        digest = hashlib.sha256()
        if length == 0:
            return [], digest
        try:
            with open(path, "rb") as stream:
                lines = []
                for _ in range(length):
                    line = stream.readline()
                    if not line.endswith(b"\n"):
                        break
                    lines.append(line)
        except FileNotFoundError:
            raise LeagueStateError(f"history file {path} is missing") from None
        except OSError as error:
            raise LeagueStateError(f"cannot read history file {path}: {error}") from None
        if len(lines) < length:
            raise LeagueStateError(f"history file {path} has {len(lines)} complete lines, the state records {length}")
        history = []
        previous = -1
        for number, line in enumerate(lines):
            digest.update(line)
            def corrupt(_: str, line_number: int = number + 1) -> LeagueStateError:
                return LeagueStateError(f"history file {path} is corrupt at line {line_number}")

            try:
                entry = parse_json(line.decode("utf-8"), corrupt, "")
            except UnicodeDecodeError:
                raise corrupt("") from None
            # One line per step: generations 0, 1, 2, ... (or larger steps for fictitious-play blocks).
            generation = entry.get("generation") if isinstance(entry, dict) else None
            if not isinstance(generation, int) or isinstance(generation, bool) or generation <= previous or (
                number == 0 and generation != 0
            ):
                expected = "generation 0" if number == 0 else f"a generation after {previous}"
                raise LeagueStateError(f"history file {path}: line {number + 1} is not {expected}")
            _check_history_entry(entry, f"history file {path}: line {number + 1}")
            previous = generation
            history.append(entry)
        return history, digest

    def drop_unrecorded_history(self) -> None:
        """Cut history.jsonl back to the lines the loaded state records (after a kill between writes)."""
        path = self.path / HISTORY_FILE
        if not path.exists():
            return
        with open(path, "rb") as stream:
            size = 0
            for _ in range(self._history_lines):
                size += len(stream.readline())
        if path.stat().st_size != size:
            with open(path, "r+b") as stream:
                stream.truncate(size)
                stream.flush()
                os.fsync(stream.fileno())
