"""Fixtures shared by the league tests."""

from __future__ import annotations

import pickle

import pytest


class PicklingExecutor:
    """Runs every job after a pickle round trip (as a Ray executor would) and counts the calls per job function."""

    def __init__(self) -> None:
        self.calls: dict[str, int] = {}

    def map(self, fn, jobs):
        """`[fn(job) for job in jobs]`, each function, job and result pickled and unpickled first."""
        results = []
        for job in jobs:
            fn_copy, job_copy = pickle.loads(pickle.dumps((fn, job)))
            results.append(pickle.loads(pickle.dumps(fn_copy(job_copy))))
            self.calls[fn.__name__] = self.calls.get(fn.__name__, 0) + 1
        return results


@pytest.fixture()
def pickling_executor() -> PicklingExecutor:
    """A new PicklingExecutor."""
    return PicklingExecutor()
