"""The sequence form of a turn-based OpenSpiel game tree, and the sequence-form LP of two-player zero-sum games.

`SequenceForm` describes a turn-based, perfect-recall game tree by each player's *sequences*
(the empty sequence, then "information state I, action a" for every I and legal a). A policy is
turned into its realisation plan x[seq] = product of its own action probabilities along the
sequence, and the value of a profile is Σ_z c(z) u(z) Π_p x_p[seq_p(z)] over terminal histories
z (chance reach c): what ``pyspiel.expected_returns`` computes history by history, but one tree
walk serves every profile.

`solve_lp` is the sequence-form linear program of Koller, Megiddo & von Stengel (1996, "Efficient
computation of equilibria for extensive two-person games"): with player 0's payoff matrix A
(A[s, t] = Σ c(z) u_0(z) over the terminal histories whose last sequences are s and t) and the
realisation-plan constraints E x = e, x >= 0 (player 0) and F y = f, y >= 0 (player 1),

    max_{x, q}  f^T q   subject to   F^T q <= A^T x,   E x = e,   x >= 0   (q free)

is player 0's max-min realisation plan x, the value f^T q = q_0 of the game for player 0, and
its dual variables on the rows F^T q <= A^T x are player 1's min-max realisation plan y
(the dual of player 1's inner minimisation, folded into one LP). scipy's HiGHS dual simplex solves
it on sparse matrices. Plans become behavioural policies by pi(a | I) = x[I a] / x[parent(I)],
uniform over the legal actions where the player's own reach of I is zero (any choice there leaves
every value unchanged).

The reference text has no section on extensive-form games or the sequence form; the closest are
A13.259 (the Markov game), A13.260 (Nash equilibrium: no player gains by deviating alone) and
A13.262 (two-player zero-sum games, where self-play targets the Nash equilibrium that this LP
computes exactly).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from games.errors import PolicyError, SolverError

_CACHE_SIZE = 8
# HiGHS tolerances: tight enough that Leduc poker's equilibrium is exploitable by < 1e-8.
_HIGHS_OPTIONS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}


class SequenceFormError(SolverError):
    """A game the sequence form or its LP does not apply to (simultaneous moves, imperfect recall, not two-player zero-sum, ...)."""


@dataclass(frozen=True)
class SequenceForm:
    """One player-indexed description of a turn-based OpenSpiel game tree, built by one walk.

    Per player p: `keys[p]` its information states (parents before children), `parent[p][i]` the
    sequence that leads to information state i (0 is the empty sequence), `sequence[p][i, a]` the
    sequence "i then a" (-1 where a is illegal), `levels[p]` the information states grouped by
    how many own decisions precede them. Per terminal outcome: each player's last sequence and
    the chance-weighted returns, summed over terminal histories that share all sequences.
    """

    num_players: int
    num_actions: int
    keys: tuple[tuple[str, ...], ...]
    index: tuple[dict[str, int], ...]
    parent: tuple[np.ndarray, ...]
    sequence: tuple[np.ndarray, ...]
    legal: tuple[np.ndarray, ...]
    legal_actions: tuple[tuple[tuple[int, ...], ...], ...]
    levels: tuple[tuple[np.ndarray, ...], ...]
    num_sequences: tuple[int, ...]
    terminal_sequences: np.ndarray  # [T, N] int
    terminal_values: np.ndarray  # [T, N] float: Σ chance reach * returns

    def probabilities(self, player: int, tables: Sequence[Any]) -> np.ndarray:
        """Stack the tables' rows at `player`'s information states -> [K, I, A] (PolicyError on a gap)."""
        keys = self.keys[player]
        rows = np.empty((len(tables), len(keys), self.num_actions), dtype=np.float64)
        for k, table in enumerate(tables):
            if not isinstance(table, dict):
                raise PolicyError(f"a policy of player {player} is a {type(table).__name__}, not a table")
            try:
                rows[k] = [table[key] for key in keys]
            except KeyError as error:
                raise PolicyError(f"a policy of player {player} lacks information state {error.args[0]!r}") from None
            except ValueError:
                raise PolicyError(
                    f"a policy of player {player} has rows that are not {self.num_actions} probabilities"
                ) from None
        return rows

    def realization_plans(self, player: int, tables: Sequence[Any]) -> np.ndarray:
        """Realisation plans [K, S_p] of `player` for each table: x[seq] = own reach of the sequence."""
        probs = self.probabilities(player, tables)
        plans = np.zeros((len(tables), self.num_sequences[player]), dtype=np.float64)
        plans[:, 0] = 1.0
        parent, sequence = self.parent[player], self.sequence[player]
        for level in self.levels[player]:
            sub = sequence[level]
            rows, actions = np.nonzero(sub >= 0)
            infostates = level[rows]
            plans[:, sub[rows, actions]] = plans[:, parent[infostates]] * probs[:, infostates, actions]
        return plans

    def values(self, plans: Sequence[np.ndarray]) -> np.ndarray:
        """Expected returns [N, K_0, ..., K_{N-1}] of every matchup of the given realisation plans."""
        # Each player's plan read at the terminal outcomes' sequences: [K_p, T].
        reached = [plan[:, self.terminal_sequences[:, p]] for p, plan in enumerate(plans)]
        if self.num_players == 2:
            return np.stack(
                [(reached[0] * self.terminal_values[:, p]) @ reached[1].T for p in range(2)]
            )
        letters = "abcdefghijklmnopqrs"[: self.num_players]
        spec = ",".join(f"{letter}t" for letter in letters) + ",tp->p" + letters
        return np.einsum(spec, *reached, self.terminal_values, optimize=True)

    def payoff_matrix(self, player: int = 0) -> Any:
        """Two-player games: `player`'s sparse payoff matrix [S_0, S_1] over pairs of sequences (scipy CSR)."""
        from scipy import sparse

        if self.num_players != 2:
            raise SequenceFormError(f"a sequence-form payoff matrix needs two players, not {self.num_players}")
        rows, cols = self.terminal_sequences[:, 0], self.terminal_sequences[:, 1]
        shape = (self.num_sequences[0], self.num_sequences[1])
        return sparse.csr_matrix((self.terminal_values[:, player], (rows, cols)), shape=shape)

    def constraint_matrix(self, player: int) -> Any:
        """`player`'s realisation-plan constraints E [1 + I_p, S_p] (scipy CSR): E x = e_0 says x[empty] = 1 and
        that the sequences extending information state I sum to the sequence leading to I."""
        from scipy import sparse

        parent, sequence = self.parent[player], self.sequence[player]
        infostates, actions = np.nonzero(sequence >= 0)
        count = len(parent)
        rows = np.concatenate([[0], np.arange(1, count + 1), infostates + 1])
        cols = np.concatenate([[0], parent, sequence[infostates, actions]])
        data = np.concatenate([[1.0], -np.ones(count), np.ones(len(infostates))])
        return sparse.csr_matrix((data, (rows, cols)), shape=(count + 1, self.num_sequences[player]))

    def behaviour_table(self, player: int, plan: np.ndarray) -> dict[str, np.ndarray]:
        """The behavioural policy of a realisation plan [S_p]: ``{info_state_key: probs[A]}``, uniform where unreached."""
        plan = np.clip(np.asarray(plan, dtype=np.float64), 0.0, None)
        sequence, legal = self.sequence[player], self.legal[player]
        numerators = np.where(sequence >= 0, plan[np.maximum(sequence, 0)], 0.0)  # [I, A]
        totals = numerators.sum(axis=1, keepdims=True)
        uniform = legal / legal.sum(axis=1, keepdims=True)
        # Dividing by the children's sum rather than the parent's entry absorbs the LP's
        # feasibility round-off; the two agree wherever the plan satisfies E x = e.
        with np.errstate(invalid="ignore", divide="ignore"):
            probs = np.where(totals > 0.0, numerators / totals, uniform)
        return {key: row.copy() for key, row in zip(self.keys[player], probs)}


