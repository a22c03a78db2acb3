"""Win rates between league members: P[row beats column], read off a sampled payoff table.

`WinRates` is everything matchmaking (`league.matchmaking`) decides from. `WinRates.from_payoffs`
maps each mean return of a `PayoffTable` linearly from ``return_range`` (default [-1, 1], i.e.
``(1 + mean) / 2`` for +-1 zero-sum games) to [0, 1] and averages the two seat orders where both
were evaluated; a matrix may also be given directly. A pair that has never been played has win
rate 0.5 (`UNPLAYED_WIN_RATE`: no evidence either way). A loop that measures a live learner's
results adds its row with `WinRates.with_row`.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from league.errors import LeagueError
from league.payoffs import PayoffTable
from league.population import Population

__all__ = ["UNPLAYED_WIN_RATE", "WinRates"]

UNPLAYED_WIN_RATE = 0.5


class WinRates:
    """P[row beats column] over league ids; NaN marks an unplayed pair, read as 0.5.

    ``counts[row, column]`` is the number of episodes behind each rate (0 where unknown): what the
    bandit matchmaking weightings (`league.matchmaking.pfsp_weights`, ``thompson`` and ``ucb``)
    need besides the rates.
    """

    def __init__(self, ids: Sequence[str], matrix: Any, counts: Any = None) -> None:
        ids = [str(i) for i in ids]
        if len(set(ids)) != len(ids):
            raise LeagueError(f"win-rate ids are not unique: {ids}")
        values = np.asarray(matrix, dtype=np.float64)
        if values.shape != (len(ids), len(ids)):
            raise LeagueError(f"a win-rate matrix for {len(ids)} ids must be {len(ids)}x{len(ids)}, got {values.shape}")
        known = values[~np.isnan(values)]
        if np.any(~np.isfinite(known)) or np.any(known < 0.0) or np.any(known > 1.0):
            raise LeagueError("win rates must lie in [0, 1] (NaN for unplayed pairs)")
        games = np.zeros(values.shape) if counts is None else np.asarray(counts, dtype=np.float64)
        if games.shape != values.shape or not np.all(np.isfinite(games)) or np.any(games < 0):
            raise LeagueError(f"episode counts must be a {values.shape} array of numbers >= 0")
        self.ids = ids
        self.index = {member_id: position for position, member_id in enumerate(ids)}
        self.matrix = values
        self.counts = games

    def __contains__(self, member_id: object) -> bool:
        return member_id in self.index

    def known(self, row: str | None, column: str | None) -> float | None:
        """P[row beats column], or None when either id is unknown or the pair was never played."""
        if row is None or column is None or row not in self.index or column not in self.index:
            return None
        value = self.matrix[self.index[row], self.index[column]]
        return None if math.isnan(value) else float(value)

    def rate(self, row: str | None, column: str) -> float:
        """P[row beats column]; 0.5 when either id is unknown or the pair was never played."""
        value = self.known(row, column)
        return UNPLAYED_WIN_RATE if value is None else value

    def games(self, row: str | None, column: str) -> float:
        """The episodes behind P[row beats column] (0 when either id is unknown or the pair was never played)."""
        if row is None or row not in self.index or column not in self.index:
            return 0.0
        return float(self.counts[self.index[row], self.index[column]])

    def rates(self, row: str | None, columns: Iterable[str]) -> np.ndarray:
        """`rate` for each column."""
        return np.array([self.rate(row, c) for c in columns], dtype=np.float64)

    def with_row(self, row_id: str, rates: Mapping[str, float], counts: Mapping[str, float] | None = None) -> "WinRates":
        """A copy with `row_id` added (or overwritten): its win rates, and 1 - rate as the columns'; `counts` their episodes."""
        ids = list(self.ids)
        if row_id not in self.index:
            ids.append(row_id)
        matrix = np.full((len(ids), len(ids)), np.nan)
        matrix[: len(self.ids), : len(self.ids)] = self.matrix
        games = np.zeros((len(ids), len(ids)))
        games[: len(self.ids), : len(self.ids)] = self.counts
        position = ids.index(row_id)
        for column, value in rates.items():
            if column not in self.index and column != row_id:
                raise LeagueError(f"win rate against unknown id {column!r}")
            value = float(value)
            if not 0.0 <= value <= 1.0:
                raise LeagueError(f"win rate {value} of {row_id!r} against {column!r} is not in [0, 1]")
            other = ids.index(column)
            matrix[position, other] = value
            matrix[other, position] = 1.0 - value
            games[position, other] = games[other, position] = float((counts or {}).get(column, 0.0))
        return WinRates(ids, matrix, games)

    @staticmethod
    def from_payoffs(
        table: PayoffTable,
        populations: Population | Sequence[Population],
        seat_population: Sequence[int] | None = None,
        return_range: tuple[float, float] = (-1.0, 1.0),
    ) -> "WinRates":
        """Win rates of a two-seat table: mean return mapped from `return_range` to [0, 1], clipped.

        The row member's return is read in each seat it can sit in against the column member; the
        evaluated seat orders are averaged; a pair evaluated in neither stays NaN (reads 0.5).
        `seat_population` defaults to [0, 0] for one population (symmetric game), [0, 1] for two.
        """
        pops = [populations] if isinstance(populations, Population) else list(populations)
        if table.num_players != 2:
            raise LeagueError(f"matchmaking pairs two players; the payoff table has {table.num_players} seats")
        if seat_population is None:
            seat_population = [0, 0] if len(pops) == 1 else [0, 1]
        seat_population = [int(s) for s in seat_population]
        if len(seat_population) != 2 or any(not 0 <= s < len(pops) for s in seat_population):
            raise LeagueError(f"seat_population {seat_population} does not name the {len(pops)} populations")
        low, high = (float(v) for v in return_range)
        if not (math.isfinite(low) and math.isfinite(high) and high > low):
            raise LeagueError(f"return_range must be finite with high > low, got {return_range}")
        sizes = tuple(len(pops[s]) for s in seat_population)
        if table.sizes != sizes:
            raise LeagueError(f"payoff table sizes {table.sizes} do not match the populations' {sizes}")
        ids = [m.id for pop in pops for m in pop]
        offset, start = {}, 0
        for position, pop in enumerate(pops):
            offset[position] = start
            start += len(pop)
        total = np.zeros((len(ids), len(ids)))
        seen = np.zeros((len(ids), len(ids)))
        games = np.zeros((len(ids), len(ids)))
        filled = table.filled()
        for seat in (0, 1):
            # values[a, b]: return of the member a sitting in `seat` against b in the other seat.
            values = table.mean[seat] if seat == 0 else table.mean[seat].T
            mask = filled if seat == 0 else filled.T
            rows = offset[seat_population[seat]] + np.arange(values.shape[0])
            cols = offset[seat_population[1 - seat]] + np.arange(values.shape[1])
            rate = np.clip((np.where(mask, values, 0.0) - low) / (high - low), 0.0, 1.0)
            total[np.ix_(rows, cols)] += np.where(mask, rate, 0.0)
            seen[np.ix_(rows, cols)] += mask
            games[np.ix_(rows, cols)] += table.count if seat == 0 else table.count.T
        with np.errstate(invalid="ignore", divide="ignore"):
            matrix = np.where(seen > 0, total / np.maximum(seen, 1), np.nan)
        return WinRates(ids, matrix, games)
