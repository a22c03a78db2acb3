"""`RayExecutor`: the `marl.core.Executor` whose jobs are Ray tasks (docs/design.md, "Executor").

``map(fn, jobs)`` puts every job into Ray's object store once (``ray.put``: a job's policy
tables or network weights are shipped as one object, read zero-copy by the worker) and runs
``fn(job)`` as one Ray task per job. Results come back in job order, whatever order the tasks
finished in.

Faults. A task whose worker process dies (killed, out of memory, its node lost) is resubmitted
by Ray itself up to ``max_retries`` times; with ``retry_exceptions`` a task that raises is retried
too. Job functions are pure functions of their job (all randomness comes from the job's seed),
so a retried job returns what the first attempt would have. With ``timeout_s`` every job gets a
wall-clock limit counted from the moment it started running (jobs are submitted no faster than
the cluster has CPUs, so a submitted job is a running job): a job past it is cancelled
(``ray.cancel(force=True)`` kills its worker) and resubmitted, and after ``max_retries`` such
attempts `map` raises `marl.errors.MarlError` naming the job.

Connecting. ``address=None`` starts a private local Ray (``num_cpus=num_workers``, no dashboard,
warnings only) unless this process is already connected; ``address="auto"`` joins the cluster
started by ``ray start --head`` on this machine; ``ray://host:10001`` is a Ray Client address.
`close()` shuts Ray down only if this executor started it.

``ray`` is imported lazily, here and in the other Ray modules (marl/executors/ray_collector.py,
marl/rllib_env.py, league/rllib_oracle.py), so the rest of marl runs without touching it.
"""

from __future__ import annotations

import logging
import time
from typing import Any, Callable, Iterable, TypeVar

from marl.errors import ConfigError, MarlError

__all__ = ["RayExecutor", "connect"]

J = TypeVar("J")
R = TypeVar("R")

# How long one ray.wait blocks while jobs with deadlines are in flight (s): the granularity of timeouts.
_POLL_S = 0.05


def connect(address: str | None = None, num_workers: int | None = None) -> bool:
    """Connect this process to Ray (start a local one unless `address`); True if this call started it."""
    import ray

    if ray.is_initialized():
        return False
    if address is not None and num_workers is not None:
        raise ConfigError("executor.num_workers sets the CPUs of a local Ray; it cannot be given with executor.address")
    kwargs: dict[str, Any] = {
        "include_dashboard": False,
        "logging_level": logging.WARNING,
        "log_to_driver": True,
        "configure_logging": True,
    }
    if address is None:
        kwargs["num_cpus"] = num_workers
    else:
        kwargs["address"] = address
    try:
        ray.init(**kwargs)
    except ConnectionError as error:
        raise MarlError(f"cannot connect to the Ray cluster at executor.address={address!r}: {error}") from None
    return True


def _run(fn: Callable[[J], R], job: J) -> R:
    """The body of every task: one job (Ray resolves both object refs before the call)."""
    return fn(job)


class RayExecutor:
    """Runs `map` jobs as Ray tasks: object-store inputs, retries, per-job timeouts, results in job order."""

    def __init__(
        self,
        address: str | None = None,
        num_workers: int | None = None,
        max_retries: int = 3,
        timeout_s: float | None = None,
        retry_exceptions: bool = True,
        num_cpus_per_job: float = 1.0,
    ) -> None:
        """Connect (or start a local Ray); see the module docstring for what each argument means."""
        if isinstance(max_retries, bool) or not isinstance(max_retries, int) or max_retries < 0:
            raise ConfigError(f"executor.max_retries must be a non-negative int, got {max_retries!r}")
        if timeout_s is not None and not (isinstance(timeout_s, (int, float)) and timeout_s > 0):
            raise ConfigError(f"executor.timeout_s must be a positive number or null, got {timeout_s!r}")
        if num_workers is not None and (isinstance(num_workers, bool) or not isinstance(num_workers, int) or num_workers < 1):
            raise ConfigError(f"executor.num_workers must be a positive int, got {num_workers!r}")
        self.address = address
        self.num_workers = num_workers
        self.max_retries = int(max_retries)
        self.timeout_s = None if timeout_s is None else float(timeout_s)
        self.retry_exceptions = bool(retry_exceptions)
        self.num_cpus_per_job = float(num_cpus_per_job)
        self._started = connect(address, num_workers)
        self._task: Any = None

    @classmethod
    def from_config(cls, config: Any) -> "RayExecutor":
        """The executor a `marl.config.ExecutorConfig` (kind ray) describes."""
        return cls(
            address=config.address,
            num_workers=config.num_workers,
            max_retries=config.max_retries,
            timeout_s=config.timeout_s,
        )

    def _remote(self) -> Any:
        import ray

        if self._task is None:
            # Ray's own retries cover both a dead worker and (retry_exceptions) an exception.
            self._task = ray.remote(_run).options(
                max_retries=self.max_retries, retry_exceptions=self.retry_exceptions, num_cpus=self.num_cpus_per_job
            )
        return self._task

    def map(self, fn: Callable[[J], R], jobs: Iterable[J]) -> list[R]:
        """`[fn(job) for job in jobs]` as Ray tasks; results in job order."""
        import ray

        jobs = list(jobs)
        if not jobs:
            return []
        task = self._remote()
        fn_ref = ray.put(fn)  # the function (and what it closes over) is shipped once, not per job
        job_refs = [ray.put(job) for job in jobs]
        try:
            if self.timeout_s is None:
                return ray.get([task.remote(fn_ref, ref) for ref in job_refs])
            return self._map_with_deadlines(task, fn_ref, job_refs)
        except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError, ray.exceptions.OutOfMemoryError) as error:
            # Ray already retried it max_retries times; an exception raised by fn itself propagates as it is.
            raise MarlError(
                f"a job's worker died on each of its {self.max_retries + 1} attempts ({type(error).__name__})"
            ) from None

    def _map_with_deadlines(self, task: Any, fn_ref: Any, job_refs: list[Any]) -> list[Any]:
        import ray

        assert self.timeout_s is not None
        slots = max(1, int(ray.cluster_resources().get("CPU", 1) // max(self.num_cpus_per_job, 1e-9)))
        results: list[Any] = [None] * len(job_refs)
        attempts = [0] * len(job_refs)
        waiting = list(range(len(job_refs)))[::-1]  # popped from the end: job order
        running: dict[Any, tuple[int, float]] = {}  # task ref -> (job index, deadline)
        while waiting or running:
            while waiting and len(running) < slots:
                index = waiting.pop()
                attempts[index] += 1
                running[task.remote(fn_ref, job_refs[index])] = (index, time.monotonic() + self.timeout_s)
            done, _ = ray.wait(list(running), num_returns=1, timeout=_POLL_S)
            for ref in done:
                index, _ = running.pop(ref)
                results[index] = ray.get(ref)
            now = time.monotonic()
            for ref, (index, deadline) in list(running.items()):
                if now < deadline:
                    continue
                running.pop(ref)
                ray.cancel(ref, force=True)
                if attempts[index] > self.max_retries:
                    raise MarlError(
                        f"job {index} ran past executor.timeout_s={self.timeout_s:g} s on each of its {attempts[index]} attempts"
                    )
                waiting.append(index)
        return results

    def cluster_nodes(self) -> list[str]:
        """Ids of the cluster's live nodes."""
        import ray

        return [node["NodeID"] for node in ray.nodes() if node.get("Alive")]

    def close(self) -> None:
        """Shut Ray down if this executor started it (a joined cluster keeps running)."""
        import ray

        if self._started and ray.is_initialized():
            ray.shutdown()
        self._started = False
