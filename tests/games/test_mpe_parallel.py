"""games.mpe.MPEParallelEnv against mpe2's own parallel_env: same seed, same trajectory."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from games.mpe import _MODULES, make_mpe
from games.mpe_parallel import MPEParallelEnv


def _rollout(env, seed: int, episodes: int, continuous: bool):
    rng = np.random.default_rng(seed)
    trace = []
    for e in range(episodes):
        obs, infos = env.reset(seed=seed + e)
        trace.append(("reset", {a: o.copy() for a, o in obs.items()}, list(env.agents)))
        while env.agents:
            actions = {}
            for agent in env.agents:
                space = env.action_space(agent)
                if continuous:
                    # Some actions outside [0, 1]: both sides must clip them the same way.
                    actions[agent] = rng.uniform(-0.5, 1.5, size=space.shape).astype(np.float32)
                else:
                    actions[agent] = int(rng.integers(space.n))
            out = env.step(actions)
            trace.append(("step", *out, list(env.agents)))
    return trace


def _assert_same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x[0] == y[0] and x[-1] == y[-1]
        for dx, dy in zip(x[1:-1], y[1:-1]):
            assert set(dx) == set(dy)
            for key in dx:
                np.testing.assert_array_equal(np.asarray(dx[key]), np.asarray(dy[key]))


@pytest.mark.parametrize("name, options, continuous", [
    ("simple_spread", {}, False),
    ("simple_spread", {"continuous_actions": True}, True),
    ("simple_tag", {}, False),
    ("simple_world_comm", {}, False),
    ("simple_speaker_listener", {"max_cycles": 7}, False),
    ("simple_reference", {"continuous_actions": True}, True),
])
def test_same_trajectory_as_mpe2_parallel_env(name, options, continuous):
    ours = make_mpe(name, options)
    assert isinstance(ours, MPEParallelEnv)
    module = importlib.import_module(_MODULES[name])
    full = {**{"max_cycles": 25}, **options}
    theirs = module.parallel_env(render_mode=None, **full)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # mpe2's clipping wrapper warns about out-of-bound actions
        _assert_same(_rollout(ours, 11, 3, continuous), _rollout(theirs, 11, 3, continuous))
    np.testing.assert_array_equal(ours.state(), theirs.state())


def test_out_of_space_discrete_action_raises():
    env = make_mpe("simple_spread", {})
    env.reset(seed=0)
    actions = {agent: 0 for agent in env.agents}
    actions["agent_1"] = 5
    with pytest.raises(ValueError, match="agent_1"):
        env.step(actions)
    actions["agent_1"] = np.int64(4)  # numpy integers are valid actions
    env.reset(seed=0)
    env.step(actions)


def test_continuous_action_of_wrong_shape_raises():
    env = make_mpe("simple_spread", {"continuous_actions": True})
    env.reset(seed=0)
    actions = {agent: np.zeros(5, dtype=np.float32) for agent in env.agents}
    actions["agent_2"] = np.zeros(4, dtype=np.float32)
    with pytest.raises(ValueError, match="shape"):
        env.step(actions)


def test_step_after_the_episode_returns_empty_dicts():
    env = make_mpe("simple", {"max_cycles": 1})
    env.reset(seed=0)
    env.step({"agent_0": 0})
    assert env.agents == []
    assert env.step({}) == ({}, {}, {}, {}, {})
