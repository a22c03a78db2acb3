"""Fictitious play in blocks: many league generations in one loop over members' counts.

A PSRO league with the uniform meta-solver, exact best responses and deduplication is fictitious
play (Brown 1951; seed A13.262 describes it as self-play against the average of past policies):
every generation adds one copy of the pure best response to the opponents' empirical mixture.
On a two-player normal-form game, once every pure strategy the best responses pick is a member,
a generation changes nothing but one member's count — yet fictitious play needs millions of
them on some games (biased rock-paper-scissors first reaches NashConv 0.01 at generation
3,249,000 from "rock"), and the generic step (oracle job, meta-solver, exact evaluation and an
atomic save of the whole history) costs milliseconds each.

`run_block` does those generations in one loop. It keeps, per seat, the *unnormalised*
deviation payoffs D_s = payoff_s contracted with the opponent population's summed members
(counts times policies), so a generation is an argmax and one vector addition; with integer
payoffs and pure members D_s is exact integer arithmetic and ties are true ties. The profile's
NashConv is read off the same sums each generation, so the block stops at the first generation
that reaches the league's target, as the generic loop would. It stops before any generation
whose best response is not yet a member (the generic step adds it and grows the payoff table).

It follows the generic step exactly: the same per-generation seed draws from the league's
generator, the responses of all populations computed from the same mixtures before any count
changes, and the same best-response rule (`best_pure_action`: lowest index among the actions
within a round-off tolerance of the maximum). `tests/league/test_fictitious.py` checks that
blocks end with the same members, counts, meta-strategy and generator state as single steps.

Plain Python lists rather than numpy: the vectors have one entry per action of a matrix game
(3 for rock-paper-scissors), where numpy's per-call overhead is most of the cost.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

# Deviation payoffs within this fraction of the payoff scale of the maximum count as ties (the
# lowest index wins), in the generic best response and here: it makes near-ties from summing
# rounded mixture weights break the same way as the exact ties they are.
TIE_TOLERANCE = 1e-12


def best_pure_action(values: Sequence[float], scale: float) -> int:
    """The lowest index whose value is within TIE_TOLERANCE * scale of the maximum."""
    top = max(values)
    threshold = top - TIE_TOLERANCE * scale
    for index, value in enumerate(values):
        if value >= threshold:
            return index
    raise AssertionError("unreachable: the maximum is within its own threshold")


def applicable(payoff_tensor: np.ndarray | None, meta_solver: str, oracle: str, deduplicate: bool) -> bool:
    """Whether a league with these settings on a game with this payoff tensor (None: the game has states)
    is fictitious play on a two-player normal-form game."""
    return (payoff_tensor is not None and payoff_tensor.shape[0] == 2 and meta_solver == "uniform"
            and oracle == "exact_br" and deduplicate)


@dataclass
class BlockResult:
    """What a block did: how many generations, and the last generation's best-response values."""

    generations: int
    response_values: list[float]


