"""Games as the learning layer sees them: a registry game's handle, fresh copies of it, seeds.

`game_handle` is the one place that turns a registry id (``openspiel/kuhn_poker?players=3``)
and options into a `marl.core.GameHandle`: it builds one probe copy to read the agents and
their spaces, and hands out `make_game` bound to the id and options as the factory of fresh
copies (a `functools.partial`, so it pickles and Ray actors can build their own copies).
"""

from __future__ import annotations

import functools
from typing import Any, Mapping

import numpy as np

from marl.core import GameHandle
from marl.errors import ConfigError

__all__ = ["flat_obs_space", "game_handle", "make_game", "seed_int"]


def make_game(game_id: str, options: Mapping[str, Any]) -> Any:
    """A fresh copy of registered game `game_id` with `options` (a picklable env factory with functools.partial)."""
    import games

    return games.make(game_id, **options)


def game_handle(game: str, options: Mapping[str, Any] | None = None) -> GameHandle:
    """The handle of registered game `game` (an id, with or without ``?key=value`` options) under `options`.

    Options given in both places take their value from `options`. Unknown games and bad options
    raise `games.errors.GameError`.
    """
    import games

    bare, query = games.parse_id(game)
    merged: dict[str, Any] = {**query, **dict(options or {})}
    kind = games.spec(bare).kind
    probe = games.make(bare, **merged)
    try:
        agents = tuple(probe.possible_agents)
        observation_spaces = {a: probe.observation_space(a) for a in agents}
        action_spaces = {a: probe.action_space(a) for a in agents}
    finally:
        probe.close()
    factory = functools.partial(make_game, bare, dict(merged))
    return GameHandle(bare, merged, factory, agents, observation_spaces, action_spaces, kind)


def flat_obs_space(space: Any, extra: int) -> Any:
    """The Box an id-appended observation lives in: the flattened observation plus `extra` one-hot entries."""
    from gymnasium import spaces

    if isinstance(space, spaces.Dict) and "observation" in space.spaces:
        space = space.spaces["observation"]
    if isinstance(space, spaces.Discrete):
        size = 1  # flattened, a Discrete observation is its index
    elif space.shape is not None:
        size = int(np.prod(space.shape))
    else:
        raise ConfigError(f"train.parameter_sharing: cannot append agent ids to observations from {space}")
    return spaces.Box(low=-np.inf, high=np.inf, shape=(size + extra,), dtype=np.float32)


def seed_int(*entropy: int) -> int:
    """A 32-bit seed drawn from ``SeedSequence(entropy)``: one independent stream per tuple of integers."""
    return int(np.random.SeedSequence(list(entropy)).generate_state(1)[0])
