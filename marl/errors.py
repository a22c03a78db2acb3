"""Typed errors of the learning layer; every one is a `games.errors.GameError`, so the CLI reports it in one line."""

from __future__ import annotations

from games.errors import GameError


class MarlError(GameError):
    """Base class of every error the learning layer raises for bad input."""


class ConfigError(MarlError):
    """A learner, buffer or collector configured with values it cannot work with."""


class CheckpointError(MarlError):
    """A checkpoint that is missing, truncated, corrupt, or does not fit what loads it."""
