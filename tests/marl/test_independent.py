"""marl.independent: independent learners and parameter sharing as JointLearners."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces

import games
from marl.collector import VectorCollector
from marl.core import JointLearner
from marl.play import UniformRandomPolicy
from marl.errors import CheckpointError, ConfigError
from marl.independent import AgentIdPolicy, IndependentLearners, SharedLearners, append_agent_ids
from marl.learners.tabular import TabularConfig, TabularQLearning

torch.set_num_threads(1)

COOPERATE, DEFECT = 0, 1


def _train(joint: JointLearner, game: str, iterations: int, seed: int = 0) -> dict[str, float]:
    collector = VectorCollector(lambda: games.make(game), 8, seed=seed)
    metrics: dict[str, float] = {}
    for _ in range(iterations):
        joint.observe(collector.collect(joint.policies(explore=True), 1))
        metrics = joint.update()
    return metrics


def _config() -> TabularConfig:
    return TabularConfig(num_actions=2, alpha=0.1, gamma=0.9, epsilon=0.2)


def test_independent_q_learners_defect_in_the_prisoners_dilemma() -> None:
    joint = IndependentLearners({agent: TabularQLearning(_config()) for agent in ("player_0", "player_1")})
    assert isinstance(joint, JointLearner)
    metrics = _train(joint, "matrix/prisoners_dilemma", 150)
    assert set(metrics) >= {"player_0/losses/td_error", "player_1/charts/updates"}
    assert metrics["player_0/charts/updates"] == 8.0
    observation = np.zeros((1, 4), dtype=np.float32)  # the single round's observation
    for agent, policy in joint.policies(explore=False).items():
        np.testing.assert_array_equal(policy.action_probabilities(observation), [[0.0, 1.0]])
        q = joint.learners[agent].q_values(observation)[0]
        # Defecting pays 5 more against cooperation and 1 more against defection (payoffs 5/0 vs 10/1).
        assert q[DEFECT] > q[COOPERATE] + 0.5


def test_shared_learner_pools_both_players_with_agent_ids_and_defects() -> None:
    learner = TabularQLearning(_config())
    joint = SharedLearners(["player_0", "player_1"], learner)
    policies = joint.policies()
    assert policies["player_0"].inner is policies["player_1"].inner
    metrics = _train(joint, "matrix/prisoners_dilemma", 150)
    assert metrics["shared/charts/updates"] == 16.0  # 8 copies x 2 players pooled into one update
    # With ids appended the table keeps players apart: 2 start states (one per player) and
    # 4 terminal joint-action observations per player; without ids it would hold 1 + 4.
    assert learner.num_states == 2 + 4 * 2
    starts = append_agent_ids(np.zeros((2, 4)), np.array([0, 1]), 2)
    assert (learner.q_values(starts)[:, DEFECT] > 0).all()
    observation = np.zeros((1, 4), dtype=np.float32)
    for policy in joint.policies(explore=False).values():
        np.testing.assert_array_equal(policy.action_probabilities(observation), [[0.0, 1.0]])
    without_ids = SharedLearners(["player_0", "player_1"], TabularQLearning(_config()), append_agent_id=False)
    plain = without_ids.policies()
    assert plain["player_0"] is plain["player_1"]


def test_shared_observe_appends_ids_and_marks_agent_streams() -> None:
    seen = []

    class Recorder:
        def policy(self, explore=True):
            return UniformRandomPolicy(spaces.Discrete(3))

        def observe(self, transitions):
            seen.append(transitions)

        def update(self):
            return {"losses/x": 1.0}

        def state_dict(self):
            return {}

        def load_state_dict(self, state):
            pass

    joint = SharedLearners(["player_0", "player_1"], Recorder(), name="team")
    collector = VectorCollector(lambda: games.make("matrix/rps", rounds=2), 2, seed=0)
    joint.observe(collector.collect(joint.policies(), 3))
    (pooled,) = seen
    assert len(pooled) == 12 and pooled.obs.shape == (12, 8)
    np.testing.assert_array_equal(pooled.info["agent_index"], [0] * 6 + [1] * 6)
    np.testing.assert_array_equal(pooled.obs[:, 6:], np.repeat(np.eye(2), 6, axis=0))
    np.testing.assert_array_equal(pooled.next_obs[:, 6:], np.repeat(np.eye(2), 6, axis=0))
    assert joint.update() == {"team/losses/x": 1.0}
    with pytest.raises(ConfigError, match="outside the shared group"):
        joint.observe({"player_9": pooled})


def test_collector_batches_id_wrapped_policies_into_one_call_with_the_right_ids() -> None:
    calls = []

    class Inner:
        def act(self, obs, legal_mask=None, *, rng):
            calls.append(obs.copy())
            return obs[:, -2:].argmax(axis=1)  # player_0 plays 0, player_1 plays 1 if ids are right

    inner = Inner()
    policies = {"player_0": AgentIdPolicy(inner, 0, 2), "player_1": AgentIdPolicy(inner, 1, 2)}
    collector = VectorCollector(lambda: games.make("matrix/rps"), 3, seed=0)
    out = collector.collect(policies, 2)
    assert len(calls) == 2 and calls[0].shape == (6, 8)
    np.testing.assert_array_equal(out["player_0"].actions, 0)
    np.testing.assert_array_equal(out["player_1"].actions, 1)
    np.testing.assert_array_equal(append_agent_ids(np.ones((2, 1, 2)), np.array([1, 0]), 3),
                                  [[1, 1, 0, 1, 0], [1, 1, 1, 0, 0]])


def test_state_dict_round_trips_and_mismatches_are_rejected() -> None:
    joint = IndependentLearners({agent: TabularQLearning(_config()) for agent in ("player_0", "player_1")})
    _train(joint, "matrix/prisoners_dilemma", 10)
    restored = IndependentLearners({agent: TabularQLearning(_config()) for agent in ("player_0", "player_1")})
    restored.load_state_dict(joint.state_dict())
    observation = np.zeros((1, 4), dtype=np.float32)
    for agent in joint.learners:
        np.testing.assert_array_equal(restored.learners[agent].q_values(observation), joint.learners[agent].q_values(observation))
    with pytest.raises(CheckpointError, match="agents"):
        IndependentLearners({"player_0": TabularQLearning(_config())}).load_state_dict(joint.state_dict())
    shared = SharedLearners(["player_0", "player_1"], TabularQLearning(_config()))
    _train(shared, "matrix/prisoners_dilemma", 5)
    other = SharedLearners(["player_1", "player_0"], TabularQLearning(_config()))
    with pytest.raises(CheckpointError, match="group"):
        other.load_state_dict(shared.state_dict())
    one = TabularQLearning(_config())
    with pytest.raises(ConfigError, match="SharedLearners"):
        IndependentLearners({"player_0": one, "player_1": one})
