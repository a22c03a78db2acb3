"""Result types shared by the game layer's evaluators."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class ExploitabilityResult:
    """Distance of a profile from equilibrium.

    Convention (written down once, used everywhere):
    NashConv = sum over players p of (best-response value_p - value_p);
    exploitability = NashConv / N, which equals OpenSpiel's `exploitability` for
    two-player zero-sum games.
    """

    nash_conv: float
    exploitability: float
    values: list[float]
    best_response_values: list[float]
    gains: list[float] = field(default_factory=list)

    def to_dict(self) -> dict:
        """JSON-ready form, as printed by `marl eval exploitability --json`."""
        return {
            "nash_conv": self.nash_conv,
            "exploitability": self.exploitability,
            "values": list(self.values),
            "best_response_values": list(self.best_response_values),
            "gains": list(self.gains),
        }

    @staticmethod
    def from_values(values: list[float], best_response_values: list[float]) -> "ExploitabilityResult":
        """Build the result from per-player values and best-response values."""
        gains = [float(b - v) for v, b in zip(values, best_response_values)]
        nash_conv = float(sum(gains))
        return ExploitabilityResult(
            nash_conv=nash_conv,
            exploitability=nash_conv / len(values),
            values=[float(v) for v in values],
            best_response_values=[float(b) for b in best_response_values],
            gains=gains,
        )
