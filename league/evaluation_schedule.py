"""Where to spend payoff samples: uniform and bandit schedules for a sampled two-player zero-sum meta-game.

A league that cannot compute its payoff table exactly estimates it from episodes, and every
episode costs as much as a training step. Sampling every matchup equally (the uniform schedule,
today's self-play evaluation) spends most episodes on matchups the meta-strategy never plays.
The bandit schedule here spends them where the meta-game's uncertainty matters (seed A13.194's
exploration applied to evaluation, in the spirit of Rowland et al. 2019, "Multiagent evaluation
under incomplete information", who choose the matchups to sample by their confidence bounds).

Both schedules fill a `league.payoffs.PayoffTable` (mean and 95% half-width H of every matchup,
seat 0's return M; the game is zero-sum, so seat 1's is −M) and stop by the same rule:

1. The meta-strategy (σ_r, σ_c) is the Nash equilibrium of the estimated table M̂
   (`games.nash_lp.zero_sum_lp`), as a PSRO league with the ``nash`` meta-solver computes it.
2. If every true entry lies within its interval, σ's NashConv in the true meta-game is at most
   B = max_i [(M̂ σ_c)_i + Σ_j σ_c(j) H_ij] − min_j [(σ_r M̂)_j − Σ_i σ_r(i) H_ij], the best
   row deviation's optimistic value minus the best column deviation's (`nash_conv_bound`).
3. Sampling stops when B ≤ ε: the meta-strategy is an ε-equilibrium of every table the
   intervals allow, so more samples could not change it by more than ε.

Schedules, one matchup (and a chunk of episodes on it) per round:

- ``uniform``: the matchup with the fewest samples (round robin: equal counts).
- ``bandit``: the matchup with the largest term of B: σ_c(j)·H_{i*j} along the row i* attaining
  the first maximum, σ_r(i)·H_{ij*} along the column j* attaining the minimum. It samples only
  where a tighter interval lowers the bound (the meta-strategy's support and its best
  deviations); a matchup neither side plays nor deviates to is never sampled past its start.

Every matchup first gets ``min_samples`` episodes, so each has an interval (a normal interval
from a handful of samples can be too narrow; ``min_samples`` is the guard).

`openspiel_sampler` plays episodes of tabular members of a turn-based OpenSpiel game with
pyspiel (chance, then each seat's table at its information state), the sampler the bench uses
on the populations of a PSRO run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from games.nash_lp import zero_sum_lp
from league.errors import LeagueError
from league.payoffs import PayoffTable

__all__ = ["SCHEDULES", "Evaluation", "evaluate_meta_game", "nash_conv_bound", "openspiel_sampler", "sample_until_bound"]

SCHEDULES = ("uniform", "bandit")

# sample(row, column, episodes, rng) -> returns [episodes, 2] of row member (seat 0) against column member (seat 1).
Sampler = Callable[[int, int, int, np.random.Generator], np.ndarray]


def nash_conv_bound(mean: np.ndarray, half: np.ndarray, row: np.ndarray, col: np.ndarray) -> tuple[float, dict]:
    """B of step 2 for seat 0's table `mean` [n, m], half-widths `half`, strategies `row` [n], `col` [m].

    Also returns the parts: the rows' optimistic values and the columns' pessimistic values (for
    seat 0) against the other side's strategy, and the arg-max row and arg-min column.
    """
    rows = mean @ col + half @ col
    cols = row @ mean - row @ half
    i, j = int(np.argmax(rows)), int(np.argmin(cols))
    return float(rows[i] - cols[j]), {"row_values": rows, "column_values": cols, "row": i, "column": j}


def _choose(schedule: str, table: PayoffTable, row: np.ndarray, col: np.ndarray, parts: dict) -> tuple[int, int]:
    count = table.count
    if schedule == "uniform":
        flat = int(np.argmin(count))
        return tuple(int(v) for v in np.unravel_index(flat, count.shape))  # type: ignore[return-value]
    half = table.half_width[0]
    i, j = parts["row"], parts["column"]
    along_row = col * half[i, :]  # the terms of the row's optimistic value
    along_col = row * half[:, j]  # the terms of the column's pessimistic value
    if along_row.max() >= along_col.max():
        return i, int(np.argmax(along_row))
    return int(np.argmax(along_col)), j


@dataclass
class Evaluation:
    """What `evaluate_meta_game` returns."""

    schedule: str
    samples: int  # episodes played
    stopped: bool  # the bound fell to epsilon (else the budget ran out)
    bound: float  # B at the end
    meta_strategy: tuple[np.ndarray, np.ndarray]
    table: PayoffTable
    trace: list[dict[str, float]] = field(default_factory=list)  # (samples, bound) as sampling went on


def _check(schedule: str, epsilon: float, min_samples: int, chunk: int, budget: int) -> None:
    if schedule not in SCHEDULES:
        raise LeagueError(f"schedule must be one of {', '.join(SCHEDULES)}, got {schedule!r}")
    if not epsilon > 0 or min_samples < 2 or chunk < 1 or budget < 1:
        raise LeagueError("epsilon must be > 0, min_samples >= 2, chunk >= 1 and budget >= 1")


def sample_until_bound(table: PayoffTable, sample: Sampler, schedule: str, epsilon: float, rng: np.random.Generator,
                       *, budget: int = 1_000_000, min_samples: int = 10, chunk: int = 20,
                       trace_every: int = 1000) -> Evaluation:
    """Fill a two-seat `table` by sampling until its Nash meta-strategy's bound B ≤ `epsilon` or `budget` episodes.

    Matchups with fewer than `min_samples` episodes (new members' rows and columns) are brought
    up to it first; those episodes count towards the budget. `table` keeps what was sampled
    before (a league's table grows by a row and a column a generation).
    """
    _check(schedule, epsilon, min_samples, chunk, budget)
    if table.num_players != 2 or min(table.sizes) < 1 or table.exact.any():
        raise LeagueError("sampling needs a two-seat table of sampled matchups with at least one member a seat")
    samples = 0
    for i in range(table.sizes[0]):
        for j in range(table.sizes[1]):
            missing = min_samples - int(table.count[i, j])
            if missing > 0:
                table.add_samples((i, j), sample(i, j, missing, rng))
                samples += missing
    trace: list[dict[str, float]] = []
    next_trace = 0
    while True:
        _, row, col = zero_sum_lp(table.mean[0])
        bound, parts = nash_conv_bound(table.mean[0], table.half_width[0], row, col)
        if samples >= next_trace:
            trace.append({"samples": samples, "bound": bound})
            next_trace = samples + trace_every
        if bound <= epsilon or samples >= budget:
            trace.append({"samples": samples, "bound": bound})
            return Evaluation(schedule, samples, bound <= epsilon, bound, (row, col), table, trace)
        i, j = _choose(schedule, table, row, col, parts)
        table.add_samples((i, j), sample(i, j, chunk, rng))
        samples += chunk


def evaluate_meta_game(sample: Sampler, sizes: Sequence[int], schedule: str, epsilon: float, *, budget: int = 1_000_000,
                       min_samples: int = 10, chunk: int = 20, seed: int = 0, trace_every: int = 1000) -> Evaluation:
    """Estimate an n × m zero-sum meta-game from scratch by sampling until its bound B ≤ `epsilon` (`sample_until_bound`)."""
    _check(schedule, epsilon, min_samples, chunk, budget)
    if len(sizes) != 2 or min(sizes) < 1:
        raise LeagueError(f"the meta-game needs two seats with at least one member each, got sizes {tuple(sizes)}")
    return sample_until_bound(PayoffTable(2, sizes), sample, schedule, epsilon, np.random.default_rng(seed),
                              budget=budget, min_samples=min_samples, chunk=chunk, trace_every=trace_every)


def openspiel_sampler(game: Any, row_tables: Sequence[dict[str, Sequence[float]]],
                      column_tables: Sequence[dict[str, Sequence[float]]]) -> Sampler:
    """Episodes of a two-player turn-based pyspiel `game`: row member i in seat 0, column member j in seat 1.

    Each table maps an information-state string to probabilities over the game's actions (the
    league's `TabularPolicy.table`).
    """
    if game.num_players() != 2:
        raise LeagueError("openspiel_sampler needs a two-player game")
    cumulative = [[{key: np.cumsum(np.asarray(row, dtype=np.float64)) for key, row in table.items()} for table in seat]
                  for seat in (row_tables, column_tables)]

    def sample(i: int, j: int, episodes: int, rng: np.random.Generator) -> np.ndarray:
        seats = (cumulative[0][i], cumulative[1][j])
        out = np.empty((episodes, 2))
        for e in range(episodes):
            state = game.new_initial_state()
            while not state.is_terminal():
                if state.is_chance_node():
                    outcomes, probs = zip(*state.chance_outcomes())
                    pick = int(np.searchsorted(np.cumsum(probs), rng.random() * sum(probs), side="right"))
                    state.apply_action(outcomes[min(pick, len(outcomes) - 1)])
                    continue
                player = state.current_player()
                row = seats[player][state.information_state_string(player)]
                action = int(np.searchsorted(row, rng.random() * row[-1], side="right"))
                state.apply_action(min(action, len(row) - 1))
            out[e] = state.returns()
        return out

    return sample
