"""games.mdp: the exact MDPs of gymnasium's toy-text tasks against the environments themselves."""

from __future__ import annotations

import functools

import gymnasium
import numpy as np
import pytest
from gymnasium.envs.toy_text import blackjack as gym_blackjack
from pettingzoo.test import parallel_api_test

import games
from games import mdp
from games.errors import GameOptionError, MarkovGameError
from games.markov_model import MarkovGame
from games.gym_env import AGENT
from games.mdp_solvers import exact_policy_evaluation, value_iteration


def _table_arrays(table: dict, num_states: int, num_actions: int) -> tuple[np.ndarray, np.ndarray]:
    """p(s'|s, a) and r(s, a) summed straight from a gymnasium table P[s][a] = [(prob, s', reward, done)]."""
    p = np.zeros((num_states, num_actions, num_states))
    r = np.zeros((num_states, num_actions))
    for s in range(num_states):
        for a in range(num_actions):
            for prob, nxt, reward, _ in table[s][a]:
                p[s, a, nxt] += prob
                r[s, a] += prob * reward
    return p, r


CASES = [
    ("FrozenLake-v1", {"map_name": "4x4", "is_slippery": True}, lambda: mdp.frozen_lake("4x4", True)),
    ("FrozenLake-v1", {"map_name": "8x8", "is_slippery": True}, lambda: mdp.frozen_lake("8x8", True)),
    ("FrozenLake-v1", {"map_name": "4x4", "is_slippery": False}, lambda: mdp.frozen_lake("4x4", False)),
    ("CliffWalking-v1", {}, mdp.cliff_walking),
    ("CliffWalking-v1", {"is_slippery": True}, lambda: mdp.cliff_walking(is_slippery=True)),
    ("Taxi-v3", {}, mdp.taxi),
    ("Taxi-v3", {"is_rainy": True}, lambda: mdp.taxi(is_rainy=True)),
]


