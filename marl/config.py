"""Training configuration: strict dataclass-from-dict validation, YAML loading, ``--set`` overrides, `TrainConfig`.

A training config file holds overrides only (the dataclasses hold the defaults), under one
``train:`` section::

    train:
      game: mpe/simple_spread?N=3      # a registered game id; options as a query string ...
      game_options: {max_cycles: 25}   # ... and/or here (these win over the query string)
      learner: ppo                     # the learner of every trained agent (marl.learners.registry)
      learner_config: {lr: 3.0e-4}     # overrides of that learner's config dataclass
      parameter_sharing: true          # one learner for all trained agents (same spaces needed)
      append_agent_id: true            # with sharing: append each agent's one-hot id to its observation
      agents:                          # per-agent learners (these agents never share parameters)
        agent_2: {learner: dqn, learner_config: {lr: 1.0e-3}}
      opponents: {}                    # agent id -> fixed policy ("uniform"); not trained
      num_env_steps: 100000            # environment steps over all copies (AEC games: moves)
      num_envs: 8                      # copies stepped in lockstep
      steps_per_update: 1              # lockstep steps collected between two update() calls
      seed: 0
      eval_every: 10000                # env steps between evaluations (0: only at the end)
      eval_episodes: 10                # episodes per evaluation (0: no evaluation)
      eval_opponent: auto              # auto | uniform | learned (see below)
      checkpoint_every: 10000          # env steps between checkpoints (0: only at the end)
      log_every: 1000                  # env steps between rows of metrics.jsonl
      out: runs/train/ippo_spread      # the run directory
      trainer: null                    # a joint trainer instead (maddpg, mappo, qmix, dial, alphazero) ...
      trainer_config: {}               # ... and its config overrides (then learner/agents/opponents stay unset)
      executor: {kind: local}          # where jobs run: local, or ray (address, num_workers, max_retries, timeout_s)

Keys, in detail:

- ``agents.<id>``: ``{learner, learner_config}``. ``learner`` defaults to ``train.learner``; when
  it is that learner, ``learner_config`` is applied on top of ``train.learner_config``, otherwise
  on top of the learner's own defaults.
- ``opponents.<id>``: a fixed policy that plays but does not learn (its transitions are dropped).
  ``uniform`` is uniform over the legal actions (uniform over the box for continuous actions).
- ``eval_opponent``: evaluation runs the trained agents' greedy policies (``policy(explore=False)``).
  ``learned``: all of them together, fixed opponents as configured. ``uniform``: each trained
  agent in turn against uniform-random play by every other agent (reported per agent; in
  two-player zero-sum games with its win rate). ``auto``: ``uniform`` for zero-sum games with more
  than one player, ``learned`` otherwise (cooperative, general-sum and single-agent games).

Validation (`from_dict`): unknown keys, missing required keys and wrong types — including in
nested dataclasses, ``Optional``, ``list``/``tuple``/``dict`` and ``Literal`` fields — raise
`marl.errors.ConfigError` whose message starts with the key's path
(``"train.learner_config.lr: expected float, got 'fast'"``, ``"train.bogus: unknown key ..."``).
Learner names and learner configs are checked against `marl.learners.registry` when the config
is loaded. Numbers written as ``1e-3`` are read as floats: PyYAML follows YAML 1.1 and would
otherwise hand them over as strings.

Overrides (`parse_overrides`): ``--set key.path=value``; the value is parsed with
``yaml.safe_load`` (``--set train.num_envs=4``, ``--set train.agents={}``); a path that does not
start with ``train.`` is taken inside ``train``. Everything loaded goes through ``yaml.safe_load``:
nothing in a config file can run code.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping

from marl.errors import ConfigError

__all__ = [
    "AgentLearnerConfig",
    "ExecutorConfig",
    "TrainConfig",
    "apply_overrides",
    "from_dict",
    "load_train_config",
    "load_yaml",
    "parse_overrides",
    "to_dict",
    "train_config_from_dict",
    "train_config_to_dict",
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
        return " or ".join(_type_name(a) for a in typing.get_args(kind))
    if origin in (list, tuple, dict) or origin is not None:
        return str(kind).replace("typing.", "")
    if dataclasses.is_dataclass(kind):
        return f"a mapping ({kind.__name__})"
    return getattr(kind, "__name__", str(kind))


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
    low, high = meta.get("min"), meta.get("max")
    if low is not None and value is not None and value < low:
        raise ConfigError(f"{path}: expected a value >= {low}, got {value!r}")
    if high is not None and value is not None and value > high:
        raise ConfigError(f"{path}: expected a value <= {high}, got {value!r}")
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
            raise ConfigError(f"{path}: expected float, got {value!r}")
        if math.isnan(value):
            raise ConfigError(f"{path}: expected a number, got NaN")
        return float(value)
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
        # The dataclass's own range checks know the value, not where it was written.
        raise ConfigError(f"{path or cls.__name__}: {error}") from None
    except (TypeError, ValueError) as error:
        raise ConfigError(f"{path or cls.__name__}: {error}") from None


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


def load_yaml_text(text: str, source: str) -> Any:
    """The data in YAML `text` (``yaml.safe_load``); bad YAML raises a one-line ConfigError naming `source`."""
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ConfigError(f"{source}: {_yaml_error(error)}") from None


def load_yaml(path: str | Path) -> Any:
    """The data in the YAML file at `path` (``yaml.safe_load``); a missing or bad file raises ConfigError."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, not a config file") from None
    except (OSError, UnicodeDecodeError) as error:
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
    import copy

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


