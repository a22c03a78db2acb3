"""Checks that the joint trainers sharing one network across agents make of a game's spaces."""

from __future__ import annotations

from typing import Any

from marl.core import GameHandle
from marl.errors import ConfigError


def shared_spaces(game: GameHandle, trainer: str, network: str, key: str = "train.trainer") -> tuple[Any, Any]:
    """The (observation, action) space every agent of `game` has; ConfigError if two agents differ.

    `trainer` and `network` name who shares what in the message ("mappo shares one actor"),
    `key` the config key that asks for the sharing.
    """
    agents = list(game.agents)
    first = agents[0]
    for agent in agents[1:]:
        if game.observation_spaces[agent] != game.observation_spaces[first] or game.action_spaces[agent] != game.action_spaces[first]:
            raise ConfigError(
                f"{key}: {trainer} shares {network}, but {agent} and {first} have different observation or "
                "action spaces"
            )
    return game.observation_spaces[first], game.action_spaces[first]
