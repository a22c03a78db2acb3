"""Typed errors of the league layer; as `games.errors.GameError`s the CLI reports them in one line, exit 2."""

from __future__ import annotations

from games.errors import GameError
from marl.errors import ConfigError


class LeagueError(GameError):
    """Bad input to a league: a config, a league directory, a population or a payoff table."""


class LeagueConfigError(LeagueError, ConfigError):
    """A league config with an unknown key, a wrong type or a value out of range (message names the key path)."""


class LeagueStateError(LeagueError):
    """A directory that is not a league, or whose saved state is missing, truncated or corrupt."""
