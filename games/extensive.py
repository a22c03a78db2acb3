"""Exact mathematics of OpenSpiel (extensive-form) games: tables, exploitability, CFR baselines, the sequence-form LP.

A marl policy is a duck-typed object with ``action_probabilities(obs [B, D], legal_mask [B, A])
-> [B, A]``; in an OpenSpiel game the observation it sees is
``games.openspiel_env.observation_vector(state, player)``. Because such a policy is a function of
the information state only, it is fully described by a *table* ``{info_state_key: probs[A]}``
obtained by calling it once per player on the batch of all that player's information states.
Exact best responses and NashConv are then OpenSpiel's C++ (`pyspiel.TabularBestResponseMDP`),
with the convention of `games.types.ExploitabilityResult`: NashConv = Σ_p (BR value_p − value_p),
exploitability = NashConv / N (seed A13.260: a profile is a Nash equilibrium iff no player gains by
deviating unilaterally, i.e. NashConv = 0).

This module never imports ``marl``: policies are used through ``action_probabilities`` only.
"""

from __future__ import annotations

import json
import os
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
import pyspiel

from games.errors import PolicyError, SolverError
from games.io import atomic_write_text
from games.types import ExploitabilityResult

POLICY_FORMAT = "marl.tabular_policy/1"
SOLVER_METHODS = ("cfr", "cfr+", "mccfr", "sequence-form-lp")
# The exact solver among SOLVER_METHODS: one LP, no iterations (games.sequence_form).
EXACT_SOLVER = "sequence-form-lp"

# Probabilities are checked to this tolerance and then renormalised, so that float32 softmax
# noise is accepted while a policy that really puts mass on an illegal action is not.
_PROB_TOLERANCE = 1e-6
_CACHE_SIZE = 32

PolicyTable = dict[str, np.ndarray]


@dataclass(frozen=True)
class PlayerInfoStates:
    """Every information state of one player, stacked: keys, observation vectors, legal masks."""

    keys: tuple[str, ...]
    observations: np.ndarray  # [B, D] float32, read-only (shared by the cache)
    legal_masks: np.ndarray  # [B, A] int8, read-only
    legal_actions: tuple[tuple[int, ...], ...]

    def __len__(self) -> int:
        return len(self.keys)


_INFO_STATE_CACHE: "OrderedDict[str, tuple[PlayerInfoStates, ...]]" = OrderedDict()



def decision_states(game: pyspiel.Game) -> Iterator[tuple[Any, int, str]]:
    """Every decision node of `game` as ``(state, player to move, information-state key)``, depth first.

    Chance nodes are expanded through every outcome; children are visited in legal-action order.
    """
    from games.openspiel_env import info_state_key

    stack = [game.new_initial_state()]
    while stack:
        state = stack.pop()
        if state.is_terminal():
            continue
        if state.is_chance_node():
            stack.extend(state.child(action) for action, _ in state.chance_outcomes())
            continue
        player = state.current_player()
        yield state, player, info_state_key(state, player)
        stack.extend(state.child(action) for action in reversed(state.legal_actions()))

def _game_label(name: str, params: Mapping[str, Any]) -> str:
    inner = ",".join(f"{k}={params[k]}" for k in sorted(params))
    return f"{name}({inner})"


def game_name(game: pyspiel.Game) -> str:
    """The OpenSpiel short name of a game (``kuhn_poker``)."""
    return game.get_type().short_name


def game_params(game: pyspiel.Game) -> dict[str, Any]:
    """The game's full parameters (defaults included), as JSON-ready values."""
    return json.loads(json.dumps(game.get_parameters(), default=str))


def full_game_params(game: pyspiel.Game) -> dict[str, Any]:
    """Every parameter of the game, OpenSpiel's defaults filled in where it was loaded without them, as JSON-ready values."""
    defaults = dict(game.get_type().parameter_specification)
    merged = {**defaults, **dict(game.get_parameters())}
    return json.loads(json.dumps(merged, default=str))


