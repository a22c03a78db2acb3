"""marl.core's protocols and the fixed policies of marl.play: masks and spaces respected, sampling, the local executor's order."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from marl.core import DescribesProtocol, DiscretePolicy, JointLearner, Policy, SelfCollecting, UsesExecutor
from marl.executors import LocalExecutor
from marl.play import UniformRandomPolicy, policy_table, sample_actions


def test_uniform_policy_never_picks_illegal_actions_and_is_uniform_over_legal_ones() -> None:
    policy = UniformRandomPolicy(spaces.Discrete(4))
    mask = np.tile(np.array([0, 1, 0, 1], dtype=np.int8), (20_000, 1))
    actions = policy.act(np.zeros((20_000, 3)), mask, rng=np.random.default_rng(0))
    assert set(np.unique(actions)) == {1, 3}
    assert abs((actions == 1).mean() - 0.5) < 0.02
    probs = policy.action_probabilities(np.zeros((2, 3)), mask[:2])
    np.testing.assert_allclose(probs, [[0, 0.5, 0, 0.5]] * 2)


def test_uniform_policy_rejects_a_row_without_legal_actions() -> None:
    policy = UniformRandomPolicy(spaces.Discrete(2))
    with pytest.raises(ValueError, match="no legal action"):
        policy.action_probabilities(np.zeros((1, 1)), np.zeros((1, 2)))


def test_uniform_policy_on_box_stays_in_bounds_and_keeps_dtype() -> None:
    space = spaces.Box(low=np.array([-1.0, 0.0]), high=np.array([1.0, 2.0]), dtype=np.float32)
    actions = UniformRandomPolicy(space).act(np.zeros((500, 4)), rng=np.random.default_rng(1))
    assert actions.shape == (500, 2) and actions.dtype == np.float32
    assert (actions >= space.low).all() and (actions <= space.high).all()
    assert actions[:, 1].mean() > 0.8  # uniform on [0, 2]: mean 1


def test_uniform_policy_is_seeded() -> None:
    policy = UniformRandomPolicy(spaces.Discrete(5))
    a = policy.act(np.zeros((50, 1)), rng=np.random.default_rng(7))
    b = policy.act(np.zeros((50, 1)), rng=np.random.default_rng(7))
    assert (a == b).all()


def test_protocols_and_helpers() -> None:
    policy = UniformRandomPolicy(spaces.Discrete(3))
    assert isinstance(policy, Policy) and isinstance(policy, DiscretePolicy)
    assert LocalExecutor().map(lambda x: x * x, [3, 1, 2]) == [9, 1, 4]
    assert policy_table(policy, ["a", "b"]) == {"a": policy, "b": policy}
    with pytest.raises(KeyError, match="'b'"):
        policy_table({"a": policy}, ["a", "b"])


def test_sample_actions_follows_the_probabilities_and_never_picks_a_zero_one() -> None:
    probs = np.tile([0.0, 0.7, 0.0, 0.3], (40_000, 1))
    actions = sample_actions(probs, np.random.default_rng(0))
    assert actions.dtype == np.int64 and set(np.unique(actions)) == {1, 3}
    assert abs((actions == 1).mean() - 0.7) < 0.01
    # rows need not be normalised; a draw at the very top of a row still lands on its last nonzero entry
    edge = np.array([[2.0, 2.0, 0.0]])

    class Top:
        def random(self, shape):
            return np.ones(shape)

    assert sample_actions(edge, Top()).tolist() == [1]
    again = sample_actions(probs[:100], np.random.default_rng(0))
    assert (again == actions[:100]).all()


def test_the_trainer_protocols_tell_joint_learners_apart() -> None:
    """What `marl.train.Trainer` checks for: a run's joint learner is a JointLearner and nothing more."""
    from marl.independent import IndependentLearners, RunLearners
    from marl.learners.tabular import TabularConfig, TabularQLearning

    independent = IndependentLearners({"a": TabularQLearning(TabularConfig(num_actions=2))})
    run = RunLearners(None, independent, {"b": UniformRandomPolicy(spaces.Discrete(2))})
    assert run.trained_agents == ["a"] and independent.trained_agents == ["a"]
    assert isinstance(run, JointLearner) and isinstance(independent, JointLearner)
    assert not isinstance(run, SelfCollecting) and not isinstance(run, UsesExecutor) and not isinstance(run, DescribesProtocol)

    class Talking:
        def describe_protocol(self) -> str:
            return "bit 1: the light is on"

    assert isinstance(Talking(), DescribesProtocol) and not isinstance(Talking(), JointLearner)
