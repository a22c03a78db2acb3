"""One config schema: dataclasses hold the defaults and, as field metadata, the bounds; one validator checks them.

Every config in marl is a dataclass whose fields carry their type annotation and, where a value
has limits, metadata read here::

    lr: float = field(default=3e-4, metadata={"min": 0.0, "exclusive_min": True})
    activation: str = field(default="tanh", metadata={"choices": ("tanh", "relu")})

- `from_dict(cls, data, path)` builds an instance from a file's overrides: unknown keys, missing
  required keys, wrong types (nested dataclasses, ``Optional``, ``list``/``tuple``/``dict``,
  ``Literal``) and out-of-range values raise `marl.errors.ConfigError` whose message starts with
  the key's path (``"train.learner_config.lr: expected float, got 'fast'"``).
- `validate(obj, path)` checks an instance built in Python the same way (call it from
  ``__post_init__``); it normalises in place what YAML cannot say (lists to tuples, ints to floats).
- `load_yaml`, `parse_overrides` (``--set key.path=value``) and `apply_overrides` read files and
  command-line overrides for every config kind; everything goes through ``yaml.SafeLoader``, bounded in
  size, nesting depth, alias expansion and integer digits (`MAX_YAML_BYTES` and the rest).

Numbers written as ``1e-3`` are read as floats: PyYAML follows YAML 1.1 and would otherwise hand
them over as strings.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import re
import types
import typing
from pathlib import Path
from typing import Any, Literal, Mapping

from marl.errors import ConfigError

__all__ = [
    "apply_overrides",
    "check_value",
    "from_dict",
    "load_yaml",
    "load_yaml_text",
    "parse_overrides",
    "to_dict",
    "validate",
]

# Floats with an exponent as YAML 1.2 writes them. PyYAML follows YAML 1.1, whose floats need a
# dot and a signed exponent, so it hands 1e-3, 3e4 and 1.0e5 over as strings.
_FLOAT_TEXT = re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)[eE][-+]?[0-9]+$")


# --- generic validation -------------------------------------------------------------------------


def _join(path: str, key: Any) -> str:
    return f"{path}.{key}" if path else str(key)


def _type_name(kind: Any) -> str:
    if kind is type(None):
        return "null"
    if kind is Any:
        return "any value"
    origin = typing.get_origin(kind)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(kind))
    if origin in (typing.Union, types.UnionType):
        # null first (as the Optional message below), whichever order typing lists the arms in
        arms = sorted(typing.get_args(kind), key=lambda a: a is not type(None))
        return " or ".join(_type_name(a) for a in arms)
    if origin in (list, tuple, dict) or origin is not None:
        return str(kind).replace("typing.", "")
    if dataclasses.is_dataclass(kind):
        return f"a mapping ({kind.__name__})"
    return getattr(kind, "__name__", str(kind))


def _short(value: Any) -> str:
    """repr of `value`, cut to 60 characters for an error line."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _number_text(value: Any) -> Any:
    """`value`, or the float that a string in YAML 1.2's exponent notation denotes."""
    if isinstance(value, str) and _FLOAT_TEXT.match(value.strip()):
        return float(value)
    return value


def check_value(path: str, value: Any, kind: Any, meta: Mapping[str, Any] | None = None) -> Any:
    """`value` checked against the type annotation `kind` (converted where YAML cannot say it: tuples, floats)."""
    meta = meta or {}
    value = _check_type(path, value, kind)
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise ConfigError(f"{path}: unknown value {value!r} (choose from {', '.join(map(str, choices))})")
    if value is None:
        return value
    low, high = meta.get("min"), meta.get("max")
    for item in value if isinstance(value, (list, tuple)) else (value,):
        if low is not None and (item < low or (meta.get("exclusive_min") and item == low)):
            bound = f"> {low}" if meta.get("exclusive_min") else f">= {low}"
            raise ConfigError(f"{path}: expected a value {bound}, got {value!r}")
        if high is not None and (item > high or (meta.get("exclusive_max") and item == high)):
            bound = f"< {high}" if meta.get("exclusive_max") else f"<= {high}"
            raise ConfigError(f"{path}: expected a value {bound}, got {value!r}")
    length = meta.get("min_length")
    if length is not None and isinstance(value, (list, tuple)) and len(value) < length:
        raise ConfigError(f"{path}: expected at least {length} value(s), got {value!r}")
    return value


