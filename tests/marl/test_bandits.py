"""Bandits (marl.exploration.bandits): UCB indices and posteriors by hand, regret bookkeeping, learning on small problems."""

from __future__ import annotations

import math

import numpy as np
import pytest

from games.normal_form import matrix_game
from marl.errors import ConfigError
from marl.exploration.bandits import (
    AdversarialBandit, BernoulliBandit, BetaThompson, EpsilonGreedy, Exp3, GaussianBandit, GaussianThompson, UCB1,
    bernoulli_kl, exp3_gamma, exp3_regret_bound, exp3_self_play, lai_robbins_constant, log_slope, simulate,
    ucb1_regret_bound,
)

MEANS = [0.9, 0.8, 0.7, 0.5, 0.3]


def test_ucb1_indices_match_a_hand_computation():
    ucb = UCB1(runs=1, num_arms=3)
    rng = np.random.default_rng(0)
    # The initial round plays arm k at step k.
    for arm, reward in enumerate([1.0, 0.0, 1.0]):
        assert ucb.select(rng)[0] == arm
        ucb.update(np.array([arm]), np.array([reward]))
    ucb.update(np.array([0]), np.array([0.0]))  # arm 0: rewards 1, 0 -> mean 0.5, n = 2; k = 4
    k = 4
    expected = [0.5 + math.sqrt(2 * math.log(k) / 2), 0.0 + math.sqrt(2 * math.log(k)), 1.0 + math.sqrt(2 * math.log(k))]
    np.testing.assert_allclose(ucb.indices()[0], expected)
    assert ucb.select(rng)[0] == 2


def test_beta_thompson_posterior_counts_successes_and_failures():
    ts = BetaThompson(runs=2, num_arms=2, alpha=1.0, beta=2.0)
    ts.update(np.array([0, 1]), np.array([1.0, 0.0]))
    ts.update(np.array([0, 1]), np.array([1.0, 1.0]))
    np.testing.assert_array_equal(ts.alpha, [[3.0, 1.0], [1.0, 2.0]])
    np.testing.assert_array_equal(ts.beta, [[2.0, 2.0], [2.0, 3.0]])
    np.testing.assert_allclose(ts.posterior_mean()[0], [3 / 5, 1 / 3])


def test_gaussian_thompson_posterior_is_the_conjugate_normal():
    ts = GaussianThompson(runs=1, num_arms=2, noise_std=2.0, prior_mean=1.0, prior_std=0.5)
    for reward in (3.0, 5.0):
        ts.update(np.array([0]), np.array([reward]))
    mean, std = ts.posterior()
    precision = 1 / 0.25 + 2 / 4.0  # prior precision 4, two rewards of variance 4
    assert mean[0, 0] == pytest.approx((1.0 / 0.25 + 8.0 / 4.0) / precision)
    assert std[0, 0] == pytest.approx(1 / math.sqrt(precision))
    assert (mean[0, 1], std[0, 1]) == pytest.approx((1.0, 0.5))  # an unplayed arm keeps the prior


def test_epsilon_greedy_keeps_sample_averages_and_is_greedy_at_zero():
    eg = EpsilonGreedy(runs=1, num_arms=3, epsilon=0.0)
    for arm, reward in [(0, 1.0), (0, 0.0), (0, 0.5), (1, 2.0)]:
        eg.update(np.array([arm]), np.array([reward]))
    np.testing.assert_allclose(eg.values[0], [0.5, 2.0, 0.0])
    rng = np.random.default_rng(1)
    assert all(eg.select(rng)[0] == 1 for _ in range(20))


def test_simulate_records_pseudo_regret_from_the_pull_counts():
    bandit = BernoulliBandit(MEANS)
    run = simulate(bandit, EpsilonGreedy(runs=50, num_arms=5, epsilon=0.3), horizon=300, seed=3)
    gaps = max(MEANS) - np.asarray(MEANS)
    np.testing.assert_allclose(run.regret[:, -1], run.pulls @ gaps)
    assert run.checkpoints[-1] == 300 and np.all(np.diff(run.regret, axis=1) >= -1e-12)
    assert np.all(run.pulls.sum(axis=1) == 300)
    early = simulate(bandit, EpsilonGreedy(runs=5, num_arms=5), horizon=300, seed=3, checkpoints=[10, 100])
    assert early.checkpoints.tolist() == [10, 100] and early.pulls.sum() == 5 * 300