def run_block(
    payoffs: np.ndarray,
    populations: Sequence[Any],
    seat_population: Sequence[int],
    rng: np.random.Generator,
    max_generations: int,
    target_nash_conv: float | None,
) -> BlockResult:
    """Up to `max_generations` fictitious-play generations whose responses are existing members.

    `payoffs` is the game's [2, n_0, n_1] tensor; `populations` the league's (members' `copies`
    are incremented in place). Stops early before a generation that needs a new member, and after
    the first generation whose NashConv is at most `target_nash_conv`.
    """
    a0 = [[float(v) for v in row] for row in payoffs[0]]  # seat 0's payoff [i][j]
    a1 = [[float(v) for v in row] for row in payoffs[1]]  # seat 1's payoff [i][j]
    n0, n1 = len(a0), len(a0[0])
    scale = max(1.0, float(np.max(np.abs(payoffs))))
    seat_of_population = [p.seats[0] for p in populations]

    # Per population: members' policies, the summed policy S_q (counts times policies), total count.
    policies = [[[float(x) for x in m.policy.probabilities] for m in p.members] for p in populations]
    sums = []
    totals = []
    for population, members in zip(populations, policies):
        width = len(members[0])
        total = [0.0] * width
        for member, policy in zip(population.members, members):
            for a in range(width):
                total[a] += member.copies * policy[a]
        sums.append(total)
        totals.append(float(sum(m.copies for m in population.members)))

    def deviation(seat: int) -> list[float]:
        """Unnormalised deviation payoffs of `seat`: its payoff contracted with the opponent's sum."""
        other = sums[seat_population[1 - seat]]
        if seat == 0:
            return [sum(a0[i][j] * other[j] for j in range(n1)) for i in range(n0)]
        return [sum(other[i] * a1[i][j] for i in range(n0)) for j in range(n1)]

    # Each member's contribution to the deviation payoffs of the seats that face its population.
    def contribution(seat: int, policy: list[float]) -> list[float]:
        if seat == 0:  # seat 0 faces a seat-1 member
            return [sum(a0[i][j] * policy[j] for j in range(n1)) for i in range(n0)]
        return [sum(policy[i] * a1[i][j] for i in range(n0)) for j in range(n1)]

    facing = [[seat for seat in (0, 1) if seat_population[1 - seat] == q] for q in range(len(populations))]
    contributions = [
        [{seat: contribution(seat, policy) for seat in facing[q]} for policy in policies[q]] for q in range(len(populations))
    ]
    # Pure action -> member position, for members that are exactly that pure strategy.
    pure_member = []
    for members in policies:
        table = {}
        for position, policy in enumerate(members):
            if all(x in (0.0, 1.0) for x in policy) and sum(policy) == 1.0:
                table.setdefault(policy.index(1.0), position)
        pure_member.append(table)

    dev = [deviation(0), deviation(1)]
    tolerance = TIE_TOLERANCE * scale
    opponent_of = [seat_population[1 - seat] for seat in seat_of_population]
    draw = rng.integers
    count = len(populations)
    done = 0
    values: list[float] = []
    while done < max_generations:
        # Every population answers the current mixtures before any count changes (as League.step).
        # The comparison is on the unnormalised payoffs, with the tolerance scaled to match.
        positions = []
        for q in range(count):
            row = dev[seat_of_population[q]]
            threshold = max(row) - tolerance * totals[opponent_of[q]]
            action = next(a for a, v in enumerate(row) if v >= threshold)
            position = pure_member[q].get(action)
            if position is None:
                break  # a new member is needed: the generic step adds it
            positions.append((action, position))
        if len(positions) < count:
            break
        draw(0, 2**31 - 1, size=count)  # the generic step's per-generation seeds
        # Each response's value against the mixture it answered (before this generation's copies).
        values = [dev[seat_of_population[q]][action] / totals[opponent_of[q]] for q, (action, _) in enumerate(positions)]
        for q, (_, position) in enumerate(positions):
            populations[q].members[position].copies += 1
            totals[q] += 1.0
            summed = sums[q]
            for a, x in enumerate(policies[q][position]):
                summed[a] += x
            for seat, vector in contributions[q][position].items():
                row = dev[seat]
                for a, x in enumerate(vector):
                    row[a] += x
        done += 1
        if target_nash_conv is not None and _nash_conv(dev, sums, totals, seat_population) <= target_nash_conv:
            break
    return BlockResult(done, values)


def _nash_conv(dev: list[list[float]], sums: list[list[float]], totals: list[float], seat_population: Sequence[int]) -> float:
    """NashConv of the profile (S_pop(0)/T, S_pop(1)/T) from the unnormalised deviation payoffs."""
    s0, s1 = sums[seat_population[0]], sums[seat_population[1]]
    t0, t1 = totals[seat_population[0]], totals[seat_population[1]]
    value0 = sum(x * d for x, d in zip(s0, dev[0])) / (t0 * t1)
    value1 = sum(y * d for y, d in zip(s1, dev[1])) / (t0 * t1)
    return max(dev[0]) / t1 - value0 + max(dev[1]) / t0 - value1