def _check_type(path: str, value: Any, kind: Any) -> Any:
    if kind is Any or kind is object:
        return value
    if kind is type(None):
        if value is not None:
            raise ConfigError(f"{path}: expected null, got {value!r}")
        return None
    origin = typing.get_origin(kind)
    args = typing.get_args(kind)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        arms = [a for a in args if a is not type(None)]
        errors = []
        for arm in arms:
            try:
                return _check_type(path, value, arm)
            except ConfigError as error:
                errors.append(str(error))
        if len(arms) == 1 and type(None) in args:
            # Optional[X]: X's own message (it may come from deep inside X) says more than the union's.
            raise ConfigError(errors[0].replace(" expected ", " expected null or ", 1))
        raise ConfigError(f"{path}: expected {_type_name(kind)}, got {value!r}")
    if origin is Literal:
        # True == 1 in Python; a Literal[1] must not accept true.
        if not any(value == a and type(value) is type(a) for a in args):
            raise ConfigError(f"{path}: unknown value {value!r} (choose from {', '.join(map(str, args))})")
        return value
    if dataclasses.is_dataclass(kind):
        return from_dict(kind, value, path)
    if origin in (list, typing.Sequence, typing.MutableSequence) or kind in (list,):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        item = args[0] if args else Any
        return [_check_type(f"{path}[{i}]", v, item) for i, v in enumerate(value)]
    if origin is tuple or kind is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        if not args or (len(args) == 2 and args[1] is Ellipsis):
            item = args[0] if args else Any
            return tuple(_check_type(f"{path}[{i}]", v, item) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{path}: expected a list of {len(args)} values, got {value!r}")
        return tuple(_check_type(f"{path}[{i}]", v, a) for i, (v, a) in enumerate(zip(value, args)))
    if origin in (dict, typing.Mapping, typing.MutableMapping) or kind is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a mapping, got {value!r}")
        key_kind, item_kind = args if args else (Any, Any)
        out = {}
        for k, v in value.items():
            k = _check_type(f"{path} (key {k!r})", k, key_kind)
            out[k] = _check_type(_join(path, k), v, item_kind)
        return out
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected bool, got {value!r}")
        return value
    if kind is int:
        value = _number_text(value)
        if isinstance(value, float) and math.isfinite(value) and value.is_integer():
            value = int(value)  # 1e5 in a config means the integer
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected int, got {value!r}")
        return value
    if kind is float:
        value = _number_text(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: expected float, got {_short(value)}")
        try:
            number = float(value)
        except OverflowError:
            raise ConfigError(f"{path}: the number {_short(value)} does not fit a float") from None
        if math.isnan(number):
            raise ConfigError(f"{path}: expected a number, got NaN")
        return number
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected str, got {value!r}")
        return value
    raise ConfigError(f"{path}: a value of type {_type_name(kind)} cannot be set from a config file")


def _hints(cls: Any) -> dict[str, Any]:
    """Field annotations of dataclass `cls`, resolved; one that cannot be resolved here counts as Any."""
    try:
        return typing.get_type_hints(cls)
    except Exception:  # e.g. a name imported only under TYPE_CHECKING
        hints: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            # A one-field probe class resolves each annotation in the dataclass's module on its own.
            probe = type("_Probe", (), {"__annotations__": {f.name: f.type}, "__module__": cls.__module__})
            try:
                hints[f.name] = typing.get_type_hints(probe)[f.name]
            except Exception:
                hints[f.name] = Any
        return hints


def from_dict(cls: Any, data: Any, path: str = "") -> Any:
    """An instance of dataclass `cls` from the overrides in `data` (a mapping or None), validated strictly."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path or 'the config'}: expected a mapping of keys to values, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = _hints(cls)
    values: dict[str, Any] = {}
    for key, value in data.items():
        key_path = _join(path, key)
        if key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"{key_path}: unknown key (valid keys: {', '.join(fields)}){hint}")
        values[key] = check_value(key_path, value, hints.get(key, Any), fields[key].metadata)
    for name, f in fields.items():
        if name not in values and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{_join(path, name)}: missing required key")
    try:
        return cls(**values)
    except ConfigError as error:
        # The dataclass's own checks know the value, not where it was written: a message that
        # names the class's `section` ("ppo.hidden_sizes: ...") is re-rooted at `path`.
        message = str(error)
        section = getattr(cls, "section", None)
        if isinstance(section, str) and path and message.startswith(f"{section}."):
            raise ConfigError(f"{path}.{message[len(section) + 1:]}") from None
        raise ConfigError(f"{path or cls.__name__}: {message}") from None
    except (TypeError, ValueError) as error:
        raise ConfigError(f"{path or cls.__name__}: {error}") from None


def validate(obj: Any, path: str) -> None:
    """Check every field of dataclass instance `obj` against its annotation and metadata; normalise it in place.

    For configs built in Python (``PPOConfig(lr=-1.0)``): the same checks and messages as
    `from_dict`, with `path` (e.g. ``"ppo"``) naming the section. Call it from ``__post_init__``.
    """
    hints = _hints(type(obj))
    for f in dataclasses.fields(obj):
        if not f.init:
            continue
        value = getattr(obj, f.name)
        if hasattr(value, "dtype") and getattr(value, "shape", None) == ():
            value = value.item()  # a numpy scalar stands for the Python number
        checked = check_value(_join(path, f.name), value, hints.get(f.name, Any), f.metadata)
        if checked is not value:
            object.__setattr__(obj, f.name, checked)


def to_dict(obj: Any) -> Any:
    """A dataclass (or nested values) as plain dicts / lists / scalars, ready for YAML or JSON."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {k: to_dict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


# --- YAML and --set ------------------------------------------------------------------------------


def _yaml_error(error: Exception) -> str:
    mark = getattr(error, "problem_mark", None)
    where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
    problem = getattr(error, "problem", None) or str(error).strip().splitlines()[0]
    return f"not valid YAML{where}: {problem}"


# Bounds on what a config may be, so that a hostile file is refused before it costs much: its
# size, how deep it nests, how many nodes it has once every alias is expanded (the "billion
# laughs" bomb is a few hundred bytes of nested anchors that expand to billions of nodes), and
# how many digits an integer may have.
MAX_YAML_BYTES = 1024 * 1024
MAX_YAML_DEPTH = 64
MAX_YAML_NODES = 200_000
MAX_YAML_INT_DIGITS = 300


class _Limit(Exception):
    """A YAML document past one of the bounds above (turned into a ConfigError)."""


def _bounded_loader() -> Any:
    """A `yaml.SafeLoader` subclass that refuses documents past the bounds above while composing them."""
    import yaml

    class BoundedLoader(yaml.SafeLoader):
        """SafeLoader composing at most MAX_YAML_DEPTH levels; the expanded node count is checked after."""

        depth = 0

        def compose_node(self, parent: Any, index: Any) -> Any:
            """Compose one node, refusing nesting deeper than MAX_YAML_DEPTH."""
            self.depth += 1
            try:
                if self.depth > MAX_YAML_DEPTH:
                    raise _Limit(f"nested more than {MAX_YAML_DEPTH} levels deep")
                return super().compose_node(parent, index)
            finally:
                self.depth -= 1

    return BoundedLoader


def _check_nodes(root: Any) -> None:
    """Refuse a composed document whose expanded size (aliases counted each time) is past the bounds."""
    import yaml

    sizes: dict[int, int] = {}
    visiting: set[int] = set()

    def size(node: Any, depth: int) -> int:
        key = id(node)
        if key in sizes:
            return sizes[key]
        if depth > MAX_YAML_DEPTH:
            raise _Limit(f"nested more than {MAX_YAML_DEPTH} levels deep (aliases expanded)")
        if key in visiting:
            raise _Limit("an alias refers to a node that contains it (a recursive document)")
        visiting.add(key)
        total = 1
        if isinstance(node, yaml.SequenceNode):
            children: list[Any] = list(node.value)
        elif isinstance(node, yaml.MappingNode):
            children = [item for pair in node.value for item in pair]
        else:
            children = []
            text = node.value
            if node.tag == "tag:yaml.org,2002:int" and len(text) > MAX_YAML_INT_DIGITS:
                raise _Limit(f"an integer of {len(text)} digits (at most {MAX_YAML_INT_DIGITS} are read)")
            try:
                text.encode("utf-8")
            except UnicodeEncodeError:
                raise _Limit("a string holds a lone surrogate (not valid Unicode)") from None
        for child in children:
            total += size(child, depth + 1)
            if total > MAX_YAML_NODES:
                raise _Limit(f"more than {MAX_YAML_NODES} values once its aliases are expanded")
        visiting.discard(key)
        sizes[key] = total
        return total

    size(root, 1)


def load_yaml_text(text: str, source: str) -> Any:
    """The data in YAML `text` (safe tags only, bounded in size, depth and expansion); bad YAML raises a one-line ConfigError naming `source`."""
    import yaml

    if len(text) > MAX_YAML_BYTES:
        raise ConfigError(f"{source}: {len(text)} characters of YAML, more than the limit of {MAX_YAML_BYTES}")
    loader = _bounded_loader()(text)
    try:
        root = loader.get_single_node()
        if root is None:
            return None
        _check_nodes(root)
        return loader.construct_document(root)
    except _Limit as error:
        raise ConfigError(f"{source}: not read: {error}") from None
    except yaml.YAMLError as error:
        raise ConfigError(f"{source}: {_yaml_error(error)}") from None
    except RecursionError:
        raise ConfigError(f"{source}: not read: nested too deeply") from None
    except (ValueError, OverflowError, TypeError) as error:
        # A scalar that the safe constructors cannot convert (a timestamp out of range, ...).
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ConfigError(f"{source}: not valid YAML: {message}") from None
    finally:
        loader.dispose()


def load_yaml(path: str | Path) -> Any:
    """The data in the YAML file at `path` (as `load_yaml_text`); a missing, oversized or bad file raises ConfigError."""
    path = Path(path)
    try:
        size = path.stat().st_size if path.is_file() else None
    except (OSError, ValueError):
        size = None
    if size is not None and size > MAX_YAML_BYTES:
        raise ConfigError(f"{path}: the config file is {size} bytes, more than the limit of {MAX_YAML_BYTES}")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, not a config file") from None
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise ConfigError(f"{path}: cannot read the config file ({error})") from None
    return load_yaml_text(text, str(path))


def parse_overrides(pairs: list[str] | None, root: str = "train") -> list[tuple[str, Any]]:
    """``["train.num_envs=4", ...]`` as ``[("train.num_envs", 4), ...]`` (values via ``yaml.safe_load``)."""
    out: list[tuple[str, Any]] = []
    for pair in pairs or []:
        if "=" not in pair:
            raise ConfigError(f"--set {pair!r} is not of the form key.path=value")
        dotted, text = pair.split("=", 1)
        dotted = dotted.strip()
        parts = dotted.split(".")
        if not dotted or any(not p for p in parts):
            raise ConfigError(f"--set {pair!r}: {dotted!r} is not a dotted key path")
        if root and parts[0] != root:
            dotted = f"{root}.{dotted}"
        out.append((dotted, load_yaml_text(text, f"--set {dotted}")))
    return out


def apply_overrides(data: Any, overrides: list[tuple[str, Any]]) -> dict[str, Any]:
    """A copy of the nested mapping `data` with each ``(dotted.path, value)`` set (intermediate mappings created)."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"the config: expected a mapping of keys to values, got {data!r}")
    out = copy.deepcopy(dict(data))
    for dotted, value in overrides:
        parts = dotted.split(".")
        node = out
        for i, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            elif not isinstance(child, dict):
                raise ConfigError(f"{'.'.join(parts[: i + 1])}: is {child!r}, not a mapping; cannot set {dotted}")
            node = child
        node[parts[-1]] = value
    return out