def test_thompson_and_ucb_beat_epsilon_greedy_and_ucb1_stays_within_its_bound():
    bandit = BernoulliBandit(MEANS)
    horizon, runs = 2000, 200
    final = {}
    for name, learner in [("eps", EpsilonGreedy(runs, 5, 0.1)), ("ucb", UCB1(runs, 5)), ("ts", BetaThompson(runs, 5))]:
        run = simulate(bandit, learner, horizon, seed=7)
        final[name] = run.regret[:, -1].mean()
        if name == "ucb":
            assert np.all(run.regret <= ucb1_regret_bound(MEANS, run.checkpoints)[None, :])
    assert final["ts"] < final["ucb"] and final["ts"] < final["eps"]
    assert final["ts"] < 0.5 * final["eps"]


def test_gaussian_thompson_learns_the_best_arm():
    bandit = GaussianBandit([0.0, 0.5, 1.0], stds=1.0)
    run = simulate(bandit, GaussianThompson(runs=100, num_arms=3), horizon=1000, seed=2)
    assert np.median(run.pulls[:, 2]) > 900


def test_lai_robbins_constant_and_kl_by_hand():
    kl = 0.5 * math.log(0.5 / 0.6) + 0.5 * math.log(0.5 / 0.4)
    assert bernoulli_kl(0.5, 0.6) == pytest.approx(kl)
    assert bernoulli_kl(0.0, 0.5) == pytest.approx(math.log(2))
    assert lai_robbins_constant([0.6, 0.5]) == pytest.approx(0.1 / kl)
    assert lai_robbins_constant([0.6, 0.6]) == 0.0


def test_log_slope_reads_the_coefficient_of_ln_t():
    steps = np.array([10, 100, 1000, 10000])
    assert log_slope(steps, 3.0 * np.log(steps) + 5.0, start=10) == pytest.approx(3.0)


def test_exp3_probabilities_and_its_bound_on_an_oblivious_adversary():
    exp3 = Exp3(runs=1, num_arms=2, gamma=0.2)
    exp3.log_weights[0] = [math.log(3.0), 0.0]
    np.testing.assert_allclose(exp3.probabilities()[0], [0.8 * 0.75 + 0.1, 0.8 * 0.25 + 0.1])
    horizon, arms = 3000, 3
    rng = np.random.default_rng(0)
    table = np.zeros((horizon, arms))
    table[: horizon // 2, 0] = 1.0  # arm 0 pays first, arm 2 later and for longer
    table[horizon // 3:, 2] = rng.random(horizon - horizon // 3) < 0.9
    learner = Exp3(runs=100, num_arms=arms, gamma=exp3_gamma(arms, horizon))
    run = simulate(AdversarialBandit(table), learner, horizon, seed=1)
    assert run.hindsight_regret.mean() <= exp3_regret_bound(arms, horizon)
    assert run.hindsight_regret.mean() < 0.25 * horizon  # far below the linear regret of a fixed wrong arm


def test_exp3_self_play_moves_towards_the_equilibrium_of_biased_rps():
    # Biased RPS: the equilibrium is (1/16, 10/16, 5/16), so the uniform start has NashConv 50/3.
    run = exp3_self_play(matrix_game("biased_rps"), horizon=5000, runs=4, seed=0)
    np.testing.assert_allclose(run.nash_conv[:, 0], 50 / 3)
    assert np.all(run.nash_conv[:, -1] < 0.5 * run.nash_conv[:, 0])
    assert np.all(run.average_strategies[0][:, 1] > 0.5)  # paper, the equilibrium's most played action


@pytest.mark.parametrize("build", [
    lambda: BernoulliBandit([0.5]),
    lambda: BernoulliBandit([0.5, 1.5]),
    lambda: GaussianBandit([0.0, 1.0], stds=0.0),
    lambda: EpsilonGreedy(10, 3, epsilon=1.5),
    lambda: UCB1(10, 3, c=0.0),
    lambda: Exp3(10, 3, gamma=0.0),
    lambda: BetaThompson(0, 3),
    lambda: AdversarialBandit([[0.0, 2.0]]),
])
def test_bad_settings_raise_config_errors(build):
    with pytest.raises(ConfigError):
        build()
