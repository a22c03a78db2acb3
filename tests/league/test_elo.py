"""Member Elo from a league's payoff table (league.elo)."""

from __future__ import annotations

import numpy as np
import pytest

from games.ratings import expected_score
from league.elo import member_elo
from league.payoffs import PayoffTable
from league.population import Member, Population


def _population(size: int) -> Population:
    population = Population(0, (0, 1))
    for k in range(size):
        population.add(Member(id=population.next_id(), population=0, role="initial", generation=k, policy=[1.0],
                              created_at=0.0))
    return population


def test_ratings_reproduce_the_expected_scores_of_a_transitive_table():
    # A beats B with score 0.75 (mean return +0.5 on a +-1 scale), B beats C 0.75, A beats C 0.9.
    row_returns = np.array([[0.0, 0.5, 0.8], [-0.5, 0.0, 0.5], [-0.8, -0.5, 0.0]])
    table = PayoffTable(2, (3, 3))
    table.set_exact([range(3), range(3)], np.stack([row_returns, -row_returns]))
    elo = member_elo(table, [_population(3)], [0, 0])
    a, b, c = elo["ratings"]
    assert a > b > c
    assert sum(elo["ratings"]) == pytest.approx(0.0, abs=1e-6)
    # Scores are (1 + mean / M) / 2 with M = 0.8 here, so A over B is 0.8125; a 3-player
    # Bradley-Terry fit cannot match all three pairs at once, but comes close to each.
    assert expected_score(a, b) == pytest.approx((1 + 0.5 / 0.8) / 2, abs=0.05)
    assert expected_score(a, c) == pytest.approx(1.0, abs=0.05)


def test_cyclic_table_gives_equal_ratings_and_incomplete_tables_none():
    rps = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])
    table = PayoffTable(2, (3, 3))
    table.set_exact([range(3), range(3)], np.stack([rps, -rps]))
    elo = member_elo(table, [_population(3)], [0, 0])
    np.testing.assert_allclose(elo["ratings"], 0.0, atol=1e-6)
    assert member_elo(PayoffTable(2, (3, 3)), [_population(3)], [0, 0]) is None
