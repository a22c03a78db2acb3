"""Checks that joint trainers make of a game's agents and spaces: one network shared across agents, or a single agent."""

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


def only_agent(game: GameHandle, trainer: str) -> Any:
    """The one agent of `game`, for a trainer of single-agent games; ConfigError (naming `trainer`) if it has more."""
    if len(game.agents) != 1:
        raise ConfigError(f"train.trainer: {trainer} trains the one agent of a single-agent game; {game.game_id!r} "
                          f"has {len(game.agents)}")
    return game.agents[0]
