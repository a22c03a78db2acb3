"""Joint trainers by name (``train.trainer: maddpg``), imported only when asked for.

A joint trainer trains every agent of a game at once: it is a `marl.core.JointLearner`
(``trained_agents`` included) and may be `marl.core.SelfCollecting`, `marl.core.UsesExecutor`
or `marl.core.DescribesProtocol`. Its uniform constructor is ``Trainer(config, game, seed)`` with
``config`` its config dataclass (built from ``train.trainer_config`` with strict validation) and
``game`` a `marl.core.GameHandle`.

Unlike per-agent learners (`marl.learners.registry`), a joint trainer needs the whole game:
the centralised critic sees every agent (MADDPG, MAPPO, COMA and its counterfactual baseline;
``iac``, COMA's independent actor-critic baseline, learns from the same aligned joint rows), DIAL
routes messages, AlphaZero searches a model (MuZero a learned one), minimax-Q, Nash-Q and friend-or-foe Q learn over
joint actions (`marl.ctde.markov_q`), the black-box policy searches (`marl.policy_search.trainer`)
play whole episodes of every individual of a population, and h-DQN and HIRO (`marl.hierarchy.hdqn`) run
two levels of DQN at two time scales.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

from marl.core import GameHandle
from marl.errors import ConfigError
from marl.learners.registry import import_classes, lookup
from marl.schema import from_dict

__all__ = ["build_trainer", "register_trainer", "resolve", "trainer_config", "trainer_names", "unregister_trainer"]

# name -> (module, trainer class, config class); or the classes themselves (register_trainer).
_TRAINERS: dict[str, tuple[str, str, str] | tuple[type, type]] = {
    "maddpg": ("marl.ctde.maddpg", "MADDPG", "MADDPGConfig"),
    "mappo": ("marl.ctde.mappo", "MAPPO", "MAPPOConfig"),
    "coma": ("marl.ctde.coma", "COMA", "COMAConfig"),
    "iac": ("marl.ctde.coma", "IAC", "COMAConfig"),
    "qmix": ("marl.ctde.qmix", "QMIX", "QMIXConfig"),
    "dial": ("marl.ctde.dial", "DIAL", "DIALConfig"),
    "rial": ("marl.ctde.dial", "RIAL", "RIALConfig"),
    "alphazero": ("marl.planning.alphazero", "AlphaZero", "AlphaZeroConfig"),
    "muzero": ("marl.planning.muzero", "MuZero", "MuZeroConfig"),
    "minimax_q": ("marl.ctde.markov_q", "MinimaxQ", "MinimaxQConfig"),
    "nash_q": ("marl.ctde.markov_q", "NashQ", "NashQConfig"),
    "fof_q": ("marl.ctde.markov_q", "FriendOrFoeQ", "FriendOrFoeQConfig"),
    "cem": ("marl.policy_search.trainer", "PolicySearch", "CEMTrainerConfig"),
    "openai_es": ("marl.policy_search.trainer", "PolicySearch", "OpenAIESTrainerConfig"),
    "snes": ("marl.policy_search.trainer", "PolicySearch", "SNESTrainerConfig"),
    "evolution_strategy": ("marl.policy_search.trainer", "PolicySearch", "EvolutionStrategyTrainerConfig"),
    "genetic_algorithm": ("marl.policy_search.trainer", "PolicySearch", "GeneticAlgorithmTrainerConfig"),
    "simulated_annealing": ("marl.policy_search.trainer", "PolicySearch", "SimulatedAnnealingTrainerConfig"),
    "metropolis_hastings": ("marl.policy_search.trainer", "PolicySearch", "MetropolisHastingsTrainerConfig"),
    "random_search": ("marl.policy_search.trainer", "PolicySearch", "RandomSearchTrainerConfig"),
    "cem_rl": ("marl.policy_search.cem_rl", "CEMRL", "CEMRLConfig"),
    "joint_mbpo": ("marl.learners.mbpo", "JointMBPO", "MBPOConfig"),
    "hdqn": ("marl.hierarchy.hdqn", "HDQN", "HDQNConfig"),
    "hiro": ("marl.hierarchy.hdqn", "HDQN", "HIROConfig"),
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


def resolve(name: str, key_path: str = "") -> tuple[type, type]:
    """``(trainer class, config class)`` of trainer `name`, importing its module now."""
    where = f"{key_path}.trainer" if key_path else "trainer"
    entry = lookup(_TRAINERS, name, "trainer", where)
    if len(entry) == 2:
        return entry  # type: ignore[return-value]
    module_name, trainer_class, config_class = entry  # type: ignore[misc]
    found = import_classes(module_name, (trainer_class, config_class), f"trainer {name!r}", where)
    return found[0], found[1]


def trainer_config(name: str, overrides: Mapping[str, Any] | None, key_path: str = "") -> Any:
    """The config dataclass of trainer `name` with `overrides` applied and validated (errors name the key path)."""
    _, config_class = resolve(name, key_path)
    where = f"{key_path}.trainer_config" if key_path else "trainer_config"
    if overrides is not None and not isinstance(overrides, Mapping):
        raise ConfigError(f"{where}: expected a mapping of keys to values, got {overrides!r}")
    return from_dict(config_class, dict(overrides or {}), where)


def build_trainer(name: str, overrides: Mapping[str, Any] | None, game: GameHandle, seed: int, key_path: str = "") -> Any:
    """A new joint trainer `name` for `game` (`marl.envs.game_handle` builds one from a registry id)."""
    trainer_class, _ = resolve(name, key_path)
    return trainer_class(trainer_config(name, overrides, key_path), game, int(seed))
