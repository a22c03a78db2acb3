"""Leagues on Ray: the LocalExecutor's league exactly, a worker killed mid-oracle-job, a driver killed mid-run and resumed."""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import ray

from league.backends import exact_best_response_job
from league.config import load_config, with_overrides
from league.loop import League
from marl.executors import LocalExecutor
from marl.executors.ray import RayExecutor

ROOT = Path(__file__).resolve().parents[2]
KUHN = ROOT / "configs" / "league" / "kuhn_psro_exact.yaml"
GENERATIONS = 6


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING")
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    ray.shutdown()


def kuhn(generations: int = GENERATIONS):
    return with_overrides(load_config(KUHN), {"league.generations": generations})


def assert_same_league(a: League, b: League) -> None:
    assert a.generation == b.generation
    for pa, pb in zip(a.populations, b.populations, strict=True):
        assert [m.id for m in pa] == [m.id for m in pb]
        assert [m.policy for m in pa] == [m.policy for m in pb]
        assert [m.copies for m in pa] == [m.copies for m in pb]
    np.testing.assert_array_equal(a.payoffs.values(), b.payoffs.values())
    assert [e["exploitability"] for e in a.history] == [e["exploitability"] for e in b.history]
    for ma, mb in zip(a.meta_strategy, b.meta_strategy, strict=True):
        np.testing.assert_array_equal(ma, mb)


@pytest.fixture(scope="module")
def local_league():
    return League.create(kuhn(), None, LocalExecutor()).run()


def test_the_ray_executor_gives_the_local_executors_league(local_ray, local_league):
    league = League.create(kuhn(), None, RayExecutor()).run()
    assert_same_league(local_league, league)
    assert local_league.history[-1]["exploitability"] < 1e-9  # and it is the double oracle's answer


def _die_on_first_attempt(fn, marker_dir: str, job):
    """SIGKILL the worker the first time seat 0's job of a generation runs (a marker file per job)."""
    if job["seat"] == 0:
        marker = Path(marker_dir) / f"seed-{job['seed']}"
        if not marker.exists():
            marker.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
    return fn(job)


class KillingOracleWorkers:
    """An executor that runs everything on `inner` and makes every oracle job's worker die once."""

    def __init__(self, inner, marker_dir: Path) -> None:
        self.inner, self.marker_dir = inner, marker_dir

    def map(self, fn, jobs):
        if fn is exact_best_response_job:
            fn = functools.partial(_die_on_first_attempt, fn, str(self.marker_dir))
        return self.inner.map(fn, jobs)


def test_oracle_jobs_whose_worker_is_killed_are_retried_and_nothing_is_lost(local_ray, local_league, tmp_path):
    markers = tmp_path / "markers"
    markers.mkdir()
    executor = KillingOracleWorkers(RayExecutor(max_retries=2), markers)
    league = League.create(kuhn(), tmp_path / "league", executor).run()
    killed = sorted(markers.iterdir())
    assert len(killed) == GENERATIONS  # one worker killed in every generation
    assert all(int(p.read_text()) != os.getpid() for p in killed)  # workers died, not this driver
    assert_same_league(local_league, league)
    assert league.counters["oracle_jobs"] == local_league.counters["oracle_jobs"]


DRIVER = textwrap.dedent(
    """
    import os, signal, sys
    from league.config import load_config, with_overrides
    from league.loop import League
    from marl.executors.ray import RayExecutor

    class DieMidGeneration:
        # Submits the oracle jobs of the 4th generation to Ray, then SIGKILLs this driver.
        def __init__(self):
            self.inner, self.calls = RayExecutor(num_workers=2), 0
        def map(self, fn, jobs):
            self.calls += 1
            if fn.__name__ == "exact_best_response_job":
                if self.calls > 10:
                    import ray
                    remote = ray.remote(fn)
                    [remote.remote(job) for job in jobs]
                    print("killing the driver", flush=True)
                    os.kill(os.getpid(), signal.SIGKILL)
            return self.inner.map(fn, jobs)

    config = with_overrides(load_config(sys.argv[1]), {"league.generations": int(sys.argv[3])})
    League.create(config, sys.argv[2], DieMidGeneration()).run()
    """
)


def test_a_driver_killed_mid_run_is_resumed_by_the_cli_on_ray(local_league, tmp_path):
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    driver = subprocess.Popen(
        [sys.executable, "-c", DRIVER, str(KUHN), str(out), str(GENERATIONS)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    try:
        stdout, stderr = driver.communicate(timeout=120)
    finally:
        try:  # the killed driver's own Ray processes, if any outlived it (its session, started here)
            os.killpg(driver.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert driver.returncode == -signal.SIGKILL, stderr[-2000:]
    assert "killing the driver" in stdout
    state = json.loads((out / "state.json").read_text())
    assert state["status"] == "running" and 0 < state["generation"] < GENERATIONS
    resumed = subprocess.run(
        [sys.executable, "-m", "marl.cli", "league", "resume", str(out), "--executor", "ray", "--num-workers", "2",
         "--json"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=180,
    )
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    document = json.loads(resumed.stdout)
    assert document["generation"] == GENERATIONS and document["status"] == "finished"
    assert_same_league(local_league, League.load(out))
