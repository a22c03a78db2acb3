"""Joint trainers by name (``train.trainer: maddpg``), imported only when asked for.

A joint trainer trains every agent of a game at once (a `marl.core.JointLearner`, optionally
`marl.core.SelfCollecting`). Its uniform constructor is ``Trainer(config, game, seed)`` with
``config`` its config dataclass (built from ``train.trainer_config`` with strict validation) and
``game`` a `marl.core.GameHandle`. It must also expose ``trained_agents`` (the agents it trains).

Unlike per-agent learners (`marl.learners.registry`), a joint trainer needs the whole game:
the centralised critic sees every agent, DIAL routes messages, AlphaZero searches a model.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
from typing import Any, Mapping

from marl.errors import ConfigError

__all__ = ["build_trainer", "register_trainer", "trainer_config", "trainer_names", "unregister_trainer"]

# name -> (module, trainer class, config class); or the classes themselves (register_trainer).
_TRAINERS: dict[str, tuple[str, str, str] | tuple[type, type]] = {
    "maddpg": ("marl.ctde.maddpg", "MADDPG", "MADDPGConfig"),
    "mappo": ("marl.ctde.mappo", "MAPPO", "MAPPOConfig"),
    "qmix": ("marl.ctde.qmix", "QMIX", "QMIXConfig"),
    "dial": ("marl.ctde.dial", "DIAL", "DIALConfig"),
    "rial": ("marl.ctde.dial", "RIAL", "RIALConfig"),
    "alphazero": ("marl.learners.alphazero", "AlphaZero", "AlphaZeroConfig"),
}


def trainer_names() -> list[str]:
    """Every registered trainer name."""
    return list(_TRAINERS)


def register_trainer(name: str, trainer_class: type, config_class: type) -> None:
    """Register `trainer_class` (configured by dataclass `config_class`) under `name`."""
    if not dataclasses.is_dataclass(config_class):
        raise ConfigError(f"trainer {name!r}: config class {config_class!r} is not a dataclass")
    _TRAINERS[name] = (trainer_class, config_class)


def unregister_trainer(name: str) -> None:
    """Remove `name` (the inverse of `register_trainer`)."""
    _TRAINERS.pop(name, None)


def _resolve(name: Any, key_path: str) -> tuple[type, type]:
    where = f"{key_path}.trainer" if key_path else "trainer"
    if not isinstance(name, str):
        raise ConfigError(f"{where}: expected str, got {name!r}")
    entry = _TRAINERS.get(name)
    if entry is None:
        close = difflib.get_close_matches(name, list(_TRAINERS), n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"{where}: unknown trainer {name!r} (choose from {', '.join(_TRAINERS)}){hint}")
    if len(entry) == 2:
        return entry  # type: ignore[return-value]
    module_name, trainer_class, config_class = entry  # type: ignore[misc]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name is not None and module_name.startswith(error.name):
            raise ConfigError(f"{where}: trainer {name!r} is not available ({module_name} is not part of this installation)") from None
        raise
    return getattr(module, trainer_class), getattr(module, config_class)


def trainer_config(name: str, overrides: Mapping[str, Any] | None, key_path: str = "") -> Any:
    """The config dataclass of trainer `name` with `overrides` applied and validated (errors name the key path)."""
    from marl.schema import from_dict

    _, config_class = _resolve(name, key_path)
    where = f"{key_path}.trainer_config" if key_path else "trainer_config"
    if overrides is not None and not isinstance(overrides, Mapping):
        raise ConfigError(f"{where}: expected a mapping of keys to values, got {overrides!r}")
    return from_dict(config_class, dict(overrides or {}), where)


def build_trainer(name: str, overrides: Mapping[str, Any] | None, game: Any, seed: int, key_path: str = "") -> Any:
    """A new joint trainer `name` for `game` (a `marl.core.GameHandle`)."""
    trainer_class, _ = _resolve(name, key_path)
    return trainer_class(trainer_config(name, overrides, key_path), game, int(seed))
