"""Learners by name: ``"ppo"`` -> (module, learner class, config class), imported only when asked for.

`build_learner` turns a name and a mapping of config overrides (from YAML) into a Learner:
it builds the learner's config dataclass with strict validation (`marl.schema.from_dict`:
unknown keys and wrong types are rejected with the key's path) and calls the uniform
constructor ``Learner(config, observation_space, action_space, seed)``.

Tabular learners are the exception: their constructor takes only a `TabularConfig`, whose
``num_actions`` comes from the game's (Discrete) action space — a config may not set it. The
collector's generator picks their ε-greedy actions; those that draw random numbers of their own
(double Q's coin, replay sampling, Dyna-Q's planning picks) seed them from a ``seed`` field of
their config, so none takes the constructor's seed.

Key paths. `key_path` names the config section that holds both keys, ``learner`` and
``learner_config``: with ``key_path="train"`` an unknown name is reported as
``"train.learner: unknown learner 'dqnn' (choose from ...)"`` and a bad value as
``"train.learner_config.lr: expected float, got 'fast'"``.

A learner whose module is not part of this installation is listed but raises
``ConfigError("... learner 'x' is not available ...")`` when used; `available_learners()` says
which can be built. `register_learner` adds a learner class under a new name (plugins, tests).

`lookup` and `import_classes` are the two steps of every lookup by name, shared with the joint
trainers' registry (`marl.ctde.registry`).
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
from dataclasses import dataclass
from typing import Any, Mapping, TypeVar

from marl.errors import ConfigError
from marl.schema import from_dict

__all__ = [
    "LearnerEntry",
    "available_learners",
    "build_inner",
    "build_learner",
    "import_classes",
    "learner_config",
    "learner_names",
    "lookup",
    "register_learner",
    "resolve",
    "unregister_learner",
    "wrapper_error",
]

T = TypeVar("T")


@dataclass(frozen=True)
class LearnerEntry:
    """Where a learner lives: its module and class names (imported lazily), or the classes themselves."""

    module: str
    learner_class: str
    config_class: str
    tabular: bool = False  # constructor takes TabularConfig(num_actions=...) only
    classes: tuple[type, type] | None = None  # set by register_learner: no import needed


_LEARNERS: dict[str, LearnerEntry] = {
    "tabular_q": LearnerEntry("marl.learners.tabular", "TabularQLearning", "TabularConfig", tabular=True),
    "sarsa": LearnerEntry("marl.learners.tabular", "SARSA", "TabularConfig", tabular=True),
    "expected_sarsa": LearnerEntry("marl.learners.tabular", "ExpectedSARSA", "TabularConfig", tabular=True),
    "double_q": LearnerEntry("marl.learners.tabular", "DoubleQLearning", "DoubleQConfig", tabular=True),
    "q_replay": LearnerEntry("marl.learners.tabular", "ReplayQLearning", "ReplayQConfig", tabular=True),
    "n_step_sarsa": LearnerEntry("marl.learners.td_lambda", "NStepSARSA", "NStepSARSAConfig", tabular=True),
    "sarsa_lambda": LearnerEntry("marl.learners.td_lambda", "SARSALambda", "SARSALambdaConfig", tabular=True),
    "retrace": LearnerEntry("marl.learners.retrace", "Retrace", "RetraceConfig", tabular=True),
    "dyna_q": LearnerEntry("marl.learners.dyna", "DynaQ", "DynaQConfig", tabular=True),
    "dyna_q_plus": LearnerEntry("marl.learners.dyna", "DynaQPlus", "DynaQPlusConfig", tabular=True),
    "prioritized_sweeping": LearnerEntry("marl.learners.dyna", "PrioritizedSweeping", "PrioritizedSweepingConfig",
                                         tabular=True),
    "mc_control": LearnerEntry("marl.learners.monte_carlo", "MonteCarloControl", "MonteCarloConfig", tabular=True),
    "mc_off_policy": LearnerEntry("marl.learners.monte_carlo", "OffPolicyMonteCarlo", "OffPolicyMonteCarloConfig",
                                  tabular=True),
    "dqn": LearnerEntry("marl.learners.dqn", "DQN", "DQNConfig"),
    "twin_dqn": LearnerEntry("marl.learners.twin_dqn", "TwinDQN", "TwinDQNConfig"),
    "c51": LearnerEntry("marl.learners.distributional", "C51", "C51Config"),
    "qr_dqn": LearnerEntry("marl.learners.distributional", "QRDQN", "QRDQNConfig"),
    "iqn": LearnerEntry("marl.learners.distributional", "IQN", "IQNConfig"),
    "rainbow": LearnerEntry("marl.learners.distributional", "Rainbow", "RainbowConfig"),
    "r2d2": LearnerEntry("marl.learners.r2d2", "R2D2", "R2D2Config"),
    "nec": LearnerEntry("marl.learners.nec", "NEC", "NECConfig"),
    "nfsp": LearnerEntry("marl.learners.nfsp", "NFSP", "NFSPConfig"),
    "reinforce": LearnerEntry("marl.learners.pg", "Reinforce", "ReinforceConfig"),
    "a2c": LearnerEntry("marl.learners.pg", "A2C", "A2CConfig"),
    "ppo": LearnerEntry("marl.learners.ppo", "PPO", "PPOConfig"),
    "recurrent_ppo": LearnerEntry("marl.learners.recurrent_ppo", "RecurrentPPO", "RecurrentPPOConfig"),
    "trpo": LearnerEntry("marl.learners.trpo", "TRPO", "TRPOConfig"),
    "ddpg": LearnerEntry("marl.learners.ddpg", "DDPG", "DDPGConfig"),
    "td3": LearnerEntry("marl.learners.td3", "TD3", "TD3Config"),
    "sac": LearnerEntry("marl.learners.sac", "SAC", "SACConfig"),
    "mbpo": LearnerEntry("marl.learners.mbpo", "MBPO", "MBPOConfig"),
    "dreamer": LearnerEntry("marl.learners.dreamer", "Dreamer", "DreamerConfig"),
    "intrinsic": LearnerEntry("marl.exploration.intrinsic", "IntrinsicLearner", "IntrinsicConfig"),
    "shaping": LearnerEntry("marl.learners.shaping", "ShapedLearner", "ShapingConfig"),
    "her": LearnerEntry("marl.learners.her", "HindsightLearner", "HERConfig"),
    "bc": LearnerEntry("marl.imitation.bc", "BehaviourCloning", "BCConfig"),
    "gail": LearnerEntry("marl.imitation.gail", "AdversarialImitation", "GAILConfig"),
    "gaifo": LearnerEntry("marl.imitation.gail", "AdversarialImitation", "GAIfOConfig"),
}

# Config fields a tabular config takes from the game rather than from the user.
_TABULAR_DERIVED = ("num_actions",)


def learner_names() -> list[str]:
    """Every registered learner name, available or not."""
    return list(_LEARNERS)


def register_learner(name: str, learner_class: type, config_class: type, *, tabular: bool = False) -> None:
    """Register `learner_class` (built from a `config_class` dataclass) under `name`; replaces an existing entry."""
    if not isinstance(name, str) or not name:
        raise ConfigError(f"a learner name must be a non-empty string, got {name!r}")
    if not dataclasses.is_dataclass(config_class):
        raise ConfigError(f"learner {name!r}: config class {config_class!r} is not a dataclass")
    _LEARNERS[name] = LearnerEntry(
        learner_class.__module__, learner_class.__name__, config_class.__name__, tabular, (learner_class, config_class)
    )


def unregister_learner(name: str) -> None:
    """Remove `name` from the registry (the inverse of `register_learner`)."""
    _LEARNERS.pop(name, None)


def lookup(table: Mapping[str, T], name: Any, what: str, where: str) -> T:
    """``table[name]``; otherwise a ConfigError at `where` listing the choices (and the closest name) of kind `what`."""
    if not isinstance(name, str):
        raise ConfigError(f"{where}: expected str, got {name!r}")
    entry = table.get(name)
    if entry is None:
        close = difflib.get_close_matches(name, list(table), n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"{where}: unknown {what} {name!r} (choose from {', '.join(table)}){hint}")
    return entry


def import_classes(module_name: str, class_names: tuple[str, ...], label: str, where: str) -> tuple[type, ...]:
    """The classes `class_names` of module `module_name`, imported now; `label` (``learner 'ppo'``) names it in errors.

    Only the module itself (or a class in it) missing means "not available"; a missing
    dependency inside it is a broken installation and surfaces as itself.
    """
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name is not None and module_name.startswith(error.name):
            raise ConfigError(f"{where}: {label} is not available ({module_name} is not part of this installation)") from None
        raise
    try:
        return tuple(getattr(module, name) for name in class_names)
    except AttributeError as error:
        raise ConfigError(f"{where}: {label} is not available ({error})") from None


def _entry(name: str, key_path: str = "") -> LearnerEntry:
    """The registry entry of learner `name` (nothing imported); an unknown name raises ConfigError at `key_path`."""
    return lookup(_LEARNERS, name, "learner", f"{key_path}.learner" if key_path else "learner")


def resolve(name: str, key_path: str = "") -> tuple[type, type, LearnerEntry]:
    """``(learner class, config class, entry)`` of learner `name`, importing its module now."""
    entry = _entry(name, key_path)
    if entry.classes is not None:
        return entry.classes[0], entry.classes[1], entry
    where = f"{key_path}.learner" if key_path else "learner"
    learner_class, config_class = import_classes(entry.module, (entry.learner_class, entry.config_class),
                                                 f"learner {name!r}", where)
    return learner_class, config_class, entry


def available_learners() -> list[str]:
    """The registered learners that can be built in this installation."""
    out = []
    for name in _LEARNERS:
        try:
            resolve(name)
        except ConfigError:
            continue
        out.append(name)
    return out


def _mapping(overrides: Any, where: str) -> dict[str, Any]:
    if overrides is None:
        return {}
    if not isinstance(overrides, Mapping):
        raise ConfigError(f"{where}: expected a mapping of keys to values, got {overrides!r}")
    return dict(overrides)


def learner_config(
    name: str, config_overrides: Mapping[str, Any] | None, key_path: str = "", *, num_actions: int | None = None
) -> Any:
    """The config dataclass of learner `name` with `config_overrides` applied and validated.

    For tabular learners `num_actions` fills ``TabularConfig.num_actions`` (None while only
    validating a config file: a placeholder is used, since the game decides it later).
    """
    _, config_class, entry = resolve(name, key_path)
    where = f"{key_path}.learner_config" if key_path else "learner_config"
    overrides = _mapping(config_overrides, where)
    if entry.tabular:
        for derived in _TABULAR_DERIVED:
            if derived in overrides:
                raise ConfigError(f"{where}.{derived}: set from the game's action space; leave it out of the config")
        overrides["num_actions"] = 1 if num_actions is None else int(num_actions)
    return from_dict(config_class, overrides, where)


def wrapper_error(error: ConfigError, section: str) -> ConfigError:
    """A registry error about a wrapper's inner learner, its key paths renamed to the wrapper's keys.

    Wrappers (``intrinsic``, ``shaping``) build their inner learner with key path `section`; the
    registry then names ``<section>.learner`` and ``<section>.learner_config``, which the wrapper's
    config calls ``<section>.inner`` and ``<section>.inner_config``.
    """
    message = str(error)
    for old, new in ((f"{section}.learner_config", f"{section}.inner_config"), (f"{section}.learner", f"{section}.inner")):
        if message.startswith(old):
            return ConfigError(new + message[len(old):])
    return error


def build_inner(section: str, name: str, config_overrides: Mapping[str, Any] | None, observation_space: Any,
                action_space: Any, seed: int) -> Any:
    """A wrapper's inner learner (`build_learner` with key path `section`), its errors named by `wrapper_error`."""
    try:
        return build_learner(name, config_overrides, observation_space, action_space, seed, section)
    except ConfigError as error:
        raise wrapper_error(error, section) from None


def build_learner(
    name: str,
    config_overrides: Mapping[str, Any] | None,
    observation_space: Any,
    action_space: Any,
    seed: int,
    key_path: str = "",
) -> Any:
    """A new Learner `name` for the given spaces, its config built from `config_overrides` (errors name `key_path`)."""
    from gymnasium import spaces

    learner_class, _, entry = resolve(name, key_path)
    where = f"{key_path}.learner" if key_path else "learner"
    if entry.tabular:
        if not isinstance(action_space, spaces.Discrete):
            raise ConfigError(f"{where}: {name} needs a Discrete action space, this game has {action_space}")
        if int(action_space.start) != 0:
            raise ConfigError(f"{where}: {name} needs actions numbered from 0, this game's start at {action_space.start}")
        config = learner_config(name, config_overrides, key_path, num_actions=int(action_space.n))
        return learner_class(config)
    config = learner_config(name, config_overrides, key_path)
    try:
        return learner_class(config, observation_space, action_space, int(seed))
    except ConfigError as error:
        raise ConfigError(
            f"{where}: {name} cannot be built for observation space {observation_space} and action space "
            f"{action_space}: {error}"
        ) from None
