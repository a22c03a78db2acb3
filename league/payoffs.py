"""The payoff table of a league, the exact models behind leagues, and the sequence form of a game tree.

`PayoffTable` holds, for every matchup (one member per seat) and every seat, the mean return,
how it was measured (exactly, or from a number of sampled episodes) and a 95% confidence
half-width (0 for exact entries). Axis s of its arrays indexes the members that can sit in
seat s, so a two-population game has a ``[N, n_0, n_1]`` table and a symmetric one-population
game an ``[N, n, n]`` table. It grows as members join; only the new entries are evaluated
(`new_blocks` names them; `league.backends.payoff_block_job` evaluates them).

`SequenceForm` is the *sequence form* of a turn-based OpenSpiel game tree (realisation plans),
built by `games.sequence_form` and raising LeagueError here. Each member's policy is turned into
its realisation plan x[seq] = product of its own action probabilities along the sequence, and
the value of a matchup is Σ_z c(z) u(z) Π_p x_p[seq_p(z)] over terminal histories z (chance
reach c). This is exactly what ``pyspiel.expected_returns`` computes history by history (the
tests check them against each other), but one tree walk serves every matchup, so a whole row of
the table is a single matrix product.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, Sequence

import numpy as np

from games import sequence_form as games_sequence_form
from league.errors import LeagueError, LeagueStateError

# z of a two-sided 95% normal confidence interval, for entries estimated from samples.
_Z95 = 1.959963984540054


# --- game resolution (shared by every job; cached per process) ---------------------------------


@lru_cache(maxsize=32)
def exact_model(game_id: str) -> Any:
    """The exact model behind a registered game id (NormalFormGame, MarkovGame or pyspiel.Game), cached per process."""
    import games

    spec = games.spec(game_id)
    if spec.exact_model not in ("normal-form", "openspiel", "markov"):
        raise LeagueError(
            f"game {game_id!r} has exact model {spec.exact_model!r}; the exact league needs a normal-form, "
            "Markov or OpenSpiel game"
        )
    return games.model(game_id)


# --- the sequence form of an OpenSpiel game ------------------------------------------------------


SequenceForm = games_sequence_form.SequenceForm


def sequence_form(game: Any) -> SequenceForm:
    """The sequence form of a turn-based, perfect-recall OpenSpiel game (`games.sequence_form`'s cache; LeagueError for any other)."""
    try:
        return games_sequence_form.sequence_form(game)
    except games_sequence_form.SequenceFormError as error:
        raise LeagueError(str(error)) from None


# --- evaluation jobs ------------------------------------------------------------------------------


def new_blocks(old_sizes: Sequence[int], new_sizes: Sequence[int]) -> list[list[range]]:
    """Disjoint blocks of member indices (one range per seat) that cover the entries a table gained.

    Block s holds the old members in seats before s, the new members in seat s and all members in
    seats after s, so every new matchup is in exactly one block.
    """
    blocks = []
    for seat, (old, new) in enumerate(zip(old_sizes, new_sizes)):
        if new == old:
            continue
        block = [range(0, o) for o in old_sizes[:seat]] + [range(old, new)] + [range(0, n) for n in new_sizes[seat + 1 :]]
        if all(len(r) for r in block):
            blocks.append(block)
    return blocks


# --- the table ---------------------------------------------------------------------------------------


class PayoffTable:
    """Per matchup (one member per seat) and per seat: mean return, sample count, 95% half-width, exactness."""

    ARRAYS = ("mean", "count", "half_width", "exact", "m2")

    def __init__(self, num_players: int, sizes: Sequence[int] | None = None) -> None:
        if num_players < 2:
            raise LeagueError(f"a payoff table needs at least 2 seats, got {num_players}")
        self.num_players = int(num_players)
        shape = tuple(int(s) for s in (sizes if sizes is not None else [0] * num_players))
        if len(shape) != self.num_players:
            raise LeagueError(f"a {num_players}-seat payoff table needs {num_players} sizes, got {len(shape)}")
        self.mean = np.full((self.num_players, *shape), np.nan)
        self.half_width = np.full((self.num_players, *shape), np.nan)
        # Sum of squared deviations per seat: what merging later sampled batches needs (Chan et al.).
        self.m2 = np.zeros((self.num_players, *shape))
        self.count = np.zeros(shape, dtype=np.int64)
        self.exact = np.zeros(shape, dtype=bool)

    @property
    def sizes(self) -> tuple[int, ...]:
        """Number of members per seat."""
        return tuple(int(s) for s in self.count.shape)

    def grow(self, sizes: Sequence[int]) -> None:
        """Make room for new members (sizes never shrink); new entries are empty."""
        sizes = tuple(int(s) for s in sizes)
        if len(sizes) != self.num_players or any(n < o for n, o in zip(sizes, self.sizes)):
            raise LeagueError(f"payoff table cannot go from sizes {self.sizes} to {sizes}")
        if sizes == self.sizes:
            return
        region = tuple(slice(0, s) for s in self.sizes)
        for name, fill in (("mean", np.nan), ("half_width", np.nan), ("m2", 0.0)):
            grown = np.full((self.num_players, *sizes), fill)
            grown[(slice(None), *region)] = getattr(self, name)
            setattr(self, name, grown)
        count = np.zeros(sizes, dtype=np.int64)
        count[region] = self.count
        exact = np.zeros(sizes, dtype=bool)
        exact[region] = self.exact
        self.count, self.exact = count, exact

    def filled(self) -> np.ndarray:
        """Boolean array [n_0, ..., n_{N-1}]: entries that have been evaluated."""
        return self.exact | (self.count > 0)

    def is_complete(self) -> bool:
        """True when every matchup has been evaluated."""
        return bool(self.filled().all())

    def set_exact(self, block: Sequence[Sequence[int]], values: Any) -> None:
        """Record exact values [N, k_0, ...] for the block of member indices (one sequence per seat)."""
        values = np.asarray(values, dtype=np.float64)
        index = np.ix_(*[np.asarray(list(b), dtype=np.int64) for b in block])
        expected = (self.num_players, *(len(b) for b in block))
        if values.shape != expected:
            raise LeagueError(f"exact payoffs have shape {values.shape}, expected {expected}")
        if not np.all(np.isfinite(values)):
            raise LeagueError("exact payoffs contain a non-finite value")
        for seat in range(self.num_players):
            self.mean[seat][index] = values[seat]
            self.half_width[seat][index] = 0.0
            self.m2[seat][index] = 0.0
        self.exact[index] = True
        self.count[index] = 0

    def add_samples(self, entry: Sequence[int], returns: Any) -> None:
        """Merge sampled episode returns [n, N] of one matchup into its mean and confidence half-width."""
        entry = tuple(int(i) for i in entry)
        returns = np.asarray(returns, dtype=np.float64)
        if returns.ndim != 2 or returns.shape[1] != self.num_players or len(returns) == 0:
            raise LeagueError(f"sampled returns must have shape [episodes, {self.num_players}], got {returns.shape}")
        if not np.all(np.isfinite(returns)):
            raise LeagueError("sampled returns contain a non-finite value")
        if self.exact[entry]:
            raise LeagueError(f"matchup {entry} is known exactly; samples would only add noise")
        n_a, n_b = int(self.count[entry]), len(returns)
        mean_b = returns.mean(axis=0)
        m2_b = ((returns - mean_b) ** 2).sum(axis=0)
        cell = (slice(None), *entry)
        if n_a == 0:
            mean, m2 = mean_b, m2_b
        else:
            # Chan, Golub & LeVeque's pairwise update: exact for any split of the samples.
            mean_a, m2_a = self.mean[cell], self.m2[cell]
            delta = mean_b - mean_a
            total = n_a + n_b
            mean = mean_a + delta * n_b / total
            m2 = m2_a + m2_b + delta**2 * n_a * n_b / total
        n = n_a + n_b
        self.mean[cell] = mean
        self.m2[cell] = m2
        self.count[entry] = n
        variance = m2 / (n - 1) if n > 1 else np.full(self.num_players, np.inf)
        self.half_width[cell] = _Z95 * np.sqrt(variance / n)

    def values(self) -> np.ndarray:
        """The mean returns [N, n_0, ...] of a complete table (the meta-game's payoffs)."""
        if not self.is_complete():
            raise LeagueError(f"the payoff table has {int((~self.filled()).sum())} unevaluated matchups")
        return self.mean.copy()

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The arrays to save (an .npz without pickled objects)."""
        return {name: getattr(self, name) for name in self.ARRAYS}

    @staticmethod
    def from_arrays(arrays: dict[str, np.ndarray], where: str) -> "PayoffTable":
        """Rebuild a table from `to_arrays()`, checking shapes and dtypes (LeagueStateError naming `where`)."""
        missing = [name for name in PayoffTable.ARRAYS if name not in arrays]
        if missing:
            raise LeagueStateError(f"{where}: payoff arrays {missing} are missing")
        count = np.asarray(arrays["count"])
        exact = np.asarray(arrays["exact"])
        if count.dtype.kind not in "iu" or count.ndim < 2:
            raise LeagueStateError(f"{where}: payoff array 'count': expected integers of 2 or more dimensions, "
                                   f"got {count.dtype} of shape {count.shape}")
        if exact.dtype != np.bool_ or exact.shape != count.shape:
            raise LeagueStateError(f"{where}: payoff array 'exact': expected bool of shape {count.shape}, "
                                   f"got {exact.dtype} of shape {exact.shape}")
        table = PayoffTable(count.ndim, count.shape)
        for name in ("mean", "half_width", "m2"):
            array = np.asarray(arrays[name])
            if array.shape != (count.ndim, *count.shape) or array.dtype.kind != "f":
                raise LeagueStateError(f"{where}: payoff array {name!r}: expected floats of shape "
                                       f"{(count.ndim, *count.shape)}, got {array.dtype} of shape {array.shape}")
            setattr(table, name, array.astype(np.float64))
        table.count = count.astype(np.int64)
        table.exact = exact.astype(bool)
        table._check_values(where)
        return table

    def _check_values(self, where: str) -> None:
        """LeagueStateError naming the array unless the loaded values are ones this class could have written."""
        if (self.count < 0).any():
            raise LeagueStateError(f"{where}: payoff array 'count' has a negative entry ({int(self.count.min())})")
        if (self.exact & (self.count > 0)).any():
            raise LeagueStateError(f"{where}: payoff arrays 'exact' and 'count': an exact entry has sampled counts")
        filled = self.filled()
        # Unevaluated entries hold NaN means and half-widths; evaluated ones a finite mean and a
        # half-width >= 0 (infinite after a single sample); m2 is a finite sum of squares everywhere.
        if not np.isfinite(self.mean[:, filled]).all():
            raise LeagueStateError(f"{where}: payoff array 'mean' has a non-finite entry at an evaluated matchup")
        half_width = self.half_width[:, filled]
        if np.isnan(half_width).any() or (half_width < 0).any():
            raise LeagueStateError(f"{where}: payoff array 'half_width' has a NaN or negative entry at an evaluated matchup")
        if (self.half_width[:, self.exact] != 0).any():
            raise LeagueStateError(f"{where}: payoff array 'half_width' is not 0 at an exact matchup")
        if not np.isfinite(self.m2).all() or (self.m2 < 0).any():
            raise LeagueStateError(f"{where}: payoff array 'm2' has a non-finite or negative entry")

    def equals(self, other: "PayoffTable") -> bool:
        """Bit-for-bit equality of every array (NaN equal to NaN)."""
        return self.sizes == other.sizes and all(
            np.array_equal(getattr(self, name), getattr(other, name), equal_nan=getattr(self, name).dtype.kind == "f")
            for name in self.ARRAYS
        )

    def summary(self) -> dict[str, Any]:
        """Sizes and how many entries are exact, sampled or missing."""
        filled = self.filled()
        return {
            "sizes": list(self.sizes),
            "exact": int(self.exact.sum()),
            "sampled": int((self.count > 0).sum()),
            "missing": int((~filled).sum()),
            "max_half_width": float(np.nanmax(self.half_width)) if filled.any() else math.nan,
        }