_SEQUENCE_FORMS: "OrderedDict[str, SequenceForm]" = OrderedDict()


def sequence_form(game: Any) -> SequenceForm:
    """The (cached) sequence form of a turn-based, perfect-recall OpenSpiel game."""
    cache_key = str(game)
    cached = _SEQUENCE_FORMS.get(cache_key)
    if cached is not None:
        _SEQUENCE_FORMS.move_to_end(cache_key)
        return cached
    built = build_sequence_form(game)
    _SEQUENCE_FORMS[cache_key] = built
    while len(_SEQUENCE_FORMS) > _CACHE_SIZE:
        _SEQUENCE_FORMS.popitem(last=False)
    return built


def build_sequence_form(game: Any) -> SequenceForm:
    """Walk the whole tree of a turn-based OpenSpiel game once (chance expanded) into its sequence form (uncached)."""
    import pyspiel

    from games.openspiel_env import info_state_key

    game_type = game.get_type()
    if game_type.dynamics != pyspiel.GameType.Dynamics.SEQUENTIAL:
        raise SequenceFormError(f"game {game} has simultaneous moves; its sequence form needs a turn-based game")
    if game_type.chance_mode == pyspiel.GameType.ChanceMode.SAMPLED_STOCHASTIC:
        raise SequenceFormError(f"game {game} has sampled chance; its tree cannot be walked exactly")
    num_players = game.num_players()
    num_actions = game.num_distinct_actions()
    index: list[dict[str, int]] = [{} for _ in range(num_players)]
    parents: list[list[int]] = [[] for _ in range(num_players)]
    depths: list[list[int]] = [[] for _ in range(num_players)]
    sequences: list[list[np.ndarray]] = [[] for _ in range(num_players)]
    legals: list[list[np.ndarray]] = [[] for _ in range(num_players)]
    next_sequence = [1] * num_players
    outcomes: dict[tuple[int, ...], np.ndarray] = {}

    def walk(state: Any, chance: float, seqs: tuple[int, ...], depth: tuple[int, ...]) -> None:
        if state.is_terminal():
            # returns() sums every reward of the history, so intermediate rewards are counted too.
            value = chance * np.asarray(state.returns(), dtype=np.float64)
            if seqs in outcomes:
                outcomes[seqs] += value
            else:
                outcomes[seqs] = value
            return
        if state.is_chance_node():
            for action, probability in state.chance_outcomes():
                if probability > 0.0:
                    walk(state.child(action), chance * probability, seqs, depth)
            return
        player = state.current_player()
        key = info_state_key(state, player)
        position = index[player].get(key)
        legal_actions = state.legal_actions()
        if position is None:
            position = len(parents[player])
            index[player][key] = position
            parents[player].append(seqs[player])
            depths[player].append(depth[player])
            row = np.full(num_actions, -1, dtype=np.int64)
            for action in legal_actions:
                row[action] = next_sequence[player]
                next_sequence[player] += 1
            sequences[player].append(row)
            mask = np.zeros(num_actions, dtype=bool)
            mask[legal_actions] = True
            legals[player].append(mask)
        elif parents[player][position] != seqs[player]:
            # Own reach per information state is only defined under perfect recall.
            raise SequenceFormError(f"game {game} does not have perfect recall (information state {key!r})")
        row = sequences[player][position]
        deeper = depth[:player] + (depth[player] + 1,) + depth[player + 1 :]
        for action in legal_actions:
            walk(state.child(action), chance, seqs[:player] + (int(row[action]),) + seqs[player + 1 :], deeper)

    walk(game.new_initial_state(), 1.0, (0,) * num_players, (0,) * num_players)

    def frozen(array: np.ndarray) -> np.ndarray:
        array.flags.writeable = False
        return array

    levels = []
    for player in range(num_players):
        depth_array = np.asarray(depths[player], dtype=np.int64)
        levels.append(
            tuple(frozen(np.flatnonzero(depth_array == d)) for d in range(int(depth_array.max(initial=-1)) + 1))
        )
    terminal_sequences = np.array(list(outcomes), dtype=np.int64).reshape(-1, num_players)
    terminal_values = np.array(list(outcomes.values()), dtype=np.float64).reshape(-1, num_players)
    return SequenceForm(
        num_players=num_players,
        num_actions=num_actions,
        keys=tuple(tuple(index[p]) for p in range(num_players)),
        index=tuple(index),
        parent=tuple(frozen(np.asarray(parents[p], dtype=np.int64)) for p in range(num_players)),
        sequence=tuple(
            frozen(np.stack(sequences[p]) if sequences[p] else np.zeros((0, num_actions), dtype=np.int64))
            for p in range(num_players)
        ),
        legal=tuple(
            frozen(np.stack(legals[p]) if legals[p] else np.zeros((0, num_actions), dtype=bool))
            for p in range(num_players)
        ),
        legal_actions=tuple(
            tuple(tuple(int(a) for a in np.flatnonzero(mask)) for mask in legals[p]) for p in range(num_players)
        ),
        levels=tuple(levels),
        num_sequences=tuple(next_sequence),
        terminal_sequences=frozen(terminal_sequences),
        terminal_values=frozen(terminal_values),
    )


