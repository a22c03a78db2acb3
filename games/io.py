"""File reads and atomic writes shared by every layer.

Writes never leave half a file: write to a temporary file in the target's directory, fsync it,
`os.replace` it over the target, then fsync the directory so the rename itself survives a crash.
Reads turn every failure (missing file, a directory, not UTF-8, empty, not JSON) into one line of
the caller's error type, starting with the file's path.

Reads are bounded, so a hostile file is refused before it costs much: at most `MAX_FILE_BYTES`
per file, JSON nested at most `MAX_JSON_DEPTH` deep, integers of at most `MAX_INT_DIGITS`
digits, numbers that fit a float, and strings that are valid Unicode (no lone surrogates).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Mapping

MAX_FILE_BYTES = 256 * 1024 * 1024
MAX_JSON_DEPTH = 64
# A float64 holds at most 309 integer digits; a longer integer is no payoff, count or seed.
MAX_INT_DIGITS = 300


def display_path(path: str | os.PathLike[str]) -> str:
    """`path` as it may appear in a one-line message: quoted (repr) when it holds control or unencodable characters."""
    text = os.fspath(path)
    if isinstance(text, bytes):
        return repr(text)
    if any(not c.isprintable() for c in text):
        return repr(text)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return ascii(text)
    return text


def _where(path: str | os.PathLike[str], what: str) -> str:
    shown = display_path(path)
    return f"{what} {shown}" if what else shown


def read_bytes(
    path: str | os.PathLike[str],
    error: Callable[[str], Exception],
    what: str = "",
    max_bytes: int = MAX_FILE_BYTES,
) -> bytes:
    """The bytes of a non-empty regular file of at most `max_bytes`; any problem raises `error("[what ]path: problem")`."""
    where = _where(path, what)
    try:
        file = Path(path)
        exists = file.exists()
        regular = exists and file.is_file()
    except (OSError, ValueError) as e:
        raise error(f"{where}: not a usable path ({getattr(e, 'strerror', None) or e})") from None
    if not exists:
        raise error(f"{where}: no such file")
    if not regular:
        raise error(f"{where}: not a regular file")
    try:
        size = file.stat().st_size
        if size > max_bytes:
            raise error(f"{where}: the file is {size} bytes, more than the limit of {max_bytes}")
        with file.open("rb") as stream:
            data = stream.read(max_bytes + 1)
    except OSError as e:
        raise error(f"{where}: cannot read the file ({e.strerror})") from None
    if len(data) > max_bytes:
        raise error(f"{where}: the file is more than the limit of {max_bytes} bytes")
    if not data.strip():
        raise error(f"{where}: the file is empty")
    return data


def read_text(
    path: str | os.PathLike[str],
    error: Callable[[str], Exception],
    what: str = "",
    max_bytes: int = MAX_FILE_BYTES,
) -> str:
    """The UTF-8 text of a non-empty file of at most `max_bytes`; any problem raises `error("[what ]path: problem")`."""
    data = read_bytes(path, error, what, max_bytes)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{_where(path, what)}: not a UTF-8 text file") from None
    if not text.strip():
        raise error(f"{_where(path, what)}: the file is empty")
    return text


class _JSONLimit(Exception):
    """A JSON value past one of the reader's bounds (turned into the caller's error)."""


def _parse_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise _JSONLimit(f"an integer of {digits} digits (at most {MAX_INT_DIGITS} are read)")
    return int(text)


def _parse_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        shown = text if len(text) <= 40 else text[:37] + "..."
        raise _JSONLimit(f"the number {shown} does not fit a float")
    return value


def check_json_value(value: Any, max_depth: int = MAX_JSON_DEPTH) -> str | None:
    """What is wrong with parsed JSON `value` (nesting deeper than `max_depth`, a string that is not valid Unicode), or None."""
    stack: list[tuple[Any, int]] = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, str):
            try:
                item.encode("utf-8")
            except UnicodeEncodeError:
                return "a string holds a lone surrogate (not valid Unicode)"
            continue
        if isinstance(item, (dict, list)):
            if depth > max_depth:
                return f"nested more than {max_depth} levels deep"
            if isinstance(item, dict):
                for key, child in item.items():
                    stack.append((key, depth + 1))
                    stack.append((child, depth + 1))
            else:
                stack.extend((child, depth + 1) for child in item)
    return None


def parse_json(text: str, error: Callable[[str], Exception], where: str, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """JSON `text` parsed within the reader's bounds; any problem raises `error("where: problem")`."""
    try:
        value = json.loads(text, parse_int=_parse_int, parse_float=_parse_float)
    except json.JSONDecodeError as e:
        raise error(f"{where}: not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None
    except _JSONLimit as e:
        raise error(f"{where}: not read: {e}") from None
    except RecursionError:
        raise error(f"{where}: not read: nested more than {max_depth} levels deep") from None
    except (ValueError, OverflowError) as e:
        raise error(f"{where}: not valid JSON ({str(e).splitlines()[0] if str(e) else type(e).__name__})") from None
    problem = check_json_value(value, max_depth)
    if problem is not None:
        raise error(f"{where}: not read: {problem}")
    return value


def read_json(
    path: str | os.PathLike[str],
    error: Callable[[str], Exception],
    what: str = "",
    max_bytes: int = MAX_FILE_BYTES,
) -> Any:
    """The parsed JSON of a file, within the bounds above; any problem (see `read_text`, or invalid JSON) raises `error`."""
    text = read_text(path, error, what, max_bytes)
    return parse_json(text, error, _where(path, what))


def _fsync_directory(directory: Path) -> None:
    # Not every filesystem lets a directory be opened or synced; the data file is synced anyway.
    try:
        handle = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(handle)
    except OSError:
        pass
    finally:
        os.close(handle)


def _umask() -> int:
    """The process's umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Replace `path` with `data` atomically (temporary file, fsync, os.replace, directory fsync)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp creates the file 0600; the file that replaces `path` gets the mode an ordinary
        # open() would give it (0666 less the umask), so colleagues read what a run writes.
        os.fchmod(handle, 0o666 & ~_umask())
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temp, path)
    except BaseException:
        if os.path.exists(temp):
            os.unlink(temp)
        raise
    _fsync_directory(path.parent)
    return path


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """`atomic_write_bytes` for UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def json_safe(value: Any) -> Any:
    """`value` made JSON-safe: mapping keys to str, tuples to lists, numpy arrays and scalars to Python, non-finite floats to None."""
    import math

    import numpy as np

    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# --- numpy files -------------------------------------------------------------------------------------


def read_npy_header(stream: Any, error: Callable[[str], Exception]) -> tuple[tuple[int, ...], Any, int]:
    """The shape, dtype and data offset of the .npy array at `stream`'s position, from its header alone.

    `error(problem)` makes the exception for a stream that is no .npy array. Nothing past the
    header is read, so the caller can weigh the claimed size before any memory is allocated.
    """
    import numpy as np
    from numpy.lib import format as npy_format

    start = stream.tell()
    if stream.read(6) != b"\x93NUMPY":
        raise error("not a valid .npy file (no NumPy header)")
    stream.seek(start)
    try:
        version = npy_format.read_magic(stream)
        if version == (1, 0):
            shape, _, dtype = npy_format.read_array_header_1_0(stream)
        elif version in ((2, 0), (3, 0)):
            shape, _, dtype = npy_format.read_array_header_2_0(stream)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    except (ValueError, SyntaxError, TypeError, OverflowError, EOFError) as e:
        raise error(f"not a valid .npy file ({str(e).splitlines()[0] if str(e) else 'bad header'})") from None
    return tuple(int(n) for n in shape), np.dtype(dtype), stream.tell() - start


def load_npz_bytes(data: bytes, error: Callable[[str], Exception], max_bytes: int = MAX_FILE_BYTES) -> dict[str, Any]:
    """The arrays of an .npz archive held in `data`, every member's size checked before it is read.

    Each member must be a numeric .npy array (no pickled objects) whose header's shape and dtype
    account for exactly the member's uncompressed size, and the members together may hold at
    most `max_bytes`: a compressed member cannot expand past what the archive declares (zipfile
    stops reading there), so a small hostile archive cannot allocate more.
    """
    import io
    import zipfile

    import numpy as np

    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
        members = archive.infolist()
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
        raise error(f"not a valid .npz archive ({e})") from None
    total = sum(info.file_size for info in members)
    if total > max_bytes:
        raise error(f"its arrays would take {total} bytes; at most {max_bytes} are read")
    arrays: dict[str, Any] = {}
    with archive:
        for info in members:
            name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            try:
                with archive.open(info) as stream:
                    header = stream.read(min(info.file_size, 1 << 16))
                    shape, dtype, offset = read_npy_header(io.BytesIO(header), lambda p: error(f"array {name!r}: {p}"))
                    if dtype.hasobject or dtype.kind not in "biufc":
                        raise error(f"array {name!r}: dtype {dtype} is not numeric (pickled objects are not loaded)")
                    claimed = math.prod(shape) * dtype.itemsize
                    if offset + claimed != info.file_size:
                        raise error(f"array {name!r}: its header claims shape {shape} ({claimed} bytes) but the "
                                    f"archive holds {info.file_size - offset} bytes for it")
                with archive.open(info) as stream:
                    arrays[name] = np.lib.format.read_array(stream, allow_pickle=False)
            except (zipfile.BadZipFile, OSError, ValueError, EOFError, NotImplementedError) as e:
                raise error(f"array {name!r} cannot be read ({str(e).splitlines()[0] if str(e) else type(e).__name__})") from None
    return arrays
