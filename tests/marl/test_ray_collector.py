"""marl.executors.ray_collector.RayVectorCollector: the local collector's data with one shard, its format with two, training."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
import ray
import torch

from marl.checkpoint import load_checkpoint
from marl.collector import VectorCollector
from marl.config import ExecutorConfig, train_config_from_dict
from marl.envs import make_game
from marl.executors.ray_collector import RayVectorCollector, shard_sizes
from marl.play import UniformRandomPolicy
from marl.train import train

torch.set_num_threads(1)

FIELDS = ("obs", "actions", "rewards", "next_obs", "terminated", "truncated", "legal_mask", "next_legal_mask")


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING")
    yield
    ray.shutdown()


def uniform(factory):
    env = factory()
    return {agent: UniformRandomPolicy(env.action_space(agent)) for agent in env.possible_agents}


def assert_same(a, b):
    assert set(a) == set(b)
    for agent in a:
        for name in FIELDS:
            x, y = getattr(a[agent], name), getattr(b[agent], name)
            assert (x is None) == (y is None), (agent, name)
            if x is not None:
                np.testing.assert_array_equal(x, y, err_msg=f"{agent}.{name}")
        assert set(a[agent].info) == set(b[agent].info)
        for key in a[agent].info:
            np.testing.assert_array_equal(a[agent].info[key], b[agent].info[key], err_msg=f"{agent}.info.{key}")


def test_shard_sizes():
    assert shard_sizes(5, 2) == [3, 2] and shard_sizes(4, 4) == [1, 1, 1, 1] and shard_sizes(3, 1) == [3]


@pytest.mark.parametrize("game", ["openspiel/kuhn_poker", "mpe/simple_spread"])
def test_one_shard_gives_the_local_collectors_data_bit_for_bit(game):
    factory = functools.partial(make_game, game, {})
    policies = uniform(factory)
    local = VectorCollector(factory, 3, 11)
    remote = RayVectorCollector(factory, 3, 11, ExecutorConfig(kind="ray", num_workers=1))
    try:
        assert remote.num_shards == 1
        for steps in (7, 30):
            assert_same(local.collect(policies, steps), remote.collect(policies, steps))
            assert remote.num_env_steps == local.num_env_steps
        assert_same(local.collect_episodes(policies, 4), remote.collect_episodes(policies, 4))
        a, b = local.episode_stats(), remote.episode_stats()
        assert (a.returns, a.lengths, a.episode_ids, a.env_indices) == (b.returns, b.lengths, b.episode_ids, b.env_indices)
    finally:
        remote.close()
        local.close()


def test_two_shards_keep_the_format_and_are_reproducible():
    factory = functools.partial(make_game, "openspiel/kuhn_poker", {})
    policies = uniform(factory)
    config = ExecutorConfig(kind="ray", num_workers=2)
    first, second = RayVectorCollector(factory, 5, 3, config), RayVectorCollector(factory, 5, 3, config)
    try:
        assert first.num_shards == 2 and first.sizes == [3, 2]
        batch = first.collect(policies, 40)
        assert first.num_env_steps == 5 * 40
        assert_same(batch, second.collect(policies, 40))  # same seed and shards: same data
        for agent, t in batch.items():
            assert set(np.unique(t.info["env_index"])) == set(range(5))
            assert t.legal_mask is not None and np.all(t.legal_mask[np.arange(len(t)), t.actions] == 1)
            for k in range(5):  # each (copy, agent) stream in time order: (episode, step) increasing
                rows = t.info["env_index"] == k
                ids, steps = t.info["episode_id"][rows], t.info["episode_step"][rows]
                assert np.all((np.diff(ids) > 0) | ((np.diff(ids) == 0) & (np.diff(steps) > 0)))
        stats = first.episode_stats()
        assert len(stats.episode_ids) == len(set(stats.episode_ids)) > 0  # unique over both shards
        assert {i % 2 for i in stats.episode_ids} == {0, 1}  # both shards finished episodes
        # Kuhn is zero-sum: every finished episode's returns cancel.
        np.testing.assert_allclose(np.add(stats.returns["player_0"], stats.returns["player_1"]), 0.0)
        first.collect_episodes(policies, 5)
        assert len(first.episode_stats().lengths) == 5
    finally:
        first.close()
        second.close()


def trained_tensors(directory: Path) -> dict:
    tensors, _ = load_checkpoint(directory / "checkpoint.pt")
    return tensors["learners"]


def flatten(tree, prefix=""):
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from flatten(value, f"{prefix}/{key}")
    elif isinstance(tree, (list, tuple)):
        for i, value in enumerate(tree):
            yield from flatten(value, f"{prefix}/{i}")
    else:
        yield prefix, tree


@pytest.mark.parametrize(
    "learner, learner_config",
    [
        ("ppo", {"rollout_steps": 64, "num_epochs": 2, "minibatch_size": 64}),  # on-policy
        ("dqn", {"learning_starts": 64, "batch_size": 32, "target_update_interval": 50}),  # off-policy
    ],
)
def test_training_under_executor_ray_with_one_worker_learns_exactly_what_local_training_learns(tmp_path, learner, learner_config):
    def config(kind: str):
        data = {
            "game": "gym/CartPole-v1", "learner": learner, "learner_config": learner_config, "num_envs": 2,
            "num_env_steps": 512, "eval_every": 0, "eval_episodes": 0, "checkpoint_every": 0, "log_every": 256,
            "seed": 5, "executor": {"kind": kind, "num_workers": 1},
        }
        return train_config_from_dict({"train": data})

    local = train(config("local"), tmp_path / "local", progress=False)
    remote = train(config("ray"), tmp_path / "ray", progress=False)
    assert local["env_steps"] == remote["env_steps"] == 512
    a, b = dict(flatten(trained_tensors(tmp_path / "local"))), dict(flatten(trained_tensors(tmp_path / "ray")))
    assert a.keys() == b.keys() and len(a) > 0
    for key in a:
        if isinstance(a[key], torch.Tensor):
            assert torch.equal(a[key], b[key]), key
        elif isinstance(a[key], np.ndarray):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
