"""Input checks shared by the game models (`games.normal_form`, `games.markov`).

Nested lists of numbers become float64 arrays with an error that says where the data is ragged;
name lists must be distinct non-empty strings; a discrete action must be an integer in range.
Each check raises the error type its caller passes (`PayoffError`, `MarkovGameError`) or
`PolicyError` for actions.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from typing import Any, Callable

import numpy as np

from games.errors import GameOptionError, PolicyError


def is_sequence(value: Any) -> bool:
    """True for a list, a tuple or an array of at least one dimension."""
    if isinstance(value, np.ndarray):
        return value.ndim > 0
    return isinstance(value, (list, tuple))


def is_number(value: Any) -> bool:
    """True for a real number (not a bool) or a 0-d numeric array."""
    if isinstance(value, np.ndarray):
        return value.ndim == 0 and np.issubdtype(value.dtype, np.number)
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _index(prefix: str, path: Sequence[int]) -> str:
    return prefix + "".join(f"[{i}]" for i in path)


def nested_to_array(
    data: Any,
    error: Callable[[str], Exception],
    label: str = "payoffs",
    describe: Callable[[Sequence[int]], str] | None = None,
) -> np.ndarray:
    """Convert a nested list of numbers to a float64 array, raising `error(msg)` where it is ragged.

    The check runs before `np.asarray` because numpy either builds an object array or fails with
    a message that does not say where the data is ragged. `describe(path)` may return the lead-in
    for a ragged element at `path`, such as "player 1's payoffs are ragged".
    """
    if isinstance(data, np.ndarray) and data.dtype != object:
        if not np.issubdtype(data.dtype, np.number) or np.issubdtype(data.dtype, np.complexfloating):
            raise error(f"{label} must be real numbers, got an array of dtype {data.dtype}")
        return np.array(data, dtype=np.float64)
    if is_number(data):
        raise error(f"{label} must be a nested list of numbers, got the single number {data!r}")
    if not is_sequence(data):
        raise error(f"{label} must be a nested list of numbers, got {type(data).__name__}")

    # The shape is read along the first elements; every other element must then agree with it.
    shape: list[int] = []
    node = data
    while is_sequence(node):
        shape.append(len(node))
        if len(node) == 0:
            break
        node = node[0]

    def where(path: Sequence[int]) -> str:
        prefix = describe(path) if describe is not None else None
        return f"{prefix}: " if prefix else f"{label} are ragged: "

    def check(node: Any, path: list[int]) -> None:
        depth = len(path)
        if depth < len(shape):
            if not is_sequence(node):
                if is_number(node):
                    raise error(
                        f"{where(path)}{_index(label, path)} is a number where a list of "
                        f"{shape[depth]} entries was expected"
                    )
                raise error(f"{_index(label, path)} is not a number or a list: {node!r}")
            if len(node) != shape[depth]:
                raise error(
                    f"{where(path)}{_index(label, path)} has {len(node)} {'entry' if len(node) == 1 else 'entries'}, "
                    f"expected {shape[depth]} "
                    f"(as {_index(label, [0] * depth)} has)"
                )
            for i, child in enumerate(node):
                check(child, path + [i])
        else:
            if is_sequence(node):
                raise error(f"{where(path)}{_index(label, path)} is a list where a number was expected")
            if not is_number(node):
                raise error(f"{_index(label, path)} is not a number: {node!r}")

    check(data, [])
    return np.array(data, dtype=np.float64)


def check_names(
    names: Any, expected: int, what: str, error: Callable[[str], Exception]
) -> list[str]:
    """Validate a list of `expected` distinct non-empty strings."""
    if isinstance(names, str) or not is_sequence(names):
        raise error(f"{what} must be a list of {expected} names, got {names!r}")
    names = list(names)
    if len(names) != expected:
        raise error(f"{what} has {len(names)} names, expected {expected}")
    for i, n in enumerate(names):
        if not isinstance(n, str) or not n:
            raise error(f"{what}[{i}] must be a non-empty string, got {n!r}")
    seen: dict[str, int] = {}
    for i, n in enumerate(names):
        if n in seen:
            raise error(f"{what}[{i}] repeats the name {n!r} of {what}[{seen[n]}]")
        seen[n] = i
    return names


def discrete_action(action: Any, agent: str, n: int) -> int:
    """An action as a Python int in range(n), or a PolicyError naming the agent."""
    if isinstance(action, np.ndarray) and action.ndim == 0:
        action = action.item()
    if isinstance(action, bool) or not isinstance(action, numbers.Integral):
        raise PolicyError(f"action of agent {agent!r} must be an integer in [0, {n}), got {action!r}")
    if not 0 <= int(action) < n:
        raise PolicyError(f"action {int(action)} of agent {agent!r} is out of range [0, {n})")
    return int(action)


def check_env_options(name: str, value: Any, render_mode: str | None, render_modes: Sequence[str]) -> int:
    """An env's length option `name` as an int >= 1, after checking `render_mode`; else GameOptionError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise GameOptionError(f"{name} must be an integer, got {value!r}")
    if value < 1:
        raise GameOptionError(f"{name} must be at least 1, got {value}")
    if render_mode is not None and render_mode not in render_modes:
        raise GameOptionError(f"render_mode must be one of {list(render_modes)} or None, got {render_mode!r}")
    return int(value)


def joint_action(
    actions: Mapping[str, Any], agents: Sequence[str], num_actions: Sequence[int], period: str
) -> tuple[int, ...]:
    """Every live agent's discrete action in agent order; PolicyError for a missing, extra or bad one.

    `period` names what every player moves in ("step", "round") for the missing-action message.
    """
    joint = []
    for i, agent in enumerate(agents):
        if agent not in actions:
            raise PolicyError(f"no action for agent {agent!r}; every player moves each {period}")
        joint.append(discrete_action(actions[agent], agent, num_actions[i]))
    extra = sorted(set(actions) - set(agents))
    if extra:
        raise PolicyError(f"actions given for agents that are not playing: {extra}")
    return tuple(joint)