def describe_game(game: pyspiel.Game) -> str:
    """``name(key=value,...)`` with every parameter, as used in error messages."""
    return _game_label(game_name(game), game_params(game))


def _check_exact_game(game: pyspiel.Game) -> None:
    """Reject the games pyspiel's tabular best response cannot handle (it crashes on some)."""
    game_type = game.get_type()
    if game_type.dynamics != pyspiel.GameType.Dynamics.SEQUENTIAL:
        # TabularBestResponseMDP segfaults on simultaneous-move games; refuse them up front.
        raise SolverError(
            f"game {describe_game(game)} has simultaneous moves; exact exploitability needs a "
            "turn-based game (load it through pyspiel.convert_to_turn_based)"
        )
    if not game_type.provides_information_state_string:
        raise SolverError(
            f"game {describe_game(game)} provides no information-state strings; exact best "
            "responses in OpenSpiel are keyed by them"
        )


def _player_info_states(game: pyspiel.Game) -> tuple[PlayerInfoStates, ...]:
    """Walk the game tree once (chance expanded) and cache the result by the game's string."""
    cache_key = str(game)
    cached = _INFO_STATE_CACHE.get(cache_key)
    if cached is not None:
        _INFO_STATE_CACHE.move_to_end(cache_key)
        return cached

    from games.openspiel_env import legal_mask, observation_vector

    if game.get_type().dynamics != pyspiel.GameType.Dynamics.SEQUENTIAL:
        raise SolverError(f"game {describe_game(game)} has simultaneous moves; its information states "
                          "cannot be enumerated turn by turn")
    num_players = game.num_players()
    found: list[dict[str, tuple[np.ndarray, np.ndarray]]] = [dict() for _ in range(num_players)]
    for state, player, key in decision_states(game):
        obs = np.asarray(observation_vector(state, player), dtype=np.float32)
        seen = found[player].get(key)
        if seen is None:
            found[player][key] = (obs, np.asarray(legal_mask(state, player), dtype=np.int8))
        elif not np.array_equal(seen[0], obs):
            # A policy sees the observation vector, a table is keyed by the information state:
            # they describe the same policy only if the vector is a function of the key.
            raise SolverError(
                f"game {describe_game(game)}: two histories share the information state {key!r} "
                "but give different observation vectors, so a policy over them has no table"
            )

    players = []
    num_actions = game.num_distinct_actions()
    for player in range(num_players):
        keys = tuple(found[player])
        if keys:
            observations = np.stack([found[player][k][0] for k in keys])
            masks = np.stack([found[player][k][1] for k in keys])
        else:
            observations = np.zeros((0, 0), dtype=np.float32)
            masks = np.zeros((0, num_actions), dtype=np.int8)
        observations.flags.writeable = False
        masks.flags.writeable = False
        legal = tuple(tuple(int(a) for a in np.flatnonzero(row)) for row in masks)
        players.append(PlayerInfoStates(keys, observations, masks, legal))
    result = tuple(players)
    _INFO_STATE_CACHE[cache_key] = result
    while len(_INFO_STATE_CACHE) > _CACHE_SIZE:
        _INFO_STATE_CACHE.popitem(last=False)
    return result


def enumerate_info_states(game: pyspiel.Game) -> list[list[tuple[str, np.ndarray, np.ndarray]]]:
    """Per player, ``(info_state_key, observation_vector, legal_mask)`` of every information state once."""
    return [
        [(key, info.observations[i].copy(), info.legal_masks[i].copy()) for i, key in enumerate(info.keys)]
        for info in _player_info_states(game)
    ]