# --- the sequence-form LP ----------------------------------------------------------------------------


@dataclass(frozen=True)
class LPSolution:
    """The sequence-form LP's answer: player 0's game value, both realisation plans and their behavioural table."""

    value: float  # the game's value for player 0 (player 1's is -value)
    plans: tuple[np.ndarray, np.ndarray]  # realisation plans [S_0], [S_1]
    table: dict[str, np.ndarray]  # {info_state_key: probs[A]} of both players
    build_seconds: float  # walking the tree into the sequence form and its sparse matrices
    lp_seconds: float  # HiGHS
    num_sequences: tuple[int, int]


def check_two_player_zero_sum(game: Any) -> None:
    """Raise SequenceFormError unless `game` is a two-player zero-sum turn-based game with information-state strings."""
    import pyspiel

    game_type = game.get_type()
    if game.num_players() != 2:
        raise SequenceFormError(f"the sequence-form LP needs a two-player game; {game} has {game.num_players()} players")
    if game_type.utility != pyspiel.GameType.Utility.ZERO_SUM:
        raise SequenceFormError(f"the sequence-form LP needs a zero-sum game; {game} is {game_type.utility.name.lower()}")
    if game_type.dynamics != pyspiel.GameType.Dynamics.SEQUENTIAL:
        raise SequenceFormError(f"the sequence-form LP needs a turn-based game; {game} has simultaneous moves "
                                "(load it through pyspiel.convert_to_turn_based)")
    if not game_type.provides_information_state_string:
        raise SequenceFormError(f"the sequence-form LP needs information-state strings (perfect recall); {game} "
                                "provides none")


