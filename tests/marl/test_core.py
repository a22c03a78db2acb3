"""marl.core: the uniform policy respects masks and spaces; the local executor keeps order."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces

from marl.core import DiscretePolicy, Policy
from marl.executors import LocalExecutor
from marl.play import UniformRandomPolicy, policy_table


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