def _player_policies(game: pyspiel.Game, policy_or_profile: Any) -> list[Any]:
    """One policy per player from a shared policy or a mapping keyed by index or ``player_i``."""
    num_players = game.num_players()
    if _gives_probabilities(policy_or_profile) and not isinstance(policy_or_profile, Mapping):
        return [policy_or_profile] * num_players
    if not isinstance(policy_or_profile, Mapping):
        raise PolicyError(
            f"expected a policy with action_probabilities(obs, legal_mask) or a mapping player -> "
            f"policy, got {type(policy_or_profile).__name__}"
        )
    by_player: dict[int, Any] = {}
    for key, policy in policy_or_profile.items():
        if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
            index = int(key)
        elif isinstance(key, str) and key.startswith("player_") and key[len("player_"):].isdigit():
            index = int(key[len("player_"):])
        else:
            raise PolicyError(f"profile key {key!r} is neither a player index nor 'player_<i>'")
        if not 0 <= index < num_players:
            raise PolicyError(f"profile names player {key!r}, but {describe_game(game)} has {num_players} players")
        if index in by_player:
            raise PolicyError(f"profile gives player {index} twice")
        if not _gives_probabilities(policy):
            raise PolicyError(f"the policy of player {index} has no action_probabilities(obs, legal_mask)")
        by_player[index] = policy
    missing = [p for p in range(num_players) if p not in by_player]
    if missing:
        raise PolicyError(f"profile has no policy for players {missing} of {describe_game(game)}")
    return [by_player[p] for p in range(num_players)]


def _gives_probabilities(policy: Any) -> bool:
    """Whether `policy` says how likely its actions are, without memory or with (``action_probabilities_recurrent``)."""
    return hasattr(policy, "action_probabilities") or hasattr(policy, "action_probabilities_recurrent")


def _recurrent_table(game: pyspiel.Game, player: int, policy: Any) -> dict[str, np.ndarray]:
    """`player`'s probabilities at each of its information states from a policy with memory.

    ``policy.action_probabilities_recurrent(obs, legal_mask, states)`` is stepped along every history
    at the player's own decisions, from None at the root (what a collector hands an episode's first
    move), so each decision sees the state the player's earlier observations left. Under perfect
    recall every history of an information state has shown the player the same observations and so
    gives the same probabilities; the walk checks that.
    """
    from games.openspiel_env import info_state_key, legal_mask, observation_vector

    found: dict[str, np.ndarray] = {}
    stack: list[tuple[Any, Any]] = [(game.new_initial_state(), None)]
    while stack:
        state, memory = stack.pop()
        if state.is_terminal():
            continue
        if state.is_chance_node():
            stack.extend((state.child(action), memory) for action, _ in state.chance_outcomes())
            continue
        if state.current_player() != player:
            stack.extend((state.child(action), memory) for action in state.legal_actions())
            continue
        obs = np.asarray(observation_vector(state, player), dtype=np.float32)[None]
        mask = np.asarray(legal_mask(state, player), dtype=np.int8)[None]
        try:
            probs, states = policy.action_probabilities_recurrent(obs, mask, [memory])
        except (ValueError, RuntimeError, IndexError, TypeError) as error:
            raise PolicyError(f"the policy of player {player} cannot act on {describe_game(game)}'s observations "
                              f"(shape {obs.shape[1:]}): {error}") from None
        probs = _checked_probabilities(probs, mask, f"action probabilities of player {player}")[0]
        key = info_state_key(state, player)
        seen = found.setdefault(key, probs)
        if not np.allclose(seen, probs, atol=1e-6):
            raise PolicyError(f"the recurrent policy of player {player} gives two histories of the information "
                              f"state {key!r} different probabilities")
        stack.extend((state.child(action), states[0]) for action in state.legal_actions())
    return found