def solve_lp(game: Any) -> LPSolution:
    """A Nash equilibrium of a two-player zero-sum turn-based perfect-recall OpenSpiel game, exactly, by one sparse LP.

    SequenceFormError for a game it does not apply to, SolverError if HiGHS fails. The tree walk
    is cached per game (`sequence_form`); `build_seconds` counts it when it was not.
    """
    check_two_player_zero_sum(game)
    start = time.perf_counter()
    form = sequence_form(game)
    walked = time.perf_counter() - start
    solution = solve_form(form)
    return LPSolution(
        value=solution.value,
        plans=solution.plans,
        table=solution.table,
        build_seconds=walked + solution.build_seconds,
        lp_seconds=solution.lp_seconds,
        num_sequences=solution.num_sequences,
    )


def solve_form(form: SequenceForm) -> LPSolution:
    """The sequence-form LP of a two-player zero-sum game's sequence form (`build_seconds`: the sparse matrices only)."""
    from scipy import sparse
    from scipy.optimize import linprog

    if form.num_players != 2:
        raise SequenceFormError(f"the sequence-form LP needs a two-player game, not {form.num_players} players")
    start = time.perf_counter()
    payoff = form.payoff_matrix(0)  # [S_0, S_1]
    e_matrix, f_matrix = form.constraint_matrix(0), form.constraint_matrix(1)
    s0, s1 = form.num_sequences
    rows_f = f_matrix.shape[0]
    # Variables (x [S_0], q [1 + I_1]); linprog minimises, so the objective is -q_0 = -f^T q.
    objective = np.zeros(s0 + rows_f)
    objective[s0] = -1.0
    a_ub = sparse.hstack([-payoff.T, f_matrix.T], format="csr")
    a_eq = sparse.hstack([e_matrix, sparse.csr_matrix((e_matrix.shape[0], rows_f))], format="csr")
    b_eq = np.zeros(e_matrix.shape[0])
    b_eq[0] = 1.0
    bounds = [(0.0, None)] * s0 + [(None, None)] * rows_f
    built = time.perf_counter()
    result = linprog(objective, A_ub=a_ub, b_ub=np.zeros(s1), A_eq=a_eq, b_eq=b_eq, bounds=bounds,
                     method="highs-ds", options=_HIGHS_OPTIONS)
    solved = time.perf_counter()
    if result.status != 0:
        raise SolverError(f"HiGHS did not solve the sequence-form LP: {result.message}")
    x = np.asarray(result.x[:s0], dtype=np.float64)
    # The duals of F^T q <= A^T x are player 1's realisation plan (linprog's marginals are <= 0).
    y = -np.asarray(result.ineqlin.marginals, dtype=np.float64)
    table = {**form.behaviour_table(0, x), **form.behaviour_table(1, y)}
    return LPSolution(
        value=float(-result.fun),
        plans=(x, y),
        table=table,
        build_seconds=built - start,
        lp_seconds=solved - built,
        num_sequences=(s0, s1),
    )


__all__ = [
    "LPSolution",
    "SequenceForm",
    "SequenceFormError",
    "build_sequence_form",
    "check_two_player_zero_sum",
    "sequence_form",
    "solve_form",
    "solve_lp",
]
