"""The multi-agent particle environments (MPE) of MADDPG, served from mpe2.

`MPE_SCENARIOS` describes each scenario (its constructor options and defaults, the number of
agents they give, and the payoff structure) and is what `games.catalog` registers as
``mpe/<name>``. `make_mpe` builds a scenario's parallel env: mpe2's raw scenario behind
`games.mpe_parallel.MPEParallelEnv` (mpe2's ``parallel_env`` without PettingZoo's wrappers).

mpe2 is imported only inside `make_mpe`: the registry imports this module to list games, and
listing must not pay for pygame and the physics engine.

Two things worth knowing about mpe2:

- Episodes end by *truncation* at ``max_cycles`` (unless a scenario's ``terminate_on_success``
  is switched on): learners must bootstrap at the time limit.
- With ``continuous_actions=True`` the action spaces are float32 boxes in [0, 1] and mpe2
  expects float32 arrays; discrete actions are integers (index 1 = -x, 2 = +x, 3 = -y, 4 = +y).
"""

from __future__ import annotations

import importlib
from typing import Any, Callable

from games.errors import GameOptionError, UnknownGameError

# Options common to every scenario, with mpe2's defaults. render_mode and benchmark_data are
# left out on purpose: rendering is not part of a game's identity and benchmark_data changes
# what `info` holds, which no learner here consumes.
_COMMON: dict[str, Any] = {"max_cycles": 25, "continuous_actions": False, "dynamic_rescaling": True}

# Partial-observability options of the scenarios that have them; None means full observability.
_NEIGHBOURS: dict[str, Any] = {"num_agent_neighbors": None, "num_landmark_neighbors": None}


def _fixed(count: int) -> Callable[[dict[str, Any]], int]:
    def players(options: dict[str, Any]) -> int:
        return count

    return players


def _adversary_players(options: dict[str, Any]) -> int:
    # N good agents plus the single adversary.
    return int(options["N"]) + 1


def _team_players(options: dict[str, Any]) -> int:
    return int(options["num_good"]) + int(options["num_adversaries"])


MPE_SCENARIOS: dict[str, dict[str, Any]] = {
    "simple": {
        "description": "one agent moves to a landmark (a single-agent debugging scenario)",
        "api": "parallel",
        "kind": "cooperative",
        "options": dict(_COMMON),
        "players": _fixed(1),
    },
    "simple_spread": {
        "description": "N agents cover N landmarks, shared coverage reward, local collision penalty",
        "api": "parallel",
        "kind": "cooperative",
        "options": {
            "N": 3,
            "local_ratio": 0.5,
            **_COMMON,
            "curriculum": False,
            "terminate_on_success": False,
            **_NEIGHBOURS,
        },
        "players": lambda options: int(options["N"]),
    },
    "simple_adversary": {
        "description": "N good agents hide a target landmark from one adversary that does not know it",
        "api": "parallel",
        "kind": "general-sum",
        "options": {"N": 2, **_COMMON, **_NEIGHBOURS},
        "players": _adversary_players,
    },
    "simple_tag": {
        "description": "predator-prey: slower adversaries chase faster good agents among obstacles",
        "api": "parallel",
        "kind": "general-sum",
        "options": {
            "num_good": 1,
            "num_adversaries": 3,
            "num_obstacles": 2,
            **_COMMON,
            "curriculum": False,
            "terminate_on_success": False,
            **_NEIGHBOURS,
        },
        "players": _team_players,
    },
    "simple_speaker_listener": {
        "description": "a static speaker tells a mute listener which of three landmarks to reach",
        "api": "parallel",
        "kind": "cooperative",
        "options": dict(_COMMON),
        "players": _fixed(2),
    },
    "simple_reference": {
        "description": "two agents, each knowing the other's goal landmark, speak and move",
        "api": "parallel",
        "kind": "cooperative",
        "options": {"local_ratio": 0.5, **_COMMON},
        "players": _fixed(2),
    },
    "simple_push": {
        "description": "a good agent goes to its landmark while an adversary pushes it away",
        "api": "parallel",
        "kind": "general-sum",
        "options": dict(_COMMON),
        "players": _fixed(2),
    },
    "simple_crypto": {
        "description": "Alice sends Bob a bit with a shared key while Eve eavesdrops",
        "api": "parallel",
        "kind": "general-sum",
        "options": dict(_COMMON),
        "players": _fixed(3),
    },
    "simple_world_comm": {
        "description": "simple_tag with food, forests that hide agents and a leader adversary that speaks",
        "api": "parallel",
        "kind": "general-sum",
        "options": {
            "num_good": 2,
            "num_adversaries": 4,
            "num_obstacles": 1,
            "num_food": 2,
            "max_cycles": 25,
            "num_forests": 2,
            "continuous_actions": False,
            "dynamic_rescaling": True,
        },
        "players": _team_players,
    },
}

