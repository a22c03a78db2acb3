"""Exact finite MDPs of gymnasium's toy-text tasks, as one-player `MarkovGame`s (seed A13.13, A13.24, A13.25).

A finite MDP (S, A, p, r, γ) (A13.13, A13.24) is the one-player case of the tabular
`games.markov_model.MarkovGame`: ``transitions[s, a, s']`` = p(s' | s, a), ``rewards[0, s, a]`` =
r(s, a), the expected reward of the step, and absorbing terminal states that pay nothing (A13.25).
`games.mdp_solvers` solves them by dynamic programming.

- `from_transition_table` reads a gymnasium toy-text table ``P[s][a] = [(prob, s', reward,
  terminated), ...]`` (``env.unwrapped.P``). A state is terminal when some step ends the episode on
  entering it; every step into it must then end the episode (else `MarkovGameError`). Terminal
  states' own rows in gymnasium's table are never used (the episode is over) and become
  self-loops. Duplicate entries to the same next state add up, and r(s, a) = Σ prob · reward.
- `frozen_lake`, `cliff_walking`, `taxi` build the table from gymnasium itself, so they are the
  environments' own dynamics; `blackjack` is built by enumeration (gymnasium's Blackjack has no
  table) with the rules of gymnasium's ``Blackjack-v1`` with ``sab=True``: Sutton & Barto
  (2018), Example 5.1 (described below).
- `shaped` adds potential-based shaping γΦ(s') − Φ(s) to a model's rewards (A13.49).
- `river_swim` is Strehl & Littman's (2008) RiverSwim chain, the standard test of exploration in
  finite MDPs (UCRL2, R-max, PSRL are measured on it; `marl.exploration.optimism`).
- `gym_model` builds the model of a registered ``gym/<id>`` game from its options, refusing the
  options whose dynamics lie outside the table.

The models ignore gymnasium's TimeLimit: reaching it is a truncation (the task would go on), not
a termination, so the MDP has none. Their discount γ defaults to 1, the undiscounted return the
environments report; `with_gamma` gives the same model with another γ.

Grid tasks name their states ``"r{row}c{col} {letter}"`` (FrozenLake's map letter S, F, H or G;
CliffWalking's S, G, C for the cliff, ``.`` for the rest), so `grid_layout` can lay values and
policies out on the map, for these and for any file whose states follow the convention.

Blackjack (``sab=True``): an infinite deck (each draw is ace, 2..9 with probability 1/13, a
ten-valued card 4/13); the player sees its sum, the dealer's face-up card and whether it holds a
usable ace, and hits or sticks; the dealer then hits below 17, an ace counting 11 when that does
not bust it (it stands on soft 17). A bust loses (−1); otherwise the larger sum wins (+1), equal
sums draw (0). A natural (ace and ten-card as the first two cards) wins +1 on sticking unless the
dealer has one too (a draw). Unlike the book, where a natural ends the game at once and sums
below 12 are always hit, gymnasium lets the player act in those states, so they are decision
states here too. The states (`blackjack_state`):

- 0..179: hard sums 4..21 (no usable ace), index ``(sum − 4)·10 + (dealer − 1)``;
- 180..279: soft sums 12..21 (a usable ace), index ``180 + (sum − 12)·10 + (dealer − 1)``;
- 280..289: a natural, index ``280 + dealer − 1``; gymnasium shows it as (21, dealer, 1), like a
  soft 21 of three or more cards, but sticking on it pays differently, so the MDP tells them
  apart (sticking is optimal in both);
- 290, 291, 292: the terminal states ``win``, ``draw``, ``lose``; a step into one pays its
  outcome (+1, 0, −1), so r(s, a) = P(win) − P(lose).

Actions are gymnasium's: 0 stick, 1 hit. The dealer card is 1 (ace) .. 10.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from games.errors import GameOptionError, MarkovGameError
from games.markov_model import MarkovGame

FROZEN_LAKE_ACTIONS = ("left", "down", "right", "up")
CLIFF_WALKING_ACTIONS = ("up", "right", "down", "left")
TAXI_ACTIONS = ("south", "north", "east", "west", "pickup", "dropoff")
BLACKJACK_ACTIONS = ("stick", "hit")
RIVER_SWIM_ACTIONS = ("left", "right")
FROZEN_LAKE_MAPS = ("4x4", "8x8")

_TAXI_PLACES = ("R", "G", "Y", "B")  # gymnasium's four pickup/dropoff locations, in its order


# --- gymnasium transition tables ---------------------------------------------------------------------


def from_transition_table(
    table: Mapping[int, Mapping[int, Sequence[tuple[float, int, float, bool]]]],
    initial: Any,
    *,
    gamma: float = 1.0,
    name: str | None = None,
    state_names: Sequence[str] | None = None,
    action_names: Sequence[str] | None = None,
    terminal: Sequence[int] = (),
) -> MarkovGame:
    """The one-player MarkovGame of a gymnasium toy-text table ``P[s][a] = [(prob, s', reward, terminated)]``.

    `terminal` adds states that are terminal though no step enters them (Taxi's delivered
    passenger with the taxi elsewhere): their own rows, like those of every terminal state, are
    never used.
    """
    num_states = len(table)
    if num_states == 0:
        raise MarkovGameError("the transition table has no states")
    num_actions = max(len(table[s]) for s in range(num_states))
    if any(len(table[s]) != num_actions for s in range(num_states)):
        raise MarkovGameError("every state of the transition table must offer the same actions")
    ends = np.zeros(num_states, dtype=bool)
    ends[list(terminal)] = True
    for s in range(num_states):
        for a in range(num_actions):
            for _, nxt, _, done in table[s][a]:
                if done:
                    ends[int(nxt)] = True
    transitions = np.zeros((num_states, num_actions, num_states))
    rewards = np.zeros((1, num_states, num_actions))
    for s in np.flatnonzero(~ends):
        for a in range(num_actions):
            for prob, nxt, reward, done in table[int(s)][a]:
                nxt = int(nxt)
                if ends[nxt] and not done:  # (a step that ends the episode made its state terminal above)
                    raise MarkovGameError(
                        f"the step from state {s} under action {a} enters the terminal state {nxt} without ending "
                        "the episode: termination must depend on the state entered"
                    )
                transitions[s, a, nxt] += prob
                rewards[0, s, a] += prob * reward
    players = ["agent_0"]
    return MarkovGame(
        transitions, rewards, gamma=gamma, initial=np.asarray(initial, dtype=np.float64),
        terminal=ends, players=players, state_names=state_names,
        action_names=None if action_names is None else [list(action_names)], name=name,
    )


def _unwrapped(env_id: str, **kwargs: Any) -> Any:
    import gymnasium

    return gymnasium.make(env_id, **kwargs).unwrapped


def _grid_names(letters: np.ndarray) -> list[str]:
    rows, cols = letters.shape
    return [f"r{r}c{c} {letters[r, c]}" for r in range(rows) for c in range(cols)]


def frozen_lake(map_name: str = "4x4", is_slippery: bool = True, gamma: float = 1.0) -> MarkovGame:
    """FrozenLake-v1 on gymnasium's 4x4 or 8x8 map (slippery: the intended move or either side, 1/3 each)."""
    if map_name not in FROZEN_LAKE_MAPS:
        raise GameOptionError(f"option 'map_name' must be one of {', '.join(FROZEN_LAKE_MAPS)}, got {map_name!r}")
    if not isinstance(is_slippery, bool):
        raise GameOptionError(f"option 'is_slippery' must be true or false, got {is_slippery!r}")
    env = _unwrapped("FrozenLake-v1", map_name=map_name, is_slippery=is_slippery)
    letters = np.vectorize(lambda b: b.decode())(env.desc)
    return from_transition_table(
        env.P, env.initial_state_distrib, gamma=gamma,
        name=f"FrozenLake-v1 {map_name}{' slippery' if is_slippery else ''}",
        state_names=_grid_names(letters), action_names=FROZEN_LAKE_ACTIONS,
    )


def cliff_walking(is_slippery: bool = False, gamma: float = 1.0) -> MarkovGame:
    """CliffWalking-v1: a 4x12 grid, −1 a step, −100 and back to the start for a step into the cliff.

    The cliff cells are never occupied (a step into one lands on the start), so they are live
    states that no episode reaches.
    """
    if not isinstance(is_slippery, bool):
        raise GameOptionError(f"option 'is_slippery' must be true or false, got {is_slippery!r}")
    env = _unwrapped("CliffWalking-v1", is_slippery=is_slippery)
    letters = np.full(env.shape, ".", dtype=object)
    letters[3, 1:-1] = "C"  # gymnasium's cliff: the bottom row between start and goal
    letters[3, 0], letters[3, -1] = "S", "G"
    return from_transition_table(
        env.P, env.initial_state_distrib, gamma=gamma,
        name=f"CliffWalking-v1{' slippery' if is_slippery else ''}",
        state_names=_grid_names(letters), action_names=CLIFF_WALKING_ACTIONS,
    )


def taxi(is_rainy: bool = False, gamma: float = 1.0) -> MarkovGame:
    """Taxi-v3: 500 states (taxi row, column, passenger place or in the taxi, destination), 6 actions.

    gymnasium allows every action everywhere (a blocked move costs −1 and stays, a wrong pickup or
    dropoff −10); its ``info["action_mask"]``, which marl's collectors pass to learners as their
    legal actions, only says which actions do something. The model keeps all six: the best
    masked-in action is always as good as the best of all (tests/games/test_mdp.py, dry and
    rainy), so V* is the same either way.
    The terminal states are the 100 with the passenger at its destination (delivered); a dropoff
    enters the 4 with the taxi there, and the rest are never reached.
    """
    if not isinstance(is_rainy, bool):
        raise GameOptionError(f"option 'is_rainy' must be true or false, got {is_rainy!r}")
    env = _unwrapped("Taxi-v3", is_rainy=is_rainy)
    names, delivered = [], []
    for s in range(500):
        row, col, passenger, destination = env.decode(s)
        where = "in taxi" if passenger == 4 else _TAXI_PLACES[passenger]
        names.append(f"taxi ({row},{col}), passenger {where}, destination {_TAXI_PLACES[destination]}")
        if passenger == destination:
            delivered.append(s)
    return from_transition_table(
        env.P, env.initial_state_distrib, gamma=gamma, name=f"Taxi-v3{' rainy' if is_rainy else ''}",
        state_names=names, action_names=TAXI_ACTIONS, terminal=delivered,
    )


# --- blackjack -----------------------------------------------------------------------------------------

_CARDS = np.arange(1, 11)
_CARD_P = np.array([1.0] * 9 + [4.0]) / 13.0  # ace..9, then the four ten-valued ranks
_HARD, _SOFT, _NATURAL = 0, 180, 280
BLACKJACK_WIN, BLACKJACK_DRAW, BLACKJACK_LOSE = 290, 291, 292
BLACKJACK_STATES = 293


def _dealer_card_name(card: int) -> str:
    return "A" if card == 1 else str(card)


def blackjack_state(player_sum: int, dealer_card: int, usable_ace: bool, natural: bool = False) -> int:
    """The Blackjack MDP's state of gymnasium's observation (player sum, dealer card, usable ace).

    Decision observations only: hard sums 4..21, soft sums 12..21, dealer card 1..10. gymnasium's
    (21, d, 1) is a soft 21 of three or more cards unless `natural` says it is the first two.
    """
    player_sum, dealer_card, usable_ace = int(player_sum), int(dealer_card), bool(usable_ace)
    if not 1 <= dealer_card <= 10:
        raise MarkovGameError(f"the dealer's card must be 1 (ace) .. 10, got {dealer_card}")
    if natural:
        if (player_sum, usable_ace) != (21, True):
            raise MarkovGameError(f"a natural is (21, dealer, usable ace), got ({player_sum}, {dealer_card}, {usable_ace})")
        return _NATURAL + dealer_card - 1
    if usable_ace:
        if not 12 <= player_sum <= 21:
            raise MarkovGameError(f"a usable ace makes a sum of 12..21, got {player_sum}")
        return _SOFT + (player_sum - 12) * 10 + dealer_card - 1
    if not 4 <= player_sum <= 21:
        raise MarkovGameError(f"a hard sum before the episode ends is 4..21, got {player_sum}")
    return _HARD + (player_sum - 4) * 10 + dealer_card - 1


def _blackjack_names() -> list[str]:
    names = [f"hard {t}, dealer {_dealer_card_name(d)}" for t in range(4, 22) for d in range(1, 11)]
    names += [f"soft {t}, dealer {_dealer_card_name(d)}" for t in range(12, 22) for d in range(1, 11)]
    names += [f"natural, dealer {_dealer_card_name(d)}" for d in range(1, 11)]
    return names + ["win", "draw", "lose"]


def is_blackjack(game: Any) -> bool:
    """True when `game` has the states of `blackjack` (so `blackjack_state` indexes it)."""
    return list(getattr(game, "state_names", [])) == _blackjack_names()


@functools.lru_cache(maxsize=None)
def _dealer_finals(raw: int, ace: bool) -> tuple[float, ...]:
    """P(the dealer ends on 17, 18, 19, 20, 21, bust) from a hand of card total `raw` (aces as 1)."""
    total = raw + 10 if ace and raw + 10 <= 21 else raw
    if total > 21:
        return (0.0,) * 5 + (1.0,)
    if total >= 17:
        return tuple(1.0 if total == 17 + k else 0.0 for k in range(5)) + (0.0,)
    out = np.zeros(6)
    for card, p in zip(_CARDS, _CARD_P):
        out += p * np.asarray(_dealer_finals(raw + int(card), ace or card == 1))
    return tuple(float(x) for x in out)


def dealer_outcomes(dealer_card: int) -> tuple[np.ndarray, float]:
    """P(dealer's final sum is 17, 18, 19, 20, 21, bust) given its face-up card, and P(it holds a natural)."""
    finals = np.zeros(6)
    for hidden, p in zip(_CARDS, _CARD_P):
        finals += p * np.asarray(_dealer_finals(dealer_card + int(hidden), dealer_card == 1 or hidden == 1))
    natural = float(_CARD_P[9] if dealer_card == 1 else _CARD_P[0] if dealer_card == 10 else 0.0)
    return finals, natural


def _stick(player_total: int, natural: bool, dealer_card: int) -> tuple[float, float, float]:
    """P(win, draw, lose) of sticking on `player_total` (≤ 21) against the dealer showing `dealer_card`."""
    finals, dealer_natural = dealer_outcomes(dealer_card)
    if natural:  # sab rule: a natural wins unless the dealer has one too
        return 1.0 - dealer_natural, dealer_natural, 0.0
    sums = np.arange(17, 22)
    win = finals[5] + finals[:5][sums < player_total].sum()
    draw = finals[:5][sums == player_total].sum()
    lose = finals[:5][sums > player_total].sum()
    return float(win), float(draw), float(lose)


def _after_hit(total: int, soft: bool, card: int) -> int | None:
    """The state index, less its dealer part, of the hand (`total`, `soft`) after drawing `card`; None on a bust."""
    raw = total - 10 if soft else total  # the card total, aces as 1
    raw += card
    if (soft or card == 1) and raw + 10 <= 21:
        return _SOFT + (raw + 10 - 12) * 10
    if raw > 21:
        return None
    return _HARD + (raw - 4) * 10


def blackjack(gamma: float = 1.0) -> MarkovGame:
    """Blackjack-v1 with ``sab=True`` (Sutton & Barto's Example 5.1) as a 293-state MDP (module docstring)."""
    S = BLACKJACK_STATES
    transitions = np.zeros((S, 2, S))
    rewards = np.zeros((1, S, 2))
    hands = [(t, False, False) for t in range(4, 22)] + [(t, True, False) for t in range(12, 22)] + [(21, True, True)]
    for total, soft, natural in hands:
        for dealer in range(1, 11):
            s = blackjack_state(total, dealer, soft, natural)
            win, draw, lose = _stick(total, natural, dealer)
            transitions[s, 0, [BLACKJACK_WIN, BLACKJACK_DRAW, BLACKJACK_LOSE]] = win, draw, lose
            rewards[0, s, 0] = win - lose
            for card, p in zip(_CARDS, _CARD_P):
                offset = _after_hit(total, soft, int(card))
                transitions[s, 1, BLACKJACK_LOSE if offset is None else offset + dealer - 1] += p
                rewards[0, s, 1] -= p if offset is None else 0.0
    initial = np.zeros(S)
    for first, p1 in zip(_CARDS, _CARD_P):
        for second, p2 in zip(_CARDS, _CARD_P):
            raw = int(first + second)
            natural = sorted((int(first), int(second))) == [1, 10]
            soft = 1 in (first, second) and raw + 10 <= 21
            for dealer, p3 in zip(_CARDS, _CARD_P):
                initial[blackjack_state(raw + 10 if soft else raw, int(dealer), soft, natural)] += p1 * p2 * p3
    terminal = np.zeros(S, dtype=bool)
    terminal[[BLACKJACK_WIN, BLACKJACK_DRAW, BLACKJACK_LOSE]] = True
    return MarkovGame(
        transitions, rewards, gamma=gamma, initial=initial, terminal=terminal, players=["agent_0"],
        state_names=_blackjack_names(), action_names=[list(BLACKJACK_ACTIONS)], name="Blackjack-v1 (sab)",
    )


# --- the registered gym/* games -------------------------------------------------------------------------


def river_swim(states: int = 6, gamma: float = 0.95) -> MarkovGame:
    """RiverSwim (Strehl & Littman 2008, "An analysis of model-based interval estimation for MDPs").

    A chain of `states` cells, swimming starts in the leftmost. "left" (with the current) always
    moves one cell left (the leftmost cell stays) and pays 0.005 in the leftmost cell; "right"
    (against the current) moves right with probability 0.35, stays with 0.6 and drifts left with
    0.05 in the middle cells, moves right with 0.6 from the leftmost (else stays), and in the
    rightmost cell stays with 0.6 (else drifts left) paying 1. The numbers are those of Osband,
    Russo & Van Roy (2013, PSRL) and the UCRL-family papers, rewards scaled into [0, 1]. The small
    sure reward near the start traps an agent that does not explore: reaching the far end needs a
    run of "right" moves that ε-greedy almost never makes. There is no terminal state (the task is
    continuing: average reward or discounted); `gamma` is the discount a discounted planner uses.
    """
    if isinstance(states, bool) or not isinstance(states, int) or states < 2:
        raise GameOptionError(f"option 'states' must be an integer of at least 2, got {states!r}")
    n = states
    P = np.zeros((n, 2, n))
    R = np.zeros((1, n, 2))
    for s in range(n):
        P[s, 0, max(s - 1, 0)] = 1.0
        if s == 0:
            P[s, 1, 0], P[s, 1, 1] = 0.4, 0.6
        elif s == n - 1:
            P[s, 1, s], P[s, 1, s - 1] = 0.6, 0.4
        else:
            P[s, 1, s - 1], P[s, 1, s], P[s, 1, s + 1] = 0.05, 0.6, 0.35
    R[0, 0, 0] = 0.005
    R[0, n - 1, 1] = 1.0
    initial = np.zeros(n)
    initial[0] = 1.0
    return MarkovGame(
        P, R, gamma=gamma, initial=initial, terminal=np.zeros(n, dtype=bool), players=["agent_0"],
        state_names=[f"cell {s}" for s in range(n)], action_names=[list(RIVER_SWIM_ACTIONS)],
        name=f"RiverSwim ({n} cells)",
    )


def shaped(game: MarkovGame, potential: Any) -> MarkovGame:
    """The one-player `game` with potential-based shaping (A13.49, Ng, Harada & Russell 1999).

    r̃(s, a) = r(s, a) + γ Σ_s' p(s'|s, a) Φ(s') − Φ(s), the expectation over s' of the shaped
    reward r + γ Φ(s') − Φ(s), with Φ = 0 at terminal states (the telescoping sum then leaves only
    −Φ(s_0), the same for every policy, so every optimal policy of the shaped game is optimal in
    the original and back). `potential` is one number per state; the potential of a terminal
    state is ignored. A reward change that is not of this form can change the optimal policy.
    """
    phi = np.asarray(potential, dtype=np.float64)
    if phi.shape != (game.num_states,) or not np.all(np.isfinite(phi)):
        raise MarkovGameError(f"a potential needs one finite number per state ({game.num_states}), got shape {phi.shape}")
    if game.num_players != 1:
        raise MarkovGameError(f"shaping here takes a one-player game; {game.name!r} has {game.num_players} players")
    phi = np.where(np.asarray(game.terminal, dtype=bool), 0.0, phi)
    P = np.asarray(game.transitions, dtype=np.float64)
    live = ~np.asarray(game.terminal, dtype=bool)
    bonus = np.where(live[:, None], game.gamma * (P @ phi) - phi[:, None], 0.0)
    rewards = np.asarray(game.rewards, dtype=np.float64) + bonus[None]
    return MarkovGame(
        P, rewards, gamma=game.gamma, initial=game.initial, terminal=game.terminal,
        num_actions=None if game.uniform_actions else game.state_actions.tolist(),
        players=list(game.players), state_names=list(game.state_names),
        action_names=[list(a) for a in game.action_names], name=f"{game.name} (shaped)",
    )


def gym_model(name: str, options: Mapping[str, Any]) -> MarkovGame:
    """The exact model of the registered game ``gym/<name>`` under its resolved options.

    ``max_episode_steps`` is the TimeLimit (a truncation), which the model does not have. Any
    option whose dynamics gymnasium's table does not hold is refused with a `GameOptionError`.
    """
    try:
        return _gym_model(name, {k: v for k, v in options.items() if k != "max_episode_steps"})
    except GameOptionError as error:
        raise GameOptionError(f"game 'gym/{name}': {error}") from None


def _gym_model(name: str, rest: dict[str, Any]) -> MarkovGame:
    """`gym_model` on the options other than the TimeLimit."""

    def take(*allowed: str) -> dict[str, Any]:
        for key in rest:
            if key not in allowed:
                raise GameOptionError(f"option {key!r} has no exact model")
        return rest

    if name == "FrozenLake-v1":
        return frozen_lake(**take("map_name", "is_slippery"))
    if name == "CliffWalking-v1":
        return cliff_walking(**take("is_slippery"))
    if name == "Taxi-v3":
        if rest.pop("fickle_passenger", False) is not False:
            raise GameOptionError(
                "option 'fickle_passenger' has no exact model (the passenger's change of "
                "destination happens in step(), outside gymnasium's transition table); use fickle_passenger=false"
            )
        return taxi(**take("is_rainy"))
    if name == "Blackjack-v1":
        if rest.pop("sab", True) is not True:
            raise GameOptionError(
                "option 'sab' must be true for the exact model (it follows Sutton & Barto's "
                "rules, gymnasium's sab=True)"
            )
        take()
        return blackjack()
    raise GameOptionError("there is no exact model of this gymnasium task")


def with_gamma(game: MarkovGame, gamma: float) -> MarkovGame:
    """The same game with discount `gamma` (the arrays are shared: they are read-only)."""
    return MarkovGame(
        game.transitions, game.rewards, gamma=gamma, initial=game.initial, terminal=game.terminal,
        num_actions=None if game.uniform_actions else game.state_actions.tolist(), players=game.players,
        state_names=game.state_names, action_names=game.action_names, name=game.name,
    )


def with_rewards(game: MarkovGame, rewards: Any, name: str | None = None) -> MarkovGame:
    """The one-player `game` with r(s, a) = ``rewards[s, a]`` instead of its own (0 is required at terminal states)."""
    R = np.asarray(rewards, dtype=np.float64)
    if game.num_players != 1 or R.shape != np.asarray(game.rewards).shape[1:]:
        raise MarkovGameError(f"rewards for {game.name!r} need shape {np.asarray(game.rewards).shape[1:]} "
                              f"(one player), got {R.shape}")
    return MarkovGame(
        game.transitions, R[None], gamma=game.gamma, initial=game.initial, terminal=game.terminal,
        num_actions=None if game.uniform_actions else game.state_actions.tolist(), players=game.players,
        state_names=game.state_names, action_names=game.action_names, name=name or game.name,
    )


def reachable_states(game: Any) -> np.ndarray:
    """[S] booleans: the states some sequence of actions reaches from the initial distribution's support."""
    transitions = np.asarray(game.transitions)
    moves = transitions.reshape(game.num_states, -1, game.num_states).sum(axis=1) > 0  # [S, S']: some action
    moves[np.asarray(game.terminal)] = False  # an episode stops at a terminal state
    reached = np.asarray(game.initial) > 0
    while True:
        grown = reached | moves[reached].any(axis=0)
        if np.array_equal(grown, reached):
            return reached
        reached = grown


# --- grid layouts ---------------------------------------------------------------------------------------

_GRID_NAME = re.compile(r"^r(\d+)c(\d+) (\S)$")


@dataclass(frozen=True)
class GridLayout:
    """Where each state lies on a grid: ``cells[row][col]`` is its state index, ``letters`` its map letter."""

    rows: int
    cols: int
    cells: tuple[tuple[int, ...], ...]
    letters: tuple[tuple[str, ...], ...]


def grid_layout(game: Any) -> GridLayout | None:
    """The grid of a game whose states are named ``"r{row}c{col} {letter}"`` covering a full grid, else None."""
    found: dict[tuple[int, int], tuple[int, str]] = {}
    for s, state_name in enumerate(getattr(game, "state_names", [])):
        match = _GRID_NAME.match(str(state_name))
        if match is None:
            return None
        found[(int(match[1]), int(match[2]))] = (s, match[3])
    if not found:
        return None
    rows = 1 + max(r for r, _ in found)
    cols = 1 + max(c for _, c in found)
    if len(found) != rows * cols or len(found) != game.num_states:
        return None
    return GridLayout(
        rows, cols,
        tuple(tuple(found[(r, c)][0] for c in range(cols)) for r in range(rows)),
        tuple(tuple(found[(r, c)][1] for c in range(cols)) for r in range(rows)),
    )


__all__ = [
    "BLACKJACK_ACTIONS", "BLACKJACK_DRAW", "BLACKJACK_LOSE", "BLACKJACK_STATES", "BLACKJACK_WIN",
    "CLIFF_WALKING_ACTIONS", "FROZEN_LAKE_ACTIONS", "FROZEN_LAKE_MAPS", "GridLayout", "RIVER_SWIM_ACTIONS",
    "TAXI_ACTIONS",
    "blackjack", "blackjack_state", "cliff_walking", "dealer_outcomes", "from_transition_table", "frozen_lake",
    "grid_layout", "gym_model", "is_blackjack", "reachable_states", "river_swim", "shaped", "taxi", "with_gamma",
    "with_rewards",
]
