"""Self-play leagues on Ray: learners in actors, matches as tasks; the local league exactly, a killed actor replayed."""

from __future__ import annotations

import io
import os
import signal
import threading
import time
from pathlib import Path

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
    """Every learner's weights, optimiser, buffer and RNG states serialise to the same bytes."""
    def serialised(league: SelfPlayLeague) -> bytes:
        buffer = io.BytesIO()
        torch.save({lid: league.learner_states[lid] for lid in sorted(league.learner_states)}, buffer)
        return buffer.getvalue()

    assert serialised(a) == serialised(b)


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
        # Round 2 has started once the actor burns CPU again: kill it mid-training.
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and _cpu_seconds(pid) < before + 0.3:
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
