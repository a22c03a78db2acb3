"""Checkpoints: tensors and JSON in one file, written atomically, loaded without running code.

Format (one file, so that replacing it is a single atomic `os.replace`):

    line 1   a JSON header: {"format": "marl-checkpoint", "version": 1,
                             "sha256": <hex digest of the payload>, "payload_bytes": <n>,
                             "meta": <the caller's JSON metadata>}
    rest     the payload, `torch.save` of the state tree

``head -1 FILE`` shows the metadata without Python. The state tree is nested dicts / lists /
tuples of tensors, numpy arrays and plain Python values (numbers, strings, bools, None) —
what `state_dict()` methods return, optimiser and numpy RNG states included. numpy arrays are
stored as tensors tagged so that `load_checkpoint` gives numpy arrays back, with their dtype.

Loading reads the payload with ``torch.load(weights_only=True)`` (no pickled code runs) after
checking its length and digest, so a missing, truncated or corrupt file raises
`CheckpointError` with one clear line rather than unpickling garbage.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from games.io import atomic_write_bytes, parse_json
from marl.errors import CheckpointError

__all__ = ["StateFields", "load_checkpoint", "read_meta", "save_checkpoint"]

FORMAT = "marl-checkpoint"
VERSION = 1
_NUMPY_TAG = "__marl_ndarray__"
_MAX_HEADER_BYTES = 16 * 1024 * 1024  # a header longer than this is not one of ours


def _encode(value: Any, path: str) -> Any:
    """The state tree with numpy arrays as tagged tensors and numpy scalars as Python numbers."""
    import torch  # here, not at module level: `read_meta` (league status) needs no torch

    if isinstance(value, torch.Tensor):
        return value.detach().cpu()
    if isinstance(value, np.ndarray):
        if value.dtype == object or value.dtype.kind in "USV":
            raise CheckpointError(f"cannot store the numpy array at {path}: dtype {value.dtype} is not numeric")
        return {_NUMPY_TAG: torch.from_numpy(np.array(value, order="C", copy=True))}  # 0-d arrays stay 0-d
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            if not isinstance(key, (str, int)):
                raise CheckpointError(f"cannot store the key {key!r} at {path}: keys must be str or int")
            if key == _NUMPY_TAG:
                raise CheckpointError(f"the key {_NUMPY_TAG!r} at {path} is reserved")
            out[key] = _encode(item, f"{path}.{key}")
        return out
    if isinstance(value, (list, tuple)):
        items = [_encode(item, f"{path}[{i}]") for i, item in enumerate(value)]
        return items if isinstance(value, list) else tuple(items)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise CheckpointError(f"cannot store the {type(value).__name__} at {path}: only tensors, arrays and plain values")


def _decode(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {_NUMPY_TAG}:
            return value[_NUMPY_TAG].numpy()
        return {key: _decode(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_decode(item) for item in value]
    if isinstance(value, tuple):
        return tuple(_decode(item) for item in value)
    return value


def save_checkpoint(path: str | os.PathLike[str], tensors: dict[str, Any], meta: dict[str, Any] | None = None) -> Path:
    """Write `tensors` (a state tree, e.g. ``{"learner": learner.state_dict()}``) and JSON `meta` to `path` atomically.

    The file is written beside `path` under a temporary name, synced, and moved into place
    with `os.replace`: a reader sees the old checkpoint or the new one, never half of one.
    """
    import torch

    target = Path(path)
    if not isinstance(tensors, dict):
        raise CheckpointError(f"checkpoint tensors must be a dict, got {type(tensors).__name__}")
    meta = {} if meta is None else meta
    buffer = io.BytesIO()
    torch.save(_encode(tensors, "tensors"), buffer)
    payload = buffer.getvalue()
    try:
        header = json.dumps(
            {
                "format": FORMAT,
                "version": VERSION,
                "sha256": hashlib.sha256(payload).hexdigest(),
                "payload_bytes": len(payload),
                "meta": meta,
            },
            allow_nan=False,
            sort_keys=True,
        )
    except (TypeError, ValueError) as error:
        raise CheckpointError(f"checkpoint meta must be JSON (finite numbers, str keys): {error}") from None
    return atomic_write_bytes(target, header.encode("utf-8") + b"\n" + payload)


def _read(path: str | os.PathLike[str]) -> tuple[dict[str, Any], bytes]:
    source = Path(path)
    try:
        with open(source, "rb") as file:
            line = file.readline(_MAX_HEADER_BYTES)
            payload = file.read()
    except FileNotFoundError:
        raise CheckpointError(f"checkpoint {source} does not exist") from None
    except IsADirectoryError:
        raise CheckpointError(f"checkpoint {source} is a directory, not a checkpoint file") from None
    except OSError as error:
        raise CheckpointError(f"cannot read checkpoint {source}: {error.strerror or error}") from None
    def unreadable(_: str) -> CheckpointError:
        return CheckpointError(f"{source} is not a marl checkpoint (no readable header)")

    try:
        header = parse_json(line.decode("utf-8"), unreadable, str(source))
    except UnicodeDecodeError:
        raise unreadable("") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise CheckpointError(f"{source} is not a marl checkpoint (header format is not {FORMAT!r})")
    if header.get("version") != VERSION:
        raise CheckpointError(f"checkpoint {source} has format version {header.get('version')}; this marl reads {VERSION}")
    if not line.endswith(b"\n"):
        raise CheckpointError(f"checkpoint {source} is truncated (header incomplete)")
    return header, payload


def read_meta(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The JSON metadata of the checkpoint at `path` (header only; the payload is not checked)."""
    header, _ = _read(path)
    meta = header.get("meta")
    if not isinstance(meta, dict):
        raise CheckpointError(f"checkpoint {path} has no metadata object")
    return meta


