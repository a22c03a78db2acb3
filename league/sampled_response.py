"""Best responses and evaluations that enumerate the players' actions while chance is sampled.

A best response to a fixed profile σ_-i is a single-agent decision problem: at each of seat i's
information states I it picks the action a maximising the counterfactual value
Σ_{h ∈ I} π^σ_-i(h) · v(h·a), where π^σ_-i(h) is the probability that the other seats and chance
play to h (seed A13.260; the exact computation walks the whole tree, `games.extensive`). Where
the whole tree is too big but the tree of the players' actions under one deal of the cards is
not, chance can be sampled and everything else enumerated:

- **A sampled chance tree of D deals.** The root receives D deals; a chance node reached by n of
  them splits them among its outcomes by one multinomial draw (its generator seeded by the
  stream and the node's history, so every walk of the same stream meets the same counts), and an
  outcome with no deal is not entered. The sampled game is the real game with each chance
  node's probabilities replaced by these empirical frequencies: the weight of a history is
  (deals reaching it / D) × the players' probabilities. That is the union of D independent deals'
  trees, each weighted 1/D, with identical histories merged, so a walk visits each distinct
  history once, however many deals share it.
- **Unbiased values.** Each chance node's empirical frequencies are unbiased for its
  probabilities given the deals it receives, so by induction from the leaves a walk's value
  under any fixed profile is an unbiased estimate of that profile's value in the game. Walks of
  independent streams are independent replicates (`walk_returns`); their values feed the t
  interval of `league.approx_exploitability` as episodes' returns do, with a variance that comes
  from chance alone.
- **The sampled game's best response** (`sampled_best_response`), by policy iteration: a walk
  under the current response gives every (I, a) its counterfactual value, the response turns
  greedy, and the walks repeat until no action changes. With perfect recall a decision's value
  depends only on the response below it, so iteration d fixes the decisions d levels from the
  end, and the loop stops after at most the depth of seat i's decisions plus one. Information
  states no deal reached keep the seat's fallback policy (its own profile row, or uniform).
  Whatever D is, the result is a policy of the real game: its value against σ_-i is at most the
  best-response value, which is what makes the bound of `league.approx_exploitability` a lower
  bound. As D grows it tends to the exact best response.

A walk costs the distinct histories its deals reach, at most the whole tree; `node_limit` stops
one past that many nodes. On Leduc poker (9,457 histories, 157 chance nodes) 1,000 deals already
reach every history, and only the frequencies are sampled. On liar's dice with 8 faces one deal's
tree of bids has 131,071 histories and there are 64 deals; learned responses with sampled
episodes remain the method for games like it.
OpenSpiel's `best_response.py` walks the tree with chance enumerated; it has no sampled variant,
hence this module.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from games.errors import SolverError
from league.players import Player, ResponseTable


class ChanceSample:
    """The deal counts of one sampled chance tree: `deals` deals at the root, split at each chance node by a multinomial.

    The split at a node depends only on the stream, the node's history and the deals reaching
    it, so it is drawn once and remembered; `node_limit` caps the nodes of one walk (SolverError).
    """

    def __init__(self, deals: int, stream: Sequence[int], node_limit: int) -> None:
        """A tree of `deals` deals drawn from the stream `stream` (a list of ints for `np.random.SeedSequence`)."""
        self.deals = int(deals)
        self.stream = [int(w) for w in stream]
        self.node_limit = int(node_limit)
        self.nodes = 0
        self._splits: dict[tuple[int, ...], list[tuple[int, int]]] = {}

    def start(self) -> None:
        """Begin a walk: reset the node count."""
        self.nodes = 0

    def visit(self) -> None:
        """Count one node of the walk; raise SolverError past the limit."""
        self.nodes += 1
        if self.nodes > self.node_limit:
            raise SolverError(f"a walk of {self.deals} sampled deals passed {self.node_limit} nodes: the players' "
                              "tree is too big to enumerate (use learned responses and sampled episodes)")

    def split(self, state: Any, n: int) -> list[tuple[int, int]]:
        """The (outcome, deals) pairs with deals > 0 among which the `n` deals at chance node `state` go."""
        history = tuple(state.history())
        split = self._splits.get(history)
        if split is None:
            outcomes, probabilities = zip(*state.chance_outcomes())
            p = np.asarray(probabilities, dtype=np.float64)
            counts = np.random.default_rng([*self.stream, *history]).multinomial(n, p / p.sum())
            split = [(int(o), int(c)) for o, c in zip(outcomes, counts) if c > 0]
            self._splits[history] = split
        return split


def _response_walk(state: Any, seat: int, players: Sequence[Player | None], sample: ChanceSample, n: int,
                   reach: float, actions: dict[str, int], fallback: Player | None,
                   values: dict[str, dict[int, float]]) -> float:
    """Seat `seat`'s sampled value at `state` under `actions` (the fallback elsewhere); adds n·reach·v(h·a) to values[I][a].

    `n` deals reach `state`; `reach` is the product of the other seats' probabilities to it. Every
    action of the seat is walked, so each of its information states gets all its actions' values.
    """
    from games.openspiel_env import info_state_key

    sample.visit()
    if state.is_terminal():
        return float(state.returns()[seat])
    if state.is_chance_node():
        return sum(count * _response_walk(state.child(outcome), seat, players, sample, count, reach, actions, fallback,
                                          values)
                   for outcome, count in sample.split(state, n)) / n
    player = state.current_player()
    if player == seat:
        key = info_state_key(state, seat)
        row = values.setdefault(key, {})
        child = {}
        for action in state.legal_actions(seat):
            child[action] = _response_walk(state.child(action), seat, players, sample, n, reach, actions, fallback,
                                           values)
            row[action] = row.get(action, 0.0) + n * reach * child[action]
        chosen = actions.get(key)
        if chosen is not None:
            return child[chosen]
        if fallback is None:
            return sum(child.values()) / len(child)
        probabilities = fallback.probabilities(state, seat)
        return sum(probabilities[a] * v for a, v in child.items())
    probabilities = players[player].probabilities(state, player)  # type: ignore[union-attr]
    value = 0.0
    for action in state.legal_actions(player):
        p = probabilities[action]
        if p > 0.0:
            value += p * _response_walk(state.child(action), seat, players, sample, n, reach * p, actions, fallback,
                                        values)
    return value


@dataclass(frozen=True)
class SampledResponse:
    """A `sampled_best_response`: the response, its value in the sampled game, and how it was found."""

    response: ResponseTable
    sampled_value: float  # the seat's value in the sampled game (its best-response value there)
    iterations: int  # walks of the sampled tree, the last of which changed no action
    information_states: int  # information states of the seat that some deal reached
    nodes: int  # nodes of one walk


def sampled_best_response(game: Any, seat: int, players: Sequence[Player | None], deals: int,
                          stream: Sequence[int], fallback: Player | None = None,
                          node_limit: int = 5_000_000, max_iterations: int = 100) -> SampledResponse:
    """The exact best response of `seat` to `players` (None at `seat`) in the sampled chance tree of `deals` deals.

    Policy iteration: walk the tree under the current actions, collect the counterfactual value
    of each (I, a), make every action greedy (ties: the lowest action), stop when nothing changes.
    """
    sample = ChanceSample(deals, stream, node_limit)
    actions: dict[str, int] = {}
    for iteration in range(1, max_iterations + 1):
        values: dict[str, dict[int, float]] = {}
        sample.start()
        value = _response_walk(game.new_initial_state(), seat, players, sample, sample.deals, 1.0, actions, fallback,
                               values)
        greedy = {key: max(sorted(row), key=row.__getitem__) for key, row in values.items()}
        if greedy == actions:
            return SampledResponse(ResponseTable(actions, fallback, game.num_distinct_actions()), value, iteration,
                                   len(values), sample.nodes)
        actions = greedy
    raise SolverError(f"the sampled best response did not settle in {max_iterations} iterations")


def _value_walk(state: Any, seat: int, players: Sequence[Player], sample: ChanceSample, n: int) -> float:
    """Seat `seat`'s sampled value at `state`, reached by `n` deals, when every seat plays its probabilities."""
    sample.visit()
    if state.is_terminal():
        return float(state.returns()[seat])
    if state.is_chance_node():
        return sum(count * _value_walk(state.child(outcome), seat, players, sample, count)
                   for outcome, count in sample.split(state, n)) / n
    player = state.current_player()
    probabilities = players[player].probabilities(state, player)
    value = 0.0
    for action in state.legal_actions(player):
        p = probabilities[action]
        if p > 0.0:
            value += p * _value_walk(state.child(action), seat, players, sample, n)
    return value


def walk_returns(game: Any, seat: int, players: Sequence[Player], replicates: int, deals: int,
                 stream: Sequence[int], node_limit: int = 5_000_000) -> np.ndarray:
    """`seat`'s value in each of `replicates` independent sampled trees of `deals` deals, float64 [replicates].

    Replicate r samples ``ChanceSample(deals, [*stream, r])``: two calls with the same `stream`
    meet the same counts (common random numbers, as `league.approx_exploitability.sample_returns`
    deals the same cards), and each value is unbiased for the profile's value in the game.
    """
    out = np.empty(int(replicates), dtype=np.float64)
    for r in range(int(replicates)):
        sample = ChanceSample(deals, [*[int(w) for w in stream], r], node_limit)
        sample.start()
        out[r] = _value_walk(game.new_initial_state(), seat, players, sample, sample.deals)
    return out