def _checked_probabilities(probs: Any, masks: np.ndarray, what: str) -> np.ndarray:
    """Validate `[B, A]` probabilities against legal masks and renormalise float noise away."""
    try:
        array = np.asarray(probs, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise PolicyError(f"{what} are not numeric: {error}") from None
    if array.shape != masks.shape:
        raise PolicyError(f"{what} have shape {array.shape}, expected {masks.shape}")
    if not np.all(np.isfinite(array)):
        raise PolicyError(f"{what} contain NaN or infinite values")
    legal = masks.astype(bool)
    if array.size and array.min() < -_PROB_TOLERANCE:
        raise PolicyError(f"{what} contain a negative probability ({array.min():.3g})")
    illegal_mass = np.where(legal, 0.0, np.abs(array)).sum(axis=1)
    if illegal_mass.size and illegal_mass.max() > _PROB_TOLERANCE:
        row = int(illegal_mass.argmax())
        raise PolicyError(f"{what} put mass {illegal_mass[row]:.3g} on illegal actions (row {row})")
    cleaned = np.where(legal, np.clip(array, 0.0, None), 0.0)
    sums = cleaned.sum(axis=1)
    bad = np.abs(sums - 1.0) > _PROB_TOLERANCE
    if np.any(bad):
        row = int(np.flatnonzero(bad)[0])
        raise PolicyError(f"{what} do not sum to 1 (row {row} sums to {sums[row]:.9g})")
    return cleaned / sums[:, None]


def tabularize(game: pyspiel.Game, policy_or_profile: Any) -> PolicyTable:
    """The table ``{info_state_key: probs[A]}`` of a policy or profile, one batched call per player.

    A policy with memory (``action_probabilities_recurrent``) is stepped along the game tree instead
    (`_recurrent_table`).
    """
    policies = _player_policies(game, policy_or_profile)
    table: PolicyTable = {}
    for player, info in enumerate(_player_info_states(game)):
        if not len(info):
            continue
        if hasattr(policies[player], "action_probabilities_recurrent"):
            found = _recurrent_table(game, player, policies[player])
            table.update((key, found[key]) for key in info.keys)
            continue
        # Fresh writable copies: the cache is shared, and torch warns on read-only arrays.
        try:
            probs = policies[player].action_probabilities(info.observations.copy(), info.legal_masks.copy())
        except PolicyError:
            raise
        except (ValueError, RuntimeError, IndexError, TypeError) as error:
            # A network built for another game fails on the shape of these observations.
            raise PolicyError(
                f"the policy of player {player} cannot act on {describe_game(game)}'s observations "
                f"(shape {info.observations.shape}): {error}"
            ) from None
        probs = _checked_probabilities(probs, info.legal_masks, f"action probabilities of player {player}")
        table.update(zip(info.keys, probs))
    return table


def uniform_table(game: pyspiel.Game) -> PolicyTable:
    """Uniform over the legal actions at every information state."""
    table: PolicyTable = {}
    for info in _player_info_states(game):
        masks = info.legal_masks.astype(np.float64)
        table.update(zip(info.keys, masks / masks.sum(axis=1, keepdims=True)))
    return table


def check_table(game: pyspiel.Game, table: Mapping[str, Any], source: str = "policy table") -> PolicyTable:
    """Validate a table against a game (every information state, valid probabilities) and normalise it."""
    if not isinstance(table, Mapping):
        raise PolicyError(f"{source} is a {type(table).__name__}, not a mapping info_state -> probabilities")
    num_actions = game.num_distinct_actions()
    infos = _player_info_states(game)
    expected = sum(len(info) for info in infos)
    checked: PolicyTable = {}
    missing: list[str] = []
    for player, info in enumerate(infos):
        rows = []
        for key in info.keys:
            row = table.get(key)
            if row is None:
                missing.append(key)
                continue
            rows.append(row)
        if missing:
            continue
        if not rows:
            continue
        try:
            stacked = np.asarray(rows, dtype=np.float64)
        except (TypeError, ValueError):
            stacked = None
        if stacked is None or stacked.ndim != 2 or stacked.shape[1] != num_actions:
            raise _row_error(source, info.keys, rows, num_actions, game)
        probs = _checked_probabilities(stacked, info.legal_masks, f"{source}: probabilities of player {player}")
        checked.update(zip(info.keys, probs))
    if missing:
        shown = ", ".join(repr(k) for k in missing[:3])
        raise PolicyError(f"{source} lacks {len(missing)} of the {expected} information states of "
                          f"{describe_game(game)} (e.g. {shown})")
    extra = len(table) - len(checked)
    if extra:
        unknown = [k for k in table if k not in checked][:3]
        raise PolicyError(f"{source} has {extra} keys that are not information states of "
                          f"{describe_game(game)} (e.g. {', '.join(map(repr, unknown))})")
    return checked


def _row_error(source: str, keys: Sequence[str], rows: list[Any], num_actions: int, game: pyspiel.Game) -> PolicyError:
    """Name the first row that is not `num_actions` numbers (the stacked check only says some is not)."""
    for key, row in zip(keys, rows):
        try:
            array = np.asarray(row, dtype=np.float64)
        except (TypeError, ValueError):
            return PolicyError(f"{source}: the probabilities of {key!r} are not numbers")
        if array.shape != (num_actions,):
            return PolicyError(f"{source}: the probabilities of {key!r} must have {num_actions} entries "
                               f"(num_distinct_actions of {describe_game(game)}), not shape {array.shape}")
    return PolicyError(f"{source}: probability rows are not {num_actions} numbers each")


def _is_table(candidate: Any) -> bool:
    if not isinstance(candidate, Mapping) or not candidate:
        return False
    value = next(iter(candidate.values()))
    return not hasattr(value, "action_probabilities")


def as_table(game: pyspiel.Game, policy: Any) -> PolicyTable:
    """Any supported policy form as a checked table.

    Accepted: a marl policy (shared by all players), a profile mapping player -> policy,
    a table ``{info_state_key: probs}``, an ``open_spiel.python.policy.TabularPolicy`` or a
    ``pyspiel.Policy``.
    """
    if isinstance(policy, pyspiel.Policy) or _is_python_tabular(policy):
        return check_table(game, from_openspiel_policy(policy, game), "OpenSpiel policy")
    if _is_table(policy):
        return check_table(game, policy)
    return tabularize(game, policy)


def _is_python_tabular(policy: Any) -> bool:
    return hasattr(policy, "state_lookup") and hasattr(policy, "action_probability_array")


def to_pyspiel_policy(game: pyspiel.Game, table: Mapping[str, Any]) -> pyspiel.TabularPolicy:
    """The table as a C++ ``pyspiel.TabularPolicy`` over each state's legal actions.

    Keep the returned object bound to a name while pyspiel objects built from it are used: pyspiel's
    best-response classes hold a raw pointer to it (passing a temporary crashes the interpreter).
    """
    return _pyspiel_policy(game, check_table(game, table))


def _pyspiel_policy(game: pyspiel.Game, table: PolicyTable) -> pyspiel.TabularPolicy:
    """`to_pyspiel_policy` for an already checked table (cheap: no validation, no tree walk)."""
    entries: dict[str, list[tuple[int, float]]] = {}
    for info in _player_info_states(game):
        for key, legal in zip(info.keys, info.legal_actions):
            row = table[key]
            entries[key] = [(a, float(row[a])) for a in legal]
    return pyspiel.TabularPolicy(entries)


def exploitability(game: pyspiel.Game, policy_or_profile: Any) -> ExploitabilityResult:
    """Exact NashConv, exploitability (NashConv / N), values and best-response values of a profile.

    Best responses are computed by pyspiel's C++ `TabularBestResponseMDP` on the profile's table.
    """
    _check_exact_game(game)
    table = as_table(game, policy_or_profile)
    # The C++ object keeps a raw pointer to the policy (pybind does not keep it alive), so the
    # policy must be bound to a name for as long as the best-response computation runs.
    cpp_policy = _pyspiel_policy(game, table)
    best_response = pyspiel.TabularBestResponseMDP(game, cpp_policy)
    info = best_response.nash_conv()
    del best_response, cpp_policy
    return ExploitabilityResult.from_values(list(info.on_policy_values), list(info.br_values))


# --------------------------------------------------------------------------- policy files


def save_tabular_policy(path: str | os.PathLike, game: pyspiel.Game, table: Mapping[str, Any]) -> None:
    """Write a checked table as a ``marl.tabular_policy/1`` JSON file, atomically."""
    checked = check_table(game, table)
    document = {
        "format": POLICY_FORMAT,
        "game": game_name(game),
        "game_params": game_params(game),
        "num_actions": game.num_distinct_actions(),
        # float(...) keeps Python's shortest round-tripping repr, so loading gives the same bits.
        "policy": {key: [float(p) for p in probs] for key, probs in checked.items()},
    }
    # A reader never sees a half-written policy file.
    atomic_write_text(path, json.dumps(document))


def read_policy_file(path: str | os.PathLike) -> dict[str, Any]:
    """The parsed document of a policy file, with its header checked (not yet against a game)."""
    from games.io import display_path, read_json

    shown = display_path(path)
    document = read_json(path, PolicyError, "policy file")
    if not isinstance(document, dict) or document.get("format") != POLICY_FORMAT:
        found = document.get("format") if isinstance(document, dict) else type(document).__name__
        if isinstance(found, str) and len(found) > 40:
            found = found[:37] + "..."
        raise PolicyError(f"policy file {shown} is not a {POLICY_FORMAT} file (format: {found!r})")
    for field, kind in (("game", str), ("game_params", dict), ("num_actions", int), ("policy", dict)):
        value = document.get(field)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise PolicyError(f"policy file {shown}: field {field!r} is missing or not a {kind.__name__}")
    return document


def _file_game(path: str | os.PathLike, document: Mapping[str, Any], game: pyspiel.Game) -> pyspiel.Game:
    """The game a policy file names, loaded with OpenSpiel's defaults filled in (a PolicyError if it cannot be)."""
    from games.errors import GameError
    from games.io import display_path
    from games.openspiel_env import load_game

    name = document["game"]
    label = _game_label(name, document["game_params"])
    if len(label) > 200:
        label = label[:197] + "..."
    if name != game_name(game):
        raise PolicyError(f"policy file {display_path(path)} is for game {label}, not {describe_game(game)}")
    try:
        return load_game(name, dict(document["game_params"]))
    except GameError as error:
        raise PolicyError(f"policy file {display_path(path)} is for game {label}, which cannot be loaded: {error}") from None


def load_tabular_policy(path: str | os.PathLike, game: pyspiel.Game) -> PolicyTable:
    """Load a policy file written by `save_tabular_policy` (or by hand), checked against `game`.

    The file's game is loaded with its parameters and OpenSpiel's defaults, so ``"game_params": {}``
    names the same game as the defaults written out in full; another game or other parameters are refused.
    """
    from games.io import display_path

    document = read_policy_file(path)
    shown = display_path(path)
    file_game = _file_game(path, document, game)
    if full_game_params(file_game) != full_game_params(game):
        wanted = _game_label(game_name(game), full_game_params(game))
        found = _game_label(game_name(file_game), full_game_params(file_game))
        raise PolicyError(f"policy file {shown} is for game {found}, not {wanted}")
    if document["num_actions"] != game.num_distinct_actions():
        raise PolicyError(f"policy file {shown} has {document['num_actions']} actions, "
                          f"{describe_game(game)} has {game.num_distinct_actions()}")
    return check_table(game, document["policy"], f"policy file {shown}")


def to_openspiel_policy(game: pyspiel.Game, table: Mapping[str, Any]):
    """The table as an ``open_spiel.python.policy.TabularPolicy`` of the game."""
    from open_spiel.python import policy as openspiel_policy

    checked = check_table(game, table)
    result = openspiel_policy.TabularPolicy(game)
    for key, index in result.state_lookup.items():
        if key not in checked:
            raise PolicyError(f"OpenSpiel enumerates information state {key!r}, which the table lacks")
        result.action_probability_array[index] = checked[key]
    return result


def from_openspiel_policy(policy: Any, game: pyspiel.Game | None = None) -> PolicyTable:
    """A table from an OpenSpiel policy: python ``TabularPolicy``, ``pyspiel.TabularPolicy`` or any
    ``pyspiel.Policy`` (the last needs `game`, to know the information states to ask about)."""
    if _is_python_tabular(policy):
        array = np.asarray(policy.action_probability_array, dtype=np.float64)
        return {key: array[index].copy() for key, index in policy.state_lookup.items()}
    if isinstance(policy, pyspiel.TabularPolicy):
        entries = policy.policy_table()
        if game is not None:
            num_actions = game.num_distinct_actions()
        else:
            num_actions = 1 + max((a for pairs in entries.values() for a, _ in pairs), default=0)
        return {key: _dense(pairs, num_actions) for key, pairs in entries.items()}
    if isinstance(policy, pyspiel.Policy):
        if game is None:
            raise PolicyError("a general pyspiel.Policy can only be tabulated with its game")
        num_actions = game.num_distinct_actions()
        table: PolicyTable = {}
        for info in _player_info_states(game):
            for key, legal in zip(info.keys, info.legal_actions):
                pairs = policy.get_state_policy(key)
                # Solvers answer nothing for states they never touched: play those uniformly.
                table[key] = _dense(pairs, num_actions) if pairs else _dense([(a, 1 / len(legal)) for a in legal], num_actions)
        return table
    raise PolicyError(f"{type(policy).__name__} is not an OpenSpiel policy")


def _state_policy_table(game: pyspiel.Game, policy: pyspiel.Policy) -> PolicyTable:
    """A table from a pyspiel policy that answers only for states (MCCFR's average policy), one query per information state.

    MCCFR's average policy implements ``GetStatePolicy(state)`` but not the lookup by information
    state string; states it never sampled (a few iterations) get an empty answer, played uniformly.
    """
    num_actions = game.num_distinct_actions()
    table: PolicyTable = {}
    for state, player, key in decision_states(game):
        if key not in table:
            legal = state.legal_actions(player)
            answer = policy.get_state_policy(state, player)
            pairs = [(int(a), float(p)) for a, p in answer]
            total = sum(p for _, p in pairs)
            if not pairs or not total > 0:
                pairs = [(a, 1.0 / len(legal)) for a in legal]
            table[key] = _dense(pairs, num_actions)
    return table


def _dense(pairs: Sequence[tuple[int, float]], num_actions: int) -> np.ndarray:
    row = np.zeros(num_actions, dtype=np.float64)
    for action, prob in pairs:
        if not 0 <= action < num_actions:
            raise PolicyError(f"OpenSpiel policy names action {action}, outside 0..{num_actions - 1}")
        row[action] = prob
    return row


def exploitability_from_file(game: pyspiel.Game | str, path: str | os.PathLike | None) -> ExploitabilityResult:
    """Exploitability of a tabular policy file, or of the uniform random policy when `path` is None."""
    if isinstance(game, str):
        from games.openspiel_env import load_game

        game = load_game(game, {})
    _check_exact_game(game)
    table = uniform_table(game) if path is None else load_tabular_policy(path, game)
    return exploitability(game, table)


# --------------------------------------------------------------------------- reference solvers


def _normalise_method(method: str) -> str:
    lowered = str(method).strip().lower()
    aliases = {"cfr_plus": "cfr+", "cfrplus": "cfr+", "external_sampling_mccfr": "mccfr",
               "sequence_form_lp": EXACT_SOLVER}
    lowered = aliases.get(lowered, lowered)
    if lowered not in SOLVER_METHODS:
        raise SolverError(f"unknown solver method {method!r}; choose one of {', '.join(SOLVER_METHODS)}")
    return lowered


def solve(game: pyspiel.Game, method: str = "cfr+", iterations: int = 100, seed: int = 0) -> PolicyTable:
    """The AVERAGE policy of OpenSpiel's C++ CFR, CFR+ or external-sampling MCCFR after `iterations`,
    or the exact equilibrium of the sequence-form LP (``"sequence-form-lp"``).

    CFR's and CFR+'s average strategies converge to a Nash equilibrium in two-player zero-sum games;
    MCCFR samples the opponents' and chance actions with a generator seeded by `seed`. The LP
    (two-player zero-sum games only; `games.sequence_form.SequenceFormError` for others) has no
    iterations and no randomness: `iterations` is checked and `seed` ignored.
    """
    method = _normalise_method(method)
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise SolverError(f"iterations must be a positive integer, got {iterations!r}")
    if method == EXACT_SOLVER:
        from games.sequence_form import solve_lp

        return check_table(game, solve_lp(game).table, "sequence-form LP policy")
    if game.get_type().dynamics != pyspiel.GameType.Dynamics.SEQUENTIAL:
        raise SolverError(f"CFR needs a turn-based game; {describe_game(game)} has simultaneous moves")
    if method == "mccfr":
        solver = pyspiel.ExternalSamplingMCCFRSolver(game, seed=int(seed), avg_type=pyspiel.MCCFRAverageType.SIMPLE)
        for _ in range(int(iterations)):
            solver.run_iteration()
        return check_table(game, _state_policy_table(game, solver.average_policy()), "MCCFR average policy")
    solver = pyspiel.CFRSolver(game) if method == "cfr" else pyspiel.CFRPlusSolver(game)
    for _ in range(int(iterations)):
        solver.evaluate_and_update_policy()
    return check_table(game, from_openspiel_policy(solver.tabular_average_policy(), game), f"{method} average policy")


def solve_to_file(
    game: pyspiel.Game, method: str, iterations: int, out: str | os.PathLike, seed: int = 0
) -> dict[str, Any]:
    """Run `solve`, write the average policy to `out` and summarise it (exploitability included).

    The sequence-form LP's summary has the game's value for player 0 (``game_value``) and the
    seconds of building its matrices and of the LP, in place of iterations and seed.
    """
    method = _normalise_method(method)
    if method == EXACT_SOLVER:
        import scipy.optimize  # noqa: F401 -- imported first: the seconds leave out loading the LP solver

        from games.sequence_form import solve_lp

        start = time.perf_counter()
        solution = solve_lp(game)
        table = check_table(game, solution.table, "sequence-form LP policy")
        before: dict[str, Any] = {}
        after = {"build_seconds": solution.build_seconds, "lp_seconds": solution.lp_seconds,
                 "num_sequences": list(solution.num_sequences), "game_value": solution.value}
    else:
        start = time.perf_counter()
        table = solve(game, method, iterations, seed)
        before, after = {"iterations": int(iterations), "seed": int(seed)}, {}
    seconds = time.perf_counter() - start
    result = exploitability(game, table)
    save_tabular_policy(out, game, table)
    return {
        "game": describe_game(game),
        "method": method,
        **before,
        "seconds": seconds,
        **after,
        "exploitability": result.exploitability,
        "nash_conv": result.nash_conv,
        "values": result.values,
        "out": os.fspath(out),
    }


__all__ = [
    "EXACT_SOLVER",
    "POLICY_FORMAT",
    "SOLVER_METHODS",
    "PlayerInfoStates",
    "PolicyTable",
    "as_table",
    "check_table",
    "describe_game",
    "enumerate_info_states",
    "exploitability",
    "exploitability_from_file",
    "from_openspiel_policy",
    "full_game_params",
    "game_name",
    "game_params",
    "load_tabular_policy",
    "read_policy_file",
    "save_tabular_policy",
    "solve",
    "solve_to_file",
    "tabularize",
    "to_openspiel_policy",
    "to_pyspiel_policy",
    "uniform_table",
]
