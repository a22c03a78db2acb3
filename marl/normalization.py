"""Running statistics: exact running mean and variance (Chan et al.'s parallel update) and a value-target normaliser."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

__all__ = ["ValueNormalizer", "merge_moments"]


def merge_moments(count: int, mean: Any, m2: Any, rows: np.ndarray) -> tuple[int, Any, Any]:
    """(count, mean, sum of squared deviations) with `rows` folded in along axis 0 (Chan et al.'s
    parallel update): scalars for 1-D rows, per-feature arrays for `[B, d]` rows."""
    n = len(rows)
    batch_mean = rows.mean(axis=0)
    batch_m2 = ((rows - batch_mean) ** 2).sum(axis=0)
    total = count + n
    delta = batch_mean - mean
    return total, mean + delta * n / total, m2 + (batch_m2 + delta * delta * count * n / total)


class ValueNormalizer:
    """Running mean and variance of the value targets (returns), to standardise what the critic predicts.

    Statistics are exact over everything seen (Chan et al.'s parallel update of count, mean and
    sum of squared deviations). Before the first update it is the identity.
    """

    def __init__(self) -> None:
        """No data seen yet: mean 0, variance 1."""
        self.count = 0
        self.mean = 0.0
        self.m2 = 0.0  # sum of squared deviations from the mean

    @property
    def std(self) -> float:
        """The running standard deviation (1 before any data; never below 1e-4)."""
        if self.count == 0:
            return 1.0
        return max(math.sqrt(self.m2 / self.count), 1e-4)

    def update(self, values: np.ndarray) -> None:
        """Fold a batch of targets into the statistics."""
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if values.size == 0:
            return
        self.count, mean, m2 = merge_moments(self.count, self.mean, self.m2, values)
        self.mean, self.m2 = float(mean), float(m2)

    def normalize(self, values: np.ndarray | torch.Tensor) -> Any:
        """(x − mean) / std."""
        return (values - self.mean) / self.std

    def denormalize(self, values: np.ndarray | torch.Tensor) -> Any:
        """x · std + mean."""
        return values * self.std + self.mean

    def state_dict(self) -> dict[str, Any]:
        """Count, mean and sum of squared deviations."""
        return {"count": self.count, "mean": self.mean, "m2": self.m2}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`."""
        self.count, self.mean, self.m2 = int(state["count"]), float(state["mean"]), float(state["m2"])
