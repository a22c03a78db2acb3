"""Executors by config: `make_executor(ExecutorConfig)` -> `LocalExecutor` or `RayExecutor` (``ray`` imported only there)."""

from __future__ import annotations

from typing import Any

from marl.core import LocalExecutor

__all__ = ["make_executor"]


def make_executor(config: Any) -> Any:
    """The executor a `marl.config.ExecutorConfig` names."""
    if config is None or config.kind == "local":
        return LocalExecutor()
    from marl.executors.ray import RayExecutor

    return RayExecutor.from_config(config)