# mpe2 module versions: speaker_listener is at v4, every other scenario here at v3.
_MODULES: dict[str, str] = {name: f"mpe2.{name}_v3" for name in MPE_SCENARIOS}
_MODULES["simple_speaker_listener"] = "mpe2.simple_speaker_listener_v4"

# Smallest value of each count option for which mpe2 builds a working world. mpe2 itself only
# asserts (or crashes later with an unrelated numpy error), so the limits are checked here.
_MINIMUM: dict[str, int] = {
    "N": 1,
    "max_cycles": 1,
    "num_good": 1,
    "num_adversaries": 1,  # simple_world_comm's leader is an adversary; a tag game needs a chaser
    "num_obstacles": 0,
    "num_food": 1,  # simple_world_comm's good-agent reward takes a min over the food
    "num_forests": 0,
    "num_agent_neighbors": 1,
    "num_landmark_neighbors": 1,
}


def make_mpe(name: str, options: dict[str, Any]) -> Any:
    """The mpe2 ``parallel_env`` of scenario `name` built with `options` (defaults fill the rest).

    Continuous-action scenarios (``continuous_actions=True``) expect float32 action arrays in
    [0, 1]; pass ``np.float32`` arrays, not float64.
    """
    if name not in MPE_SCENARIOS:
        valid = ", ".join(sorted(MPE_SCENARIOS))
        raise UnknownGameError(f"unknown MPE scenario {name!r} (valid: {valid})")
    kwargs = _checked_options(name, options)
    module = importlib.import_module(_MODULES[name])
    from games.mpe_parallel import MPEParallelEnv

    return MPEParallelEnv(module.raw_env(render_mode=None, **kwargs))


def _checked_options(name: str, options: dict[str, Any]) -> dict[str, Any]:
    defaults = MPE_SCENARIOS[name]["options"]
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        valid = ", ".join(sorted(defaults))
        raise GameOptionError(f"MPE scenario {name!r} has no option {unknown[0]!r} (valid options: {valid})")
    resolved = {**defaults, **options}
    for key, value in resolved.items():
        default = defaults[key]
        if default is None:
            resolved[key] = _optional_count(name, key, value)
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise GameOptionError(f"option {key!r} of MPE scenario {name!r} must be bool, got {value!r}")
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise GameOptionError(f"option {key!r} of MPE scenario {name!r} must be int, got {value!r}")
            if value < _MINIMUM[key]:
                raise GameOptionError(
                    f"option {key!r} of MPE scenario {name!r} must be >= {_MINIMUM[key]}, got {value}"
                )
        elif isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise GameOptionError(
                    f"option {key!r} of MPE scenario {name!r} must be float, got {value!r}"
                )
            # local_ratio is the only float option: a convex weight between local and global reward.
            if not 0.0 <= float(value) <= 1.0:
                raise GameOptionError(
                    f"option {key!r} of MPE scenario {name!r} must be in [0, 1], got {value}"
                )
            resolved[key] = float(value)
    return resolved


def _optional_count(name: str, key: str, value: Any) -> int | None:
    # A query string cannot spell None, so the word "none" stands for it.
    if value is None or (isinstance(value, str) and value.strip().lower() == "none"):
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < _MINIMUM[key]:
        raise GameOptionError(
            f"option {key!r} of MPE scenario {name!r} must be None or an int >= {_MINIMUM[key]}, got {value!r}"
        )
    return value
