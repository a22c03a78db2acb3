"""Self-play leagues on Ray: learners in actors, matches as tasks; the local league exactly, a killed actor replayed."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import ray
import torch

from league.selfplay import SelfPlayLeague
from league.selfplay_config import config_from_dict
from marl.executors import LocalExecutor
from marl.executors.ray import RayExecutor

from selfplay_support import comparable

ROUNDS = 3


def _config(**changes):
    """Tic-tac-toe, three PPO learners (AlphaStar roles), small rounds: every round snapshots and grows the table."""
    return config_from_dict({"selfplay": {
        "game": "openspiel/tic_tac_toe", "learner": "ppo",
        "learner_config": {"rollout_steps": 64, "minibatch_size": 32, "num_epochs": 1, "hidden_sizes": [32]},
        "learners": [{"id": "main", "role": "main_agent"}, {"id": "exploiter", "role": "main_exploiter"},
                     {"id": "league", "role": "league_exploiter"}],
        "snapshot": {"step_budget": 200}, "matches_per_round": 2, "rounds": ROUNDS, "steps_per_round": 400,
        "num_envs": 2, "eval_episodes": 4, "uniform_eval_episodes": 4, "seed": 11, **changes,
    }})


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING")
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def local_league(tmp_path_factory):
    torch.set_num_threads(1)  # as in the actors: the same float reductions
    return SelfPlayLeague.create(_config(), tmp_path_factory.mktemp("local") / "run", LocalExecutor()).run()


def _learner_states_equal(a: SelfPlayLeague, b: SelfPlayLeague) -> None:
    """Every learner's weights, optimiser, buffer and RNG states are equal, leaf by leaf (same tree, same values)."""
    from torch.utils._pytree import tree_flatten  # torch's own tree walk: dicts, lists and tuples as nodes

    leaves_a, spec_a = tree_flatten(a.learner_states)
    leaves_b, spec_b = tree_flatten(b.learner_states)
    assert spec_a == spec_b
    for x, y in zip(leaves_a, leaves_b, strict=True):
        assert type(x) is type(y)
        if isinstance(x, torch.Tensor):
            assert x.dtype == y.dtype and torch.equal(x, y)
        elif isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
        else:
            assert x == y or (x != x and y != y)  # equal, or both NaN


def test_a_league_on_ray_ends_identical_to_the_local_league(local_ray, local_league, tmp_path):
    league = SelfPlayLeague.create(_config(), tmp_path / "run", RayExecutor()).run()
    assert comparable(league) == comparable(local_league)
    _learner_states_equal(league, local_league)
    # Every learner trained in its own actor, and the new members' matches ran as tasks.
    pool = league.pool
    assert len({pid for pid, _ in pool.where().values()}) == 3 and os.getpid() not in {p for p, _ in pool.where().values()}
    assert sum(pool.match_nodes.values()) > 0 and pool.restarts == 0
    # The saved state resumes on Ray as well as locally (one more round gives the same as locally).
    league.close()
    more = SelfPlayLeague.load(tmp_path / "run", RayExecutor(), generations=ROUNDS + 1).run()
    again = SelfPlayLeague.load(local_league.out, LocalExecutor(), generations=ROUNDS + 1).run()
    assert comparable(more) == comparable(again)
    more.close()


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_a_learner_actor_killed_mid_round_is_replayed_and_nothing_is_lost(local_ray, local_league, tmp_path):
    league = SelfPlayLeague.create(_config(), tmp_path / "run", RayExecutor())
    league.step()
    pid = league.pool.where()["exploiter"][0]
    before = _cpu_seconds(pid)
    killed = threading.Event()

    def kill_once_busy() -> None:
        # Round 2's training has started once the actor burns CPU again (a round takes it over a
        # second of CPU; idle, it uses none): kill it as soon as it starts.
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and _cpu_seconds(pid) < before + 0.05:
            time.sleep(0.01)
        os.kill(pid, signal.SIGKILL)
        killed.set()

    thread = threading.Thread(target=kill_once_busy)
    thread.start()
    league.step()
    thread.join()
    assert killed.is_set() and league.pool.restarts == 1
    assert league.pool.where()["exploiter"][0] != pid
    league.run()
    # No member, payoff entry or step was lost, and the league is the undisturbed one.
    assert comparable(league) == comparable(local_league)
    _learner_states_equal(league, local_league)
    league.close()
