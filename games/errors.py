"""Typed errors of the game layer; the CLI turns any `GameError` into one line and exit 2."""

from __future__ import annotations


class GameError(ValueError):
    """Base class of every error caused by bad input to marl (the CLI reports these in one line)."""


class UnknownGameError(GameError):
    """A game id that is not in the registry."""


class GameOptionError(GameError):
    """An option that a game does not accept, or a value of the wrong type."""


class PayoffError(GameError):
    """Payoff data that does not describe a normal-form game (ragged, NaN, empty, ...)."""


class MarkovGameError(GameError):
    """A tabular Markov game whose arrays are inconsistent (shapes, probabilities, rewards)."""


class PolicyError(GameError):
    """A policy or profile that does not fit the game it is evaluated on."""


class SolverError(GameError):
    """A solver that does not apply to the game it was given, or an unknown method."""
