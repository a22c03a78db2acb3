"""Executors by config: `make_executor(ExecutorConfig)` -> `LocalExecutor` or `RayExecutor` (``ray`` imported only there).

An executor is a `marl.core.Executor`: ``map(fn, jobs)`` runs independent jobs and returns
their results in job order.
"""

from __future__ import annotations

from typing import Any, Callable, Iterable, TypeVar

__all__ = ["LocalExecutor", "make_executor"]

J = TypeVar("J")
R = TypeVar("R")


class LocalExecutor:
    """Runs jobs one after another in this process."""

    def map(self, fn: Callable[[J], R], jobs: Iterable[J]) -> list[R]:
        """`[fn(job) for job in jobs]`."""
        return [fn(job) for job in jobs]


def make_executor(config: Any) -> Any:
    """The executor a `marl.config.ExecutorConfig` names."""
    if config is None or config.kind == "local":
        return LocalExecutor()
    from marl.executors.ray import RayExecutor

    return RayExecutor.from_config(config)
