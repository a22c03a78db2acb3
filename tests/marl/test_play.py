"""Whole episodes with fixed policies (marl.play), search policies included."""

from __future__ import annotations

import games
from marl.play import play_episodes


class _FirstLegalSearch:
    """Decides from the game state, as AlphaZero's search does: the lowest legal action."""

    def act_state(self, state, rng) -> int:
        return int(state.legal_actions()[0])


def test_search_policies_decide_from_the_game_state_in_turn_based_games() -> None:
    env = games.make("openspiel/tic_tac_toe")
    policies = {agent: _FirstLegalSearch() for agent in env.possible_agents}
    stats = play_episodes(env, policies, episodes=3, seed=0)
    # Cells 0..6 in turn: the first player holds 0, 2, 4, 6 and wins on the 2-4-6 diagonal at move 7.
    assert stats.lengths == [7, 7, 7]
    first, second = env.possible_agents
    assert stats.returns[first] == [1.0, 1.0, 1.0] and stats.returns[second] == [-1.0, -1.0, -1.0]


def test_opening_moves_are_uniform_and_the_policies_play_from_there() -> None:
    env = games.make("openspiel/tic_tac_toe")
    policies = {agent: _FirstLegalSearch() for agent in env.possible_agents}
    stats = play_episodes(env, policies, episodes=20, seed=0, opening_moves=2)
    assert len(set(zip(stats.lengths, stats.returns[env.possible_agents[0]]))) > 1  # the openings differ
    assert all(5 <= length <= 9 for length in stats.lengths)


def test_a_search_policy_in_a_game_without_a_state_is_refused_in_one_line() -> None:
    import pytest

    from marl.errors import MarlError

    env = games.make("classic/tictactoe")
    policies = {agent: _FirstLegalSearch() for agent in env.possible_agents}
    with pytest.raises(MarlError, match="searches from a game state"):
        play_episodes(env, policies, episodes=1, seed=0)
