"""Every registered game: PettingZoo API and seed tests, and marl's own contract (`check_game`)."""

from __future__ import annotations

import importlib.util

import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test

import games
from games.check import GameContractError, check_game

# vmas/* (the optional vmas extra) have their own contract tests with short horizons in
# tests/games/test_vmas.py: a one-copy VMAS step costs up to ~0.3 s (road_traffic), so full
# episodes of all 30 scenarios here would take minutes, and fail without vmas.
# bsuite/* (the optional bsuite extra) are checked here when bsuite is installed (the test command
# installs it) and in tests/games/test_bsuite_env.py, which skips without it; so are the MiniGrid
# tasks (the minigrid extra; tests/games/test_minigrid.py).
_LEFT_OUT = (
    ("vmas/",)
    + (() if importlib.util.find_spec("bsuite") else ("bsuite/",))
    + (() if importlib.util.find_spec("minigrid") else ("gym/MiniGrid-",))
)
GAME_IDS = [s.id for s in games.list_games() if not s.id.startswith(_LEFT_OUT)]
# Game variants with non-default options that the contract must hold for too.
VARIANTS = [
    ("openspiel/kuhn_poker", {"players": 3}),
    ("mpe/simple_spread", {"N": 4, "max_cycles": 10}),
    ("mpe/simple_spread", {"continuous_actions": True, "max_cycles": 5}),
    ("switch_riddle", {"n": 4}),
    ("matrix/prisoners_dilemma", {"rounds": 5}),
]


def test_registry_is_not_empty() -> None:
    assert len(GAME_IDS) >= 30
    for family in ("matrix/", "markov/", "openspiel/", "mpe/", "classic/", "switch_riddle"):
        assert any(i.startswith(family) for i in GAME_IDS), family


@pytest.mark.parametrize("game_id", GAME_IDS)
def test_pettingzoo_api(game_id: str) -> None:
    spec = games.spec(game_id)
    if spec.api == "parallel":
        parallel_api_test(games.make(game_id), num_cycles=30)
        parallel_seed_test(lambda: games.make(game_id), num_cycles=20)
    else:
        api_test(games.make(game_id), num_cycles=30)
        seed_test(lambda: games.make(game_id), num_cycles=20)


@pytest.mark.parametrize("game_id", GAME_IDS)
def test_marl_contract(game_id: str) -> None:
    check_game(game_id, episodes=2, seed=3)


@pytest.mark.parametrize(("game_id", "options"), VARIANTS, ids=[f"{g}-{o}" for g, o in VARIANTS])
def test_marl_contract_variants(game_id: str, options: dict) -> None:
    check_game(game_id, episodes=2, seed=5, **options)


def test_query_string_options_equal_keyword_options() -> None:
    a = games.make("openspiel/kuhn_poker?players=3")
    b = games.make("openspiel/kuhn_poker", players=3)
    assert a.possible_agents == b.possible_agents == ["player_0", "player_1", "player_2"]


def test_unknown_game_suggests_close_ids() -> None:
    with pytest.raises(games.UnknownGameError, match="openspiel/kuhn_poker"):
        games.spec("openspiel/kuhn_pokr")
    with pytest.raises(games.UnknownGameError, match="matrix/rps"):
        games.spec("rps")


def test_unknown_and_mistyped_options_are_rejected() -> None:
    with pytest.raises(games.GameOptionError, match="rounds"):
        games.make("matrix/rps", round=3)
    with pytest.raises(games.GameOptionError, match="must be int"):
        games.make("matrix/rps", rounds="three")


def test_spec_metadata() -> None:
    assert games.spec("openspiel/kuhn_poker").players(players=3) == 3
    assert not games.spec("openspiel/kuhn_poker").simultaneous
    assert games.spec("openspiel/goofspiel").simultaneous
    assert games.spec("mpe/simple_spread").kind == "cooperative"
    assert games.spec("markov/soccer").exact_model == "markov"
    assert games.spec("switch_riddle").players(n=5) == 5


def test_contract_catches_a_lying_spec(monkeypatch: pytest.MonkeyPatch) -> None:
    from dataclasses import replace

    from games import registry

    honest = registry.spec
    lying = replace(honest("matrix/rps"), players_fn=lambda options: 3)
    monkeypatch.setattr(registry, "spec", lambda game_id: lying if game_id == "matrix/rps" else honest(game_id))
    with pytest.raises(GameContractError, match="3 players"):
        check_game("matrix/rps")