# --- the training config -------------------------------------------------------------------------


@dataclass
class AgentLearnerConfig:
    """One agent's own learner (``train.agents.<id>``); unset keys fall back to ``train.learner``."""

    learner: str | None = None
    learner_config: dict[str, Any] = field(default_factory=dict)


@dataclass
class ExecutorConfig:
    """Where jobs run: ``local`` (this process, one after another) or ``ray`` (tasks on a Ray cluster; `marl.executors`)."""

    kind: str = field(default="local", metadata={"choices": ("local", "ray")})
    address: str | None = None  # ray: ``auto``, ``ray://host:10001``, or None for a local Ray started here
    num_workers: int | None = field(default=None, metadata={"min": 1})  # ray: CPUs for a local Ray (None: all)
    max_retries: int = field(default=3, metadata={"min": 0})  # ray: retries of a job whose worker died or raised
    timeout_s: float | None = field(default=None, metadata={"min": 0.0})  # ray: per-job wall-clock limit


@dataclass
class TrainConfig:
    """A training run: the game, who learns with what, how long, how it is evaluated and saved (see module docstring)."""

    game: str
    game_options: dict[str, Any] = field(default_factory=dict)
    learner: str = "ppo"
    learner_config: dict[str, Any] = field(default_factory=dict)
    parameter_sharing: bool = False
    append_agent_id: bool = True
    agents: dict[str, AgentLearnerConfig] = field(default_factory=dict)
    opponents: dict[str, Literal["uniform"]] = field(default_factory=dict)
    num_env_steps: int = field(default=100_000, metadata={"min": 1})
    num_envs: int = field(default=1, metadata={"min": 1})
    steps_per_update: int = field(default=1, metadata={"min": 1})
    seed: int = field(default=0, metadata={"min": 0})
    eval_every: int = field(default=10_000, metadata={"min": 0})
    eval_episodes: int = field(default=10, metadata={"min": 0})
    eval_opponent: Literal["auto", "uniform", "learned"] = "auto"
    checkpoint_every: int = field(default=10_000, metadata={"min": 0})
    log_every: int = field(default=1_000, metadata={"min": 1})
    out: str | None = None
    trainer: str | None = None  # a joint trainer (marl.ctde.registry: maddpg, mappo, qmix, dial, ...) instead of per-agent learners
    trainer_config: dict[str, Any] = field(default_factory=dict)  # that trainer's config overrides
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)

    def agent_learner(self, agent: str) -> tuple[str, dict[str, Any], str]:
        """``(learner name, config overrides, key path)`` of a trained agent."""
        own = self.agents.get(agent)
        if own is None:
            return self.learner, dict(self.learner_config), "train"
        name = own.learner if own.learner is not None else self.learner
        base = dict(self.learner_config) if name == self.learner else {}
        base.update(own.learner_config)
        return name, base, f"train.agents.{agent}"


@dataclass
class _TrainFile:
    """The root of a training config file: one ``train`` section."""

    train: TrainConfig


def _check_train(config: TrainConfig) -> None:
    """Cross-key checks: the game id, learner names and configs, agents vs opponents."""
    import games
    from games.errors import GameError
    from marl.learners.registry import learner_config

    try:
        bare, query = games.parse_id(config.game)
        games.spec(bare).resolve_options({**query, **config.game_options})
    except GameError as error:
        raise ConfigError(f"train.game: {error}") from None
    if config.trainer is not None:
        from marl.ctde.registry import trainer_config

        trainer_config(config.trainer, config.trainer_config, "train")
        for key, empty in (("agents", {}), ("opponents", {}), ("learner_config", {})):
            if getattr(config, key) != empty:
                raise ConfigError(
                    f"train.{key}: not used with train.trainer ({config.trainer!r} trains every agent itself); "
                    "put its options under train.trainer_config"
                )
        return
    learner_config(config.learner, config.learner_config, "train")
    for agent in config.agents:
        name, overrides, path = config.agent_learner(agent)
        learner_config(name, overrides, path)
        if agent in config.opponents:
            raise ConfigError(f"train.agents.{agent}: {agent} is also a fixed opponent (train.opponents.{agent})")


def train_config_from_dict(data: Any) -> TrainConfig:
    """A validated TrainConfig from a file's data (``{"train": {...}}``)."""
    config = from_dict(_TrainFile, data, "").train
    _check_train(config)
    return config


def train_config_to_dict(config: TrainConfig) -> dict[str, Any]:
    """The config as a file's data (``{"train": {...}}``), every key resolved."""
    return {"train": to_dict(config)}


def load_train_config(path: str | Path, overrides: list[str] | None = None) -> TrainConfig:
    """Read the YAML file at `path`, apply ``--set`` `overrides` and validate."""
    data = apply_overrides(load_yaml(path), parse_overrides(overrides))
    return train_config_from_dict(data)


def dump_train_config(config: TrainConfig) -> str:
    """The resolved config as YAML text (what a run directory's ``config.yaml`` holds)."""
    import yaml

    return yaml.safe_dump(train_config_to_dict(config), sort_keys=False)
