"""Matchmaking: PFSP weights by hand, seeded sampling, AlphaStar role mixtures, snapshots and resets, state."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from league.errors import LeagueConfigError, LeagueError, LeagueStateError
from league.matchmaking import (
    LEAGUE_EXPLOITER,
    MAIN_AGENT,
    MAIN_EXPLOITER,
    FictitiousSelfPlay,
    LatestSelfPlay,
    LeagueExploiter,
    Learner,
    MainAgent,
    MainExploiter,
    MatchContext,
    Matchmaker,
    PrioritizedFictitiousSelfPlay,
    SnapshotRule,
    WinRates,
    pfsp_weights,
    snapshot_info,
)
from league.payoffs import PayoffTable
from league.population import Member, Population


def make_population(owners: list[tuple[str | None, str | None]]) -> Population:
    """A population whose i-th member is a snapshot of learner owners[i] = (learner id, role), or unowned."""
    population = Population(0, (0, 1))
    for learner, role in owners:
        info = {} if learner is None else snapshot_info(Learner(learner, role))
        population.add(Member(population.next_id(), 0, "initial" if learner is None else role,
                              len(population), [1.0, 0.0], 0.0, info=info))
    return population


def close_to(observed: float, expected: float, n: int, sigmas: float = 4.5) -> bool:
    """A binomial frequency within `sigmas` standard errors (plus a floor) of its expectation."""
    return abs(observed - expected) <= sigmas * math.sqrt(max(expected * (1 - expected), 1e-4) / n) + 1e-3


# --- PFSP weights ---------------------------------------------------------------------------------

def test_pfsp_weights_by_hand():
    x = [0.2, 0.5, 0.9, 1.0]
    hard = np.array([0.8**2, 0.5**2, 0.1**2, 0.0])
    np.testing.assert_allclose(pfsp_weights(x, "hard", p=2), hard / hard.sum())
    np.testing.assert_allclose(pfsp_weights(x, "hard", p=1), np.array([0.8, 0.5, 0.1, 0]) / 1.4)
    var = np.array([0.16, 0.25, 0.09, 0.0])
    np.testing.assert_allclose(pfsp_weights(x, "variance"), var / var.sum())
    # Everything beaten (or all at the extremes under f_var): uniform, as in AlphaStar's pseudocode.
    np.testing.assert_allclose(pfsp_weights([1.0, 1.0], "hard"), [0.5, 0.5])
    np.testing.assert_allclose(pfsp_weights([0.0, 1.0], "variance"), [0.5, 0.5])
    with pytest.raises(LeagueError):
        pfsp_weights([1.2], "hard")
    with pytest.raises(LeagueError):
        pfsp_weights([0.5], "nope")


def test_pfsp_distribution_from_win_rate_matrix():
    # A learner "L" (as an explicit row) and three past members.
    population = make_population([(None, None), (None, None), (None, None)])
    ids = [m.id for m in population]
    rates = WinRates(ids, np.full((3, 3), np.nan)).with_row("L", {ids[0]: 0.9, ids[1]: 0.6, ids[2]: 0.3})
    context = MatchContext(population, rates, [Learner("L", "prioritized_fictitious_self_play")])
    hard = PrioritizedFictitiousSelfPlay("hard").opponent_distribution("L", context)
    w = np.array([0.1**2, 0.4**2, 0.7**2])
    assert list(hard) == ids
    np.testing.assert_allclose(list(hard.values()), w / w.sum())
    var = PrioritizedFictitiousSelfPlay("variance").opponent_distribution("L", context)
    w = np.array([0.09, 0.24, 0.21])
    np.testing.assert_allclose(list(var.values()), w / w.sum())


def test_sampling_frequencies_match_distribution():
    population = make_population([(None, None)] * 4)
    ids = [m.id for m in population]
    rates = WinRates(ids, np.full((4, 4), np.nan)).with_row("L", dict(zip(ids, [0.1, 0.4, 0.6, 0.95])))
    context = MatchContext(population, rates, [Learner("L", "prioritized_fictitious_self_play")])
    strategy = PrioritizedFictitiousSelfPlay("hard")
    expected = strategy.opponent_distribution("L", context)
    rng = np.random.default_rng(7)
    n = 20000
    draws = [strategy.sample("L", context, rng) for _ in range(n)]
    for member_id, prob in expected.items():
        assert close_to(draws.count(member_id) / n, prob, n)


def test_fictitious_self_play_is_uniform_and_latest_self_play_is_latest():
    population = make_population([(None, None), ("L", "fictitious_self_play"), ("X", MAIN_AGENT),
                                  ("L", "fictitious_self_play"), ("L", "fictitious_self_play")])
    ids = [m.id for m in population]
    rates = WinRates(ids, np.full((5, 5), np.nan))
    learners = [Learner("L", "fictitious_self_play", initial_member=ids[0]), Learner("X", MAIN_AGENT)]
    context = MatchContext(population, rates, learners)
    own = FictitiousSelfPlay().opponent_distribution("L", context)
    assert own == {ids[0]: 0.25, ids[1]: 0.25, ids[3]: 0.25, ids[4]: 0.25}
    league = FictitiousSelfPlay(pool="league").opponent_distribution("L", context)
    assert league == {i: 0.2 for i in ids}
    rng = np.random.default_rng(3)
    n = 8000
    draws = [FictitiousSelfPlay().sample("L", context, rng) for _ in range(n)]
    for member_id in own:
        assert close_to(draws.count(member_id) / n, 0.25, n)
    assert LatestSelfPlay().opponent_distribution("L", context) == {ids[4]: 1.0}
    # Before its first snapshot a learner plays the member it started from.
    fresh = MatchContext(population, rates, [Learner("Z", "self_play", initial_member=ids[0])])
    assert LatestSelfPlay().opponent_distribution("Z", fresh) == {ids[0]: 1.0}
    with pytest.raises(LeagueError):
        LatestSelfPlay().opponent_distribution("Y", MatchContext(population, rates, [Learner("Y", "self_play")]))


# --- win rates from a payoff table ----------------------------------------------------------------

def test_win_rates_from_payoff_table_with_unplayed_pair():
    population = make_population([(None, None)] * 3)
    table = PayoffTable(2, (3, 3))
    # Member 0 beats member 1 by +0.5 on average in seat 0; the reverse seat order is not played.
    table.add_samples((0, 1), [[1.0, -1.0], [1.0, -1.0], [-1.0, 1.0], [1.0, -1.0]])
    # Member 1 vs member 2 evaluated exactly in both orders: averaged.
    table.set_exact([[1], [2]], np.array([[[0.2]], [[-0.2]]]))
    table.set_exact([[2], [1]], np.array([[[-0.6]], [[0.6]]]))
    rates = WinRates.from_payoffs(table, population)
    a, b, c = (m.id for m in population)
    assert rates.rate(a, b) == pytest.approx(0.75)  # (1 + 0.5) / 2
    assert rates.rate(b, a) == pytest.approx(0.25)  # seat 1's return -0.5
    assert rates.rate(b, c) == pytest.approx(((1 + 0.2) / 2 + (1 + 0.6) / 2) / 2)
    assert rates.rate(a, c) == 0.5 and rates.rate(c, a) == 0.5  # never played
    assert rates.rate(a, "unknown") == 0.5
    # A custom return range, e.g. returns in [0, 2].
    shifted = WinRates.from_payoffs(table, population, return_range=(-2.0, 2.0))
    assert shifted.rate(a, b) == pytest.approx(0.625)
    # An unplayed candidate enters PFSP with win rate 0.5.
    context = MatchContext(population, rates.with_row("L", {b: 0.9}), [Learner("L", "prioritized_fictitious_self_play")])
    dist = PrioritizedFictitiousSelfPlay("hard").opponent_distribution("L", context)
    w = np.array([0.25, 0.01, 0.25])
    np.testing.assert_allclose([dist[a], dist[b], dist[c]], w / w.sum())
    # The episodes behind each rate: 4 sampled in one seat order for (a, b), none where exact or unplayed.
    assert rates.games(a, b) == 4 and rates.games(b, a) == 4
    assert rates.games(b, c) == 0 and rates.games(a, c) == 0 and rates.games(a, "unknown") == 0


def test_thompson_and_ucb_weightings_by_hand():
    # Thompson: an unplayed candidate (Beta(1, 1)) against one beaten 90 times in 100 (Beta(11, 91)):
    # P(U > θ) = 1 − E[θ] = 1 − 11/102 for θ ~ Beta(11, 91).
    probs = pfsp_weights([0.9, 0.5], "thompson", counts=[100, 0])
    np.testing.assert_allclose(probs, [11 / 102, 1 - 11 / 102], atol=1e-6)
    np.testing.assert_allclose(pfsp_weights([0.3, 0.3], "thompson", counts=[20, 20]), [0.5, 0.5])
    # More evidence of losing makes a candidate likelier: same rate, more games, larger share.
    assert pfsp_weights([0.2, 0.5], "thompson", counts=[200, 200])[0] > 0.999
    # UCB1 on the loss rate: index (1 − x) + √(2 ln(Σn + 1) / n); an unplayed candidate first.
    n, x = np.array([100.0, 10.0, 5.0]), np.array([0.9, 0.5, 0.2])
    index = (1 - x) + np.sqrt(2 * math.log(n.sum() + 1) / n)
    np.testing.assert_array_equal(pfsp_weights(x, "ucb", counts=n), np.eye(3)[np.argmax(index)])
    np.testing.assert_array_equal(pfsp_weights(x, "ucb", counts=[100, 0, 5]), [0, 1, 0])
    with pytest.raises(LeagueError, match="episode count"):
        pfsp_weights(x, "ucb")


def test_a_thompson_pfsp_learner_reads_counts_from_the_context():
    population = make_population([(None, None)] * 2)
    a, b = (m.id for m in population)
    rates = WinRates([a, b], np.full((2, 2), np.nan)).with_row("L", {a: 0.9, b: 0.9}, counts={a: 100, b: 2})
    context = MatchContext(population, rates, [Learner("L", "prioritized_fictitious_self_play")])
    dist = PrioritizedFictitiousSelfPlay("thompson").opponent_distribution("L", context)
    np.testing.assert_allclose(sum(dist.values()), 1.0)
    assert dist[b] > 0.6 > dist[a]  # the same win rate on 2 games is far less certain


# --- AlphaStar roles ------------------------------------------------------------------------------

def alphastar_league():
    population = make_population([
        (None, None),             # 0 initial
        ("main", MAIN_AGENT),     # 1 old main snapshot, forgotten (win rate 0.4)
        ("main", MAIN_AGENT),     # 2 old main snapshot, still beaten (0.8)
        ("mx", MAIN_EXPLOITER),   # 3 exploiter snapshot it loses to (0.1)
        ("mx", MAIN_EXPLOITER),   # 4 exploiter snapshot it beats (0.6)
        ("lx", LEAGUE_EXPLOITER), # 5
        ("main", MAIN_AGENT),     # 6 latest main snapshot
    ])
    ids = [m.id for m in population]
    learners = [Learner("main", MAIN_AGENT, ids[0]), Learner("mx", MAIN_EXPLOITER, ids[0]),
                Learner("lx", LEAGUE_EXPLOITER, ids[0])]
    rates = WinRates(ids, np.full((7, 7), np.nan)).with_row(
        "main", dict(zip(ids, [0.9, 0.4, 0.8, 0.1, 0.6, 0.5, 0.5])))
    return population, ids, learners, rates


def test_main_agent_mixture_proportions():
    population, ids, learners, rates = alphastar_league()
    context = MatchContext(population, rates, learners)
    role = MainAgent()
    branches = {name: (w, d) for w, name, d, _ in role.branches("main", context)}
    assert {k: v[0] for k, v in branches.items()} == {"self_play": 0.35, "pfsp": 0.5, "verification": 0.15}
    assert branches["self_play"][1] == {ids[6]: 1.0}
    assert set(branches["verification"][1]) == {ids[1], ids[3]}  # forgotten main player, strong exploiter
    w = np.array([0.4 * 0.6, 0.1 * 0.9])  # f_var
    np.testing.assert_allclose([branches["verification"][1][ids[1]], branches["verification"][1][ids[3]]], w / w.sum())
    assert sum(role.opponent_distribution("main", context).values()) == pytest.approx(1.0)
    rng = np.random.default_rng(11)
    n = 20000
    counts = {"self_play": 0, "pfsp": 0, "verification": 0}
    for _ in range(n):
        match = role.sample_match("main", context, rng)
        counts[match.branch] += 1
        assert match.opponent in ids
    for name, share in (("self_play", 0.35), ("pfsp", 0.5), ("verification", 0.15)):
        assert close_to(counts[name] / n, share, n)
    # With nothing forgotten and no strong exploiter, the 15% goes to self-play (the paper's rule).
    easy = WinRates(ids, np.full((7, 7), np.nan)).with_row("main", {i: 0.95 for i in ids})
    shares = {name: w for w, name, _, _ in role.branches("main", MatchContext(population, easy, learners))}
    assert shares == {"self_play": 0.5, "pfsp": 0.5}



def test_main_agent_gives_its_anchor_share_to_the_anchor_members():
    population, ids, learners, rates = alphastar_league()
    plain = {name: w for w, name, _, _ in MainAgent().branches("main", MatchContext(population, rates, learners))}
    # Without anchor members in the league the share has nowhere to go: the AlphaStar mixture is unchanged.
    assert {name: w for w, name, _, _ in MainAgent(anchor_share=0.3).branches(
        "main", MatchContext(population, rates, learners))} == plain
    population.add(Member(population.next_id(), 0, "anchor", 0, {"anchor": "winning_random"}, 0.0,
                          info={"anchor": "winning_random"}))
    anchor = list(population)[-1].id
    with_anchor = WinRates(ids + [anchor], np.full((8, 8), np.nan)).with_row(
        "main", dict(zip(ids + [anchor], [0.9, 0.4, 0.8, 0.1, 0.6, 0.5, 0.5, 0.7])))
    context = MatchContext(population, with_anchor, learners)
    assert context.anchors() == [anchor]
    branches = {name: (w, d) for w, name, d, _ in MainAgent(anchor_share=0.3).branches("main", context)}
    assert branches["anchor"] == (0.3, {anchor: 1.0})
    for name, share in plain.items():
        assert branches[name][0] == pytest.approx(0.7 * share)
    assert MainAgent(anchor_share=0.3).opponent_distribution("main", context)[anchor] == pytest.approx(
        0.3 + 0.7 * MainAgent().opponent_distribution("main", context)[anchor])
    with pytest.raises(LeagueConfigError, match="anchor_share"):
        MainAgent(anchor_share=1.0)


def test_main_exploiter_switches_at_win_rate_0_1():
    population, ids, learners, rates = alphastar_league()
    role = MainExploiter()
    main_snapshots = [ids[1], ids[2], ids[6]]

    def with_rates(vs_latest: float) -> MatchContext:
        row = {ids[1]: 0.3, ids[2]: 0.2, ids[6]: vs_latest}
        return MatchContext(population, rates.with_row("mx", row), learners)

    above = role.branches("mx", with_rates(0.15))
    assert [(b[1], b[2], b[3]) for b in above] == [("main_agent", {ids[6]: 1.0}, "main")]
    below = role.branches("mx", with_rates(0.05))
    assert below[0][1] == "main_agent_snapshots"
    w = np.array([0.3 * 0.7, 0.2 * 0.8, 0.05 * 0.95])
    np.testing.assert_allclose([below[0][2][i] for i in main_snapshots], w / w.sum())
    # Exactly at 0.1 it plays the main agent ("low" means below 0.1).
    assert role.branches("mx", with_rates(0.1))[0][1] == "main_agent"
    assert role.reset_after_snapshot(np.random.default_rng(0)) is True


def test_league_exploiter_pfsp_and_reset_probability():
    population, ids, learners, rates = alphastar_league()
    rates = rates.with_row("lx", {ids[0]: 0.9, ids[6]: 0.2})
    dist = LeagueExploiter().opponent_distribution("lx", MatchContext(population, rates, learners))
    assert set(dist) == set(ids)
    assert dist[ids[6]] / dist[ids[0]] == pytest.approx(0.8**2 / 0.1**2)
    assert dist[ids[1]] / dist[ids[0]] == pytest.approx(0.5**2 / 0.1**2)  # unplayed: 0.5
    role, rng, n = LeagueExploiter(), np.random.default_rng(5), 20000
    resets = sum(role.reset_after_snapshot(rng) for _ in range(n))
    assert close_to(resets / n, 0.25, n)
    assert MainAgent().reset_after_snapshot(rng) is False


def test_snapshot_threshold_and_step_budget():
    population, ids, learners, rates = alphastar_league()
    rule = SnapshotRule(win_rate_threshold=0.7, min_steps=10, step_budget=1000)
    maker = Matchmaker(learners, 0, {"mx": MainExploiter(snapshot=rule)})
    at = lambda r: rates.with_row("mx", {ids[6]: r})  # noqa: E731
    assert not maker.should_snapshot("mx", population, at(0.69), {"mx": 500})
    assert maker.should_snapshot("mx", population, at(0.7), {"mx": 500})
    assert not maker.should_snapshot("mx", population, at(0.9), {"mx": 5})  # before min_steps
    assert maker.should_snapshot("mx", population, at(0.1), {"mx": 1000})  # budget
    assert maker.record_snapshot("mx", 1000) is True  # main exploiters always reset
    assert not maker.should_snapshot("mx", population, at(0.1), {"mx": 1500})
    assert maker.should_snapshot("mx", population, at(0.1), {"mx": 2000})
    # A main agent checks every past player: one it does not beat at 0.7 blocks the snapshot.
    main = Matchmaker(learners, 0, {"main": MainAgent(snapshot=rule)})
    assert not main.should_snapshot("main", population, rates, {"main": 500})
    strong = rates.with_row("main", {i: 0.75 for i in ids})
    assert main.should_snapshot("main", population, strong, {"main": 500})


def test_matchmaker_state_round_trip_gives_same_samples():
    population, ids, learners, rates = alphastar_league()
    maker = Matchmaker(learners, np.random.default_rng(123))
    maker.next_matches(population, rates, matches_per_learner=5)
    maker.record_snapshot("lx", 40)
    state = json.loads(json.dumps(maker.state_dict()))
    expected = [maker.next_matches(population, rates, matches_per_learner=3) for _ in range(5)]
    expected_resets = [maker.record_snapshot("lx", 100 + i) for i in range(20)]
    restored = Matchmaker(learners, 999)
    restored.load_state_dict(state)
    assert restored.last_snapshot_step["lx"] == 40 and restored.snapshots["lx"] == 1
    assert [restored.next_matches(population, rates, matches_per_learner=3) for _ in range(5)] == expected
    assert [restored.record_snapshot("lx", 100 + i) for i in range(20)] == expected_resets
    # Same seed, same league.
    a, b = Matchmaker(learners, 42), Matchmaker(learners, 42)
    assert a.next_matches(population, rates, matches_per_learner=10) == b.next_matches(
        population, rates, matches_per_learner=10)
    with pytest.raises(LeagueStateError):
        Matchmaker(learners[:2], 0).load_state_dict(state)
    broken = dict(state, rng_state={"bit_generator": "PCG64", "state": "x"})
    with pytest.raises(LeagueStateError):
        Matchmaker(learners, 0).load_state_dict(broken)


def test_bad_configuration_is_rejected():
    with pytest.raises(LeagueConfigError):
        MainAgent(self_play=0.5, pfsp=0.5, verification=0.15)
    with pytest.raises(LeagueConfigError):
        Learner("a", "coach")
    with pytest.raises(LeagueConfigError):
        Matchmaker([Learner("a", MAIN_AGENT), Learner("a", MAIN_AGENT)], 0)
    with pytest.raises(LeagueConfigError):
        SnapshotRule(win_rate_threshold=1.5).validate("snapshot")
    with pytest.raises(LeagueError):
        WinRates(["a", "b"], [[0.5, 2.0], [0.1, 0.5]])
    population = make_population([(None, None)])
    with pytest.raises(LeagueError):
        MainExploiter().opponent_distribution("mx", MatchContext(
            population, WinRates([], np.zeros((0, 0))), [Learner("mx", MAIN_EXPLOITER)]))


def test_main_exploiter_uses_measured_win_rate_against_live_main_agent():
    population, ids, learners, rates = alphastar_league()
    # Its snapshot row says it beats the latest main snapshot, but the measured live result is 0.05.
    measured = rates.with_row("mx", {ids[6]: 0.5}).with_row("mx", {ids[6]: 0.5, "main": 0.05})
    assert MainExploiter().branches("mx", MatchContext(population, measured, learners))[0][1] == "main_agent_snapshots"


def test_league_flow_from_payoff_table():
    """Snapshot a learner into the population, grow the table, and match again, all from the table."""
    population = make_population([(None, None)])
    learner = Learner("main", MAIN_AGENT, initial_member=population[0].id)
    maker = Matchmaker([learner], 0, {"main": MainAgent(snapshot=SnapshotRule(step_budget=100))})
    table = PayoffTable(2, (1, 1))
    table.set_exact([[0], [0]], np.zeros((2, 1, 1)))
    rates = WinRates.from_payoffs(table, population)
    first = maker.next_matches(population, rates)
    assert [(m.learner, m.opponent) for m in first] == [("main", population[0].id)]
    assert maker.should_snapshot("main", population, rates, {"main": 100})  # the step budget
    population.add(Member(population.next_id(), 0, MAIN_AGENT, 1, [0.0, 1.0], 0.0, info=snapshot_info(learner)))
    assert maker.record_snapshot("main", 100) is False
    table.grow((2, 2))
    table.set_exact([[1], [0, 1]], np.array([[[0.6, 0.0]], [[-0.6, 0.0]]]))
    table.set_exact([[0], [1]], np.array([[[-0.6]], [[0.6]]]))
    rates = WinRates.from_payoffs(table, population)
    assert rates.rate(population[1].id, population[0].id) == pytest.approx(0.8)
    dist = maker.opponent_distribution("main", population, rates)
    # Self-play (100%: nothing forgotten) on the new snapshot, 50% PFSP f_hard over both members.
    w = np.array([0.2**2, 0.5**2])
    np.testing.assert_allclose([dist[population[0].id], dist[population[1].id]],
                               0.5 * w / w.sum() + np.array([0.0, 0.5]))
