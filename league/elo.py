"""Elo ratings of league members from the payoff table (games.ratings.fit_elo on expected scores).

A member's expected score against another is its mean return mapped linearly from
[-M, M] to [0, 1], where M is the largest absolute mean return in the table (so +-1 games map as
(1 + mean) / 2), averaged over the seat orders that were evaluated — the same mapping
`league.win_rates.WinRates.from_payoffs` uses for matchmaking. Each evaluated pair counts as
`virtual_games` games with that expected score: exact tables have no game count, and the ratings
(a Bradley-Terry fit, Elo scale, mean 0) do not depend on it except through the fit's tiny prior;
the standard deviations do, so they are reported only for sampled tables, where
`virtual_games` is replaced by the pair's real number of episodes.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from league.win_rates import WinRates


def member_elo(table: Any, populations: Sequence[Any], seat_population: Sequence[int],
               virtual_games: float = 100.0) -> dict[str, Any] | None:
    """``{"names", "ratings"}`` of every member (Elo scale, mean 0); None unless two seats and a complete table."""
    from games.ratings import fit_elo

    if table.num_players != 2 or not table.is_complete() or sum(len(p) for p in populations) < 2:
        return None
    scale = float(np.nanmax(np.abs(table.mean))) or 1.0
    rates = WinRates.from_payoffs(table, list(populations), list(seat_population), return_range=(-scale, scale))
    matrix = np.nan_to_num(np.asarray(rates.matrix, dtype=np.float64), nan=0.0)
    np.fill_diagonal(matrix, 0.0)
    played = ~np.isnan(np.asarray(rates.matrix, dtype=np.float64))
    np.fill_diagonal(played, False)
    games = np.where(played, virtual_games, 0.0)
    fit = fit_elo(matrix * games, names=list(rates.ids))
    return {
        "names": list(rates.ids),
        "ratings": [float(r) for r in fit.ratings],
    }
