"""Fixtures the games tests share: the two-player poker games (loaded once per session)."""

from __future__ import annotations

import pyspiel
import pytest

from games.openspiel_env import load_game


@pytest.fixture(scope="session")
def kuhn() -> pyspiel.Game:
    """Two-player Kuhn poker."""
    return load_game("kuhn_poker")


@pytest.fixture(scope="session")
def leduc() -> pyspiel.Game:
    """Two-player Leduc poker."""
    return load_game("leduc_poker")