def load_checkpoint(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(tensors, meta)`` saved by `save_checkpoint`; any missing, truncated or corrupt file raises `CheckpointError`."""
    import torch

    header, payload = _read(path)
    expected = header.get("payload_bytes")
    if len(payload) != expected:
        raise CheckpointError(f"checkpoint {path} is truncated or padded: payload {len(payload)} bytes, header says {expected}")
    if hashlib.sha256(payload).hexdigest() != header.get("sha256"):
        raise CheckpointError(f"checkpoint {path} is corrupt: payload digest does not match its header")
    try:
        tree = torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises several types for a payload it cannot read
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise CheckpointError(f"checkpoint {path} cannot be loaded: {first}") from None
    meta = header.get("meta")
    if not isinstance(tree, dict) or not isinstance(meta, dict):
        raise CheckpointError(f"checkpoint {path} does not hold a state dict and a metadata object")
    return _decode(tree), meta


class StateFields:
    """Typed access to one dict of a loaded state tree (`load_checkpoint`); every error names the field."""

    def __init__(self, tree: Any, where: str) -> None:
        """Read `tree`, a dict found at `where` (a dotted path used in error messages)."""
        if not isinstance(tree, Mapping):
            raise CheckpointError(f"{where}: expected a dict, got {type(tree).__name__}")
        self.tree, self.where = tree, where

    def get(self, key: Any, kind: Any) -> Any:
        """The entry `key`, checked to be a `kind` (object: anything)."""
        if key not in self.tree:
            raise CheckpointError(f"{self.where}.{key}: missing")
        value = self.tree[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if isinstance(value, bool) and int in kinds and bool not in kinds or not isinstance(value, kind):
            names = " or ".join(getattr(k, "__name__", str(k)) for k in kinds)
            raise CheckpointError(f"{self.where}.{key}: expected {names}, got {type(value).__name__}")
        return value

    def count(self, key: str) -> int:
        """A non-negative int entry."""
        value = self.get(key, int)
        if value < 0:
            raise CheckpointError(f"{self.where}.{key}: {value} is negative")
        return value

    def array(self, key: Any) -> np.ndarray:
        """A numeric array entry."""
        value = self.get(key, np.ndarray)
        if value.dtype.kind not in "biuf":
            raise CheckpointError(f"{self.where}.{key}: dtype {value.dtype} is not numeric")
        return value

    def mask(self, key: Any) -> np.ndarray | None:
        """An int8 action mask entry, or None."""
        value = self.get(key, object)
        if value is None:
            return None
        value = self.array(key)
        if value.dtype != np.int8 or value.ndim != 1:
            raise CheckpointError(f"{self.where}.{key}: an action mask is a 1-d int8 array")
        return value

    def keyed(self, key: str, keys: list[str], kind: Any = int) -> dict[str, Any]:
        """A dict entry with exactly `keys`: its values non-negative counts (`kind` int) or checked to be `kind`."""
        value = self.get(key, Mapping)
        if sorted(map(str, value)) != sorted(keys):
            raise CheckpointError(f"{self.where}.{key}: expected the keys {sorted(keys)}, got {sorted(map(str, value))}")
        inner = StateFields(value, f"{self.where}.{key}")
        return {k: inner.count(k) if kind is int else inner.get(k, kind) for k in keys}

    def agents(self, key: str, agents: set[str]) -> Mapping[str, Any]:
        """A dict entry keyed by agent ids of this game."""
        value = self.get(key, Mapping)
        unknown = [a for a in value if a not in agents]
        if unknown:
            raise CheckpointError(f"{self.where}.{key}: unknown agents {unknown}")
        return value