@pytest.mark.parametrize(("env_id", "kwargs", "build"), CASES, ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_every_live_transition_and_reward_is_gymnasiums(env_id: str, kwargs: dict, build) -> None:
    env = gymnasium.make(env_id, **kwargs).unwrapped
    game = build()
    S, A = env.observation_space.n, env.action_space.n
    assert (game.num_players, game.num_states, game.num_actions) == (1, S, (A,))
    p, r = _table_arrays(env.P, S, A)
    live = ~game.terminal
    np.testing.assert_allclose(game.transitions[live], p[live], rtol=0, atol=1e-15)
    np.testing.assert_allclose(game.rewards[0][live], r[live], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(game.initial, env.initial_state_distrib)
    # Terminal states absorb and pay nothing; every step that gymnasium ends enters one.
    for s in np.flatnonzero(game.terminal):
        assert np.all(game.transitions[s, :, s] == 1.0) and np.all(game.rewards[0, s] == 0.0)
    for s in np.flatnonzero(live):
        for a in range(A):
            for _, nxt, _, done in env.P[s][a]:
                assert done == bool(game.terminal[nxt])


def test_frozen_lake_terminal_cells_and_a_slippery_step_by_hand() -> None:
    game = mdp.frozen_lake("4x4")
    # The 4x4 map SFFF / FHFH / FFFH / HFFG: holes 5, 7, 11, 12 and the goal 15 end the episode.
    assert np.flatnonzero(game.terminal).tolist() == [5, 7, 11, 12, 15]
    assert game.state_names[0] == "r0c0 S" and game.state_names[5] == "r1c1 H" and game.state_names[15] == "r3c3 G"
    # From the corner, "left" slips to up or down with 1/3 each: up and left bump the walls (stay), down is cell 4.
    assert game.transitions[0, 0, 0] == pytest.approx(2 / 3) and game.transitions[0, 0, 4] == pytest.approx(1 / 3)
    # Only entering the goal pays, and only cell 14 is a live neighbour of it (11 above it is a hole):
    # "right" goes there with 1/3, and "down" and "up" slip right with 1/3; "left" never does.
    paying = {tuple(int(i) for i in x) for x in np.argwhere(game.rewards[0] != 0)}
    assert paying == {(14, 2), (14, 1), (14, 3)}
    assert game.rewards[0, 14].tolist() == pytest.approx([0.0, 1 / 3, 1 / 3, 1 / 3], abs=1e-15)


def test_cliff_walking_cliff_returns_to_start() -> None:
    game = mdp.cliff_walking()
    start, goal = 36, 47
    assert np.flatnonzero(game.terminal).tolist() == [goal] and game.initial[start] == 1.0
    # Stepping down from row 2 over the cliff (columns 1..10), or right from the start, costs −100 and lands on the start.
    reachable = mdp.reachable_states(game)
    falls = {tuple(int(i) for i in x) for x in np.argwhere(game.rewards[0] == -100.0) if reachable[x[0]]}
    assert falls == {(24 + c, 2) for c in range(1, 11)} | {(start, 1)}
    for s, a in falls:
        assert game.transitions[s, a, start] == 1.0
    # The cliff cells themselves are never occupied.
    assert np.flatnonzero(~reachable).tolist() == list(range(37, 47))
    assert [game.state_names[s][-1] for s in (36, 37, 46, 47, 0)] == ["S", "C", "C", "G", "."]


def test_taxi_terminal_states_and_a_delivery_by_hand() -> None:
    env = gymnasium.make("Taxi-v3").unwrapped
    game = mdp.taxi()
    delivered = [s for s in range(500) if (lambda d: d[2] == d[3])(list(env.decode(s)))]
    assert np.flatnonzero(game.terminal).tolist() == delivered and len(delivered) == 100
    # Taxi at R (0,0) with the passenger there, bound for G (0,4): pickup (−1), 8 moves around the wall
    # between columns 1 and 2 of the top rows (−8), dropoff (+20): V* = 11 undiscounted.
    state = env.encode(0, 0, 0, 1)
    assert value_iteration(game).values[state] == pytest.approx(11.0, abs=1e-12)


@pytest.mark.parametrize("is_rainy", [False, True])
def test_taxi_optimum_needs_no_action_outside_gymnasiums_action_mask(is_rainy: bool) -> None:
    """marl passes Taxi's info action_mask to learners: the best masked-in action is as good as the best of all six."""
    env = gymnasium.make("Taxi-v3", is_rainy=is_rainy).unwrapped
    game = mdp.taxi(is_rainy=is_rainy)
    solution = value_iteration(game, 1e-12)
    for s in np.flatnonzero(mdp.reachable_states(game) & ~game.terminal):
        mask = env.action_mask(int(s)).astype(bool)
        assert solution.q[s][mask].max() == pytest.approx(solution.values[s], abs=1e-9), game.state_names[s]


def test_a_step_that_ends_the_episode_must_depend_on_the_state_entered() -> None:
    table = {0: {0: [(0.5, 1, 1.0, True), (0.5, 1, 0.0, False)]}, 1: {0: [(1.0, 1, 0.0, True)]}}
    with pytest.raises(MarkovGameError, match="termination must depend on the state entered"):
        mdp.from_transition_table(table, [1.0, 0.0])
    ok = {0: {0: [(0.5, 1, 1.0, True), (0.25, 0, 2.0, False), (0.25, 0, 0.0, False)]}, 1: {0: [(1.0, 1, 0.0, True)]}}
    game = mdp.from_transition_table(ok, [1.0, 0.0], gamma=0.5)
    assert game.transitions[0, 0].tolist() == [0.5, 0.5] and game.rewards[0, 0, 0] == 1.0  # 0.5·1 + 0.25·2
    assert game.terminal.tolist() == [False, True] and game.gamma == 0.5


# --- blackjack ---------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def _gym_dealer(showing: int) -> dict[object, float]:
    """P(dealer's final score) by gymnasium's own rule `while sum_hand(dealer) < 17: hit`, by exact enumeration."""
    probabilities = {c: (4 if c == 10 else 1) / 13 for c in range(1, 11)}
    out: dict[object, float] = {}

    def play(hand: list[int], p: float) -> None:
        if gym_blackjack.sum_hand(hand) < 17:
            for card, q in probabilities.items():
                play(hand + [card], p * q)
            return
        key = "bust" if gym_blackjack.is_bust(hand) else gym_blackjack.sum_hand(hand)
        out[key] = out.get(key, 0.0) + p

    for hidden, q in probabilities.items():
        play([showing, hidden], q)
    return out


@pytest.mark.parametrize("showing", range(1, 11))
def test_dealer_outcomes_match_gymnasiums_dealer_rule(showing: int) -> None:
    finals, natural = mdp.dealer_outcomes(showing)
    expected = _gym_dealer(showing)
    assert finals.tolist() == pytest.approx([expected.get(t, 0.0) for t in range(17, 22)] + [expected["bust"]], abs=1e-14)
    assert natural == pytest.approx({1: 4 / 13, 10: 1 / 13}.get(showing, 0.0), abs=1e-15)


def _hands() -> list[tuple[list[int], bool]]:
    """Two-or-more-card hands for every decision state, several per state where the cards can differ."""
    hands = [([1, 10], True)]
    for total in range(4, 22):
        hands.append(([2, total - 2] if total <= 11 else [10, total - 10] if total <= 20 else [10, 9, 2], False))
        if total >= 13:
            hands.append(([1, 9, total - 10] if total - 10 <= 10 else [1, 10, total - 11], False))  # a spent ace
    for total in range(12, 22):
        hands.append(([1, total - 11] if total < 21 else [1, 5, 5], False))
        if total >= 14:
            hands.append(([1, 2, total - 13], False))
    return hands


def test_blackjack_transitions_follow_gymnasiums_scoring_of_real_hands() -> None:
    """Each decision state's hit and stick outcomes, derived from hands scored by gymnasium's own functions."""
    game = mdp.blackjack()
    probabilities = {c: (4 if c == 10 else 1) / 13 for c in range(1, 11)}
    seen = set()
    for hand, natural in _hands():
        total, ace = gym_blackjack._hand_sum_and_usable_ace(hand)
        assert natural == gym_blackjack.is_natural(hand)
        for dealer in range(1, 11):
            s = mdp.blackjack_state(total, dealer, bool(ace), natural)
            seen.add(s)
            hit = np.zeros(game.num_states)
            for card, p in probabilities.items():
                after = hand + [card]
                if gym_blackjack.is_bust(after):
                    hit[mdp.BLACKJACK_LOSE] += p
                else:
                    after_total, after_ace = gym_blackjack._hand_sum_and_usable_ace(after)
                    hit[mdp.blackjack_state(after_total, dealer, bool(after_ace))] += p
            np.testing.assert_allclose(game.transitions[s, 1], hit, rtol=0, atol=1e-15)
            assert game.rewards[0, s, 1] == pytest.approx(-hit[mdp.BLACKJACK_LOSE], abs=1e-15)
            # Stick: gymnasium's reward cmp(score(player), score(dealer)), a natural winning unless the dealer has one.
            stick = {1.0: 0.0, 0.0: 0.0, -1.0: 0.0}
            for final, p in _gym_dealer(dealer).items():
                stick[gym_blackjack.cmp(gym_blackjack.score(hand), 0 if final == "bust" else final)] += p
            if natural:
                dealer_natural = {1: 4 / 13, 10: 1 / 13}.get(dealer, 0.0)
                stick = {1.0: 1.0 - dealer_natural, 0.0: dealer_natural, -1.0: 0.0}
            outcome = game.transitions[s, 0, [mdp.BLACKJACK_WIN, mdp.BLACKJACK_DRAW, mdp.BLACKJACK_LOSE]]
            assert outcome.tolist() == pytest.approx([stick[1.0], stick[0.0], stick[-1.0]], abs=1e-14)
    assert seen == set(range(290))  # every decision state was checked


def test_blackjack_initial_distribution_by_hand() -> None:
    game = mdp.blackjack()
    assert game.initial.sum() == pytest.approx(1.0) and game.initial[~game.terminal].sum() == pytest.approx(1.0)
    # A natural: ace then ten-card or ten-card then ace, 2·(1/13)(4/13), for each dealer card with its own weight.
    assert sum(game.initial[mdp.blackjack_state(21, d, True, True)] for d in range(1, 11)) == pytest.approx(8 / 169)
    # Hard 4 is only 2+2; hard 21 and soft 21 without a natural need three cards, so they never start an episode.
    assert sum(game.initial[mdp.blackjack_state(4, d, False)] for d in range(1, 11)) == pytest.approx(1 / 169)
    assert all(game.initial[mdp.blackjack_state(21, d, a)] == 0.0 for d in range(1, 11) for a in (False, True))


def _absorption(game, policy: np.ndarray, steps: int = 30) -> np.ndarray:
    """P(the episode ends in each state) under `policy` [S, A] from the initial distribution."""
    chain = np.einsum("sa,sat->st", policy, game.transitions)
    distribution = np.asarray(game.initial)
    for _ in range(steps):  # a blackjack episode takes at most 11 steps (player cards 2+2+..)
        distribution = distribution @ chain
    return distribution


def test_blackjack_exact_value_matches_gymnasium_monte_carlo() -> None:
    """Example 5.1's policy (stick on 20 or 21) played in gymnasium's own env against the exact model.

    20,000 episodes of returns in {-1, 0, 1}: the mean's standard error is sqrt(Var / n) ≈ 0.0065 with the
    exact variance; each outcome frequency's is sqrt(p (1 − p) / n) ≤ 0.0036. Bounds of 4.5 standard
    errors (a false alarm once in ~150,000 seeds; the seed is fixed). The exact transitions themselves are
    checked against gymnasium's scoring in the test above; this one checks the model end to end against
    the environment's own step().
    """
    game = mdp.blackjack()
    policy = np.zeros((game.num_states, 2))
    for s, name in enumerate(game.state_names[:290]):
        sticks = name.startswith("natural") or int(name.split()[1].rstrip(",")) >= 20
        policy[s, 0 if sticks else 1] = 1.0
    policy[290:] = 0.5
    exact = exact_policy_evaluation(game, policy).value(game.initial)
    ends = _absorption(game, policy)
    win, draw, lose = ends[mdp.BLACKJACK_WIN], ends[mdp.BLACKJACK_DRAW], ends[mdp.BLACKJACK_LOSE]
    assert win + draw + lose == pytest.approx(1.0, abs=1e-12) and win - lose == pytest.approx(exact, abs=1e-12)
    env = gymnasium.make("Blackjack-v1", sab=True).unwrapped
    env.reset(seed=2024)
    n = 20_000
    returns = np.empty(n)
    for i in range(n):
        (total, dealer, ace), _ = env.reset()
        natural = gym_blackjack.is_natural(env.player)
        done, reward = False, 0.0
        while not done:
            action = int(np.argmax(policy[mdp.blackjack_state(total, dealer, ace, natural)]))
            (total, dealer, ace), reward, done, _, _ = env.step(action)
            natural = False
        returns[i] = reward
    standard_error = np.sqrt((win + lose - exact**2) / n)
    assert abs(returns.mean() - exact) < 4.5 * standard_error, (returns.mean(), exact)
    for value, p in ((1.0, win), (0.0, draw), (-1.0, lose)):
        assert abs(np.mean(returns == value) - p) < 4.5 * np.sqrt(p * (1 - p) / n), (value, p)


def test_blackjack_example_5_4_state_value() -> None:
    """Sutton & Barto, Example 5.4: under "stick only on 20 or 21" the state (usable ace, sum 13, dealer 2) is worth
    about −0.27726, from 10^8 episodes (standard error about 0.9 / 10^4); the exact value lies within 2e-4 of it."""
    game = mdp.blackjack()
    policy = np.full((game.num_states, 2), 0.5)
    for s, name in enumerate(game.state_names[:290]):
        sticks = name.startswith("natural") or int(name.split()[1].rstrip(",")) >= 20
        policy[s] = (1.0, 0.0) if sticks else (0.0, 1.0)
    value = exact_policy_evaluation(game, policy).values[mdp.blackjack_state(13, 2, True)]
    assert value == pytest.approx(-0.27726, abs=2e-4)


def test_blackjack_state_index_and_errors() -> None:
    assert mdp.blackjack_state(4, 1, False) == 0 and mdp.blackjack_state(21, 10, False) == 179
    assert mdp.blackjack_state(12, 1, True) == 180 and mdp.blackjack_state(21, 10, True) == 279
    assert mdp.blackjack_state(21, 1, True, natural=True) == 280
    game = mdp.blackjack()
    assert game.state_names[mdp.blackjack_state(13, 2, False)] == "hard 13, dealer 2"
    assert game.state_names[mdp.blackjack_state(18, 1, True)] == "soft 18, dealer A"
    assert mdp.is_blackjack(game) and not mdp.is_blackjack(mdp.taxi())
    for args in ((22, 5, False), (3, 5, False), (11, 5, True), (20, 0, False), (20, 11, False)):
        with pytest.raises(MarkovGameError):
            mdp.blackjack_state(*args)
    with pytest.raises(MarkovGameError, match="a natural"):
        mdp.blackjack_state(20, 5, True, natural=True)


def test_gym_blackjack_observations_are_int_vectors_the_model_indexes() -> None:
    env = games.make("gym/Blackjack-v1")
    space = env.observation_space(AGENT)
    assert isinstance(space, gymnasium.spaces.MultiDiscrete) and space.nvec.tolist() == [32, 11, 2]
    parallel_api_test(env, num_cycles=30)
    env.action_space(AGENT).seed(0)
    for episode in range(200):
        observations, _ = env.reset(seed=episode)
        while env.agents:
            observation = observations[AGENT]
            assert observation.dtype == np.int64 and space.contains(observation)
            mdp.blackjack_state(*observation)  # every decision observation is a state of the model
            observations, *_ = env.step({AGENT: env.action_space(AGENT).sample()})


# --- the registry --------------------------------------------------------------------------------------


def test_registered_gym_games_declare_their_exact_models() -> None:
    for game_id in ("gym/FrozenLake-v1", "gym/CliffWalking-v1", "gym/Taxi-v3", "gym/Blackjack-v1"):
        assert games.spec(game_id).exact_model == "markov"
        assert games.model(game_id).num_players == 1
    assert games.spec("gym/CartPole-v1").exact_model == "none"
    assert games.model("gym/FrozenLake-v1?map_name=8x8").num_states == 64
    assert games.model("gym/FrozenLake-v1", is_slippery=False).transitions[0, 0, 0] == 1.0
    # The TimeLimit is a truncation, so it does not change the model.
    assert np.array_equal(games.model("gym/Taxi-v3", max_episode_steps=5).transitions, mdp.taxi().transitions)
    assert games.model("gym/CliffWalking-v1").name == "CliffWalking-v1" and games.model("gym/Blackjack-v1").gamma == 1.0


@pytest.mark.parametrize(
    ("game_id", "needle"),
    [
        ("gym/Taxi-v3?fickle_passenger=true", "game 'gym/Taxi-v3': option 'fickle_passenger' has no exact model"),
        ("gym/Blackjack-v1?sab=false", "game 'gym/Blackjack-v1': option 'sab' must be true"),
        ("gym/FrozenLake-v1?map_name=5x5", "game 'gym/FrozenLake-v1': option 'map_name' must be one of 4x4, 8x8"),
    ],
)
def test_options_without_an_exact_model_are_refused_by_name(game_id: str, needle: str) -> None:
    with pytest.raises(GameOptionError) as raised:
        games.model(game_id)
    assert needle in str(raised.value)


def test_with_gamma_keeps_the_arrays() -> None:
    game = mdp.cliff_walking()
    other = mdp.with_gamma(game, 0.9)
    assert other.gamma == 0.9 and game.gamma == 1.0
    assert other.transitions is game.transitions and other.rewards is game.rewards
    assert other.state_names == game.state_names and other.action_names == game.action_names


def test_grid_layout_reads_state_names() -> None:
    layout = mdp.grid_layout(mdp.frozen_lake("8x8"))
    assert layout is not None and (layout.rows, layout.cols) == (8, 8)
    assert layout.cells[7][7] == 63 and layout.letters[7][7] == "G" and layout.letters[0][0] == "S"
    cliff = mdp.grid_layout(mdp.cliff_walking())
    assert cliff is not None and (cliff.rows, cliff.cols) == (4, 12) and "".join(cliff.letters[3]) == "SCCCCCCCCCCG"
    assert mdp.grid_layout(mdp.blackjack()) is None and mdp.grid_layout(mdp.taxi()) is None


def test_river_swim_is_strehl_and_littmans_chain():
    from games.mdp import river_swim

    game = river_swim(states=6)
    P, R = game.transitions, game.rewards[0]
    np.testing.assert_allclose(P.sum(axis=-1), 1.0)
    np.testing.assert_array_equal(P[:, 0].argmax(axis=-1), [0, 0, 1, 2, 3, 4])  # left: one cell down the current
    np.testing.assert_allclose(P[0, 1, :2], [0.4, 0.6])
    np.testing.assert_allclose(P[3, 1, 2:5], [0.05, 0.6, 0.35])
    np.testing.assert_allclose(P[5, 1, 4:], [0.4, 0.6])
    assert R[0, 0] == 0.005 and R[5, 1] == 1.0 and np.count_nonzero(R) == 2
    assert not game.terminal.any() and game.initial[0] == 1.0
    assert games.model("markov/riverswim?states=8").num_states == 8
    with pytest.raises(GameOptionError):
        river_swim(states=1)


def test_potential_shaping_keeps_the_optimal_policy_and_other_bonuses_need_not():
    from games.mdp_solvers import value_iteration

    game = mdp.with_gamma(mdp.cliff_walking(), 0.9)
    hard = value_iteration(game, theta=1e-12)
    live = ~hard.terminal
    rng = np.random.default_rng(0)
    for _ in range(5):
        phi = rng.normal(0.0, 10.0, game.num_states)
        solution = value_iteration(mdp.shaped(game, phi), theta=1e-12)
        phi = np.where(game.terminal, 0.0, phi)
        # Q̃(s, a) = Q*(s, a) − Φ(s) (A13.49's telescoping sum): the same optimal actions in every state.
        np.testing.assert_allclose(solution.q[live] + phi[live, None], hard.q[live], atol=1e-8)
        np.testing.assert_allclose(solution.values, hard.values - phi, atol=1e-8)
        np.testing.assert_array_equal(solution.actions[live], hard.actions[live])
    # The counterexample: +1 for "up" in the start cell, a bonus that is no potential difference. A
    # loop start -> up -> back down now pays 0 then -1 every two steps, worth more (discounted) than the
    # 13 steps to the goal, so the optimal policy walks in circles instead.
    start = int(np.argmax(game.initial))
    bonus = np.asarray(game.rewards, dtype=np.float64).copy()
    bonus[0, start, mdp.CLIFF_WALKING_ACTIONS.index("up")] += 1.0
    looping = value_iteration(MarkovGame(game.transitions, bonus, gamma=0.9, initial=game.initial,
                                         terminal=game.terminal, players=["agent_0"]), theta=1e-12)
    above = start - 12
    assert looping.actions[above] == mdp.CLIFF_WALKING_ACTIONS.index("down") != hard.actions[above]
    with pytest.raises(MarkovGameError):
        mdp.shaped(game, np.zeros(3))
