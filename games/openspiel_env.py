"""OpenSpiel games as PettingZoo environments, and the observation convention they share.

`observation_vector` and `info_state_key` are the one definition of what a player sees in an
OpenSpiel game: the environments below hand exactly these to agents, and the exact evaluators
(best response, exploitability) use them to query a learned policy at every information state
of the game tree, so that a policy trained on the env is evaluated on the same inputs.
Where a game has an information-state tensor both come from the information state. In
perfect-information games without one (tic_tac_toe, connect_four) the vector is the board while
the key is the full history: the key is finer, and equal keys always give equal vectors.

Chance nodes are resolved inside the environments by sampling from the env's own
`np.random.Generator` (seeded by ``reset(seed=...)``); agents never see them. An episode ends
exactly when the OpenSpiel state is terminal: OpenSpiel games end by themselves, so there is no
truncation, and chance moves are never counted against ``max_game_length``.
"""

from __future__ import annotations

import contextlib
import difflib
import numbers
import operator
from functools import lru_cache
from typing import Any

import gymnasium
import numpy as np
import pyspiel
from open_spiel.python.observation import make_observation
from pettingzoo import AECEnv, ParallelEnv

from games.errors import GameOptionError, UnknownGameError

__all__ = [
    "OpenSpielAECEnv",
    "OpenSpielParallelEnv",
    "agent_name",
    "info_state_key",
    "legal_mask",
    "load_game",
    "observation_vector",
]

_RENDER_MODES = ("human", "ansi")


# --- the observation convention ------------------------------------------------------------


def observation_vector(state: pyspiel.State, player: int) -> np.ndarray:
    """What `player` observes at `state`, as a flat float32 vector (information-state tensor if the game has one, else the observation tensor)."""
    game_type = state.get_game().get_type()
    if game_type.provides_information_state_tensor:
        return np.asarray(state.information_state_tensor(player), dtype=np.float32)
    if game_type.provides_observation_tensor:
        return np.asarray(state.observation_tensor(player), dtype=np.float32)
    raise GameOptionError(f"OpenSpiel game {game_type.short_name!r} provides no observation tensor")


def info_state_key(state: pyspiel.State, player: int) -> str:
    """A string naming `player`'s information state at `state` (information-state string if provided, else the observation string)."""
    game_type = state.get_game().get_type()
    if game_type.provides_information_state_string:
        return state.information_state_string(player)
    if game_type.provides_observation_string:
        return state.observation_string(player)
    raise GameOptionError(f"OpenSpiel game {game_type.short_name!r} provides no observation string")


def legal_mask(state: pyspiel.State, player: int) -> np.ndarray:
    """The int8 mask (length ``num_distinct_actions``) of `player`'s legal actions at `state`; all zeros when it is not to move."""
    return np.asarray(state.legal_actions_mask(player), dtype=np.int8)


def agent_name(player: int) -> str:
    """The PettingZoo agent id of OpenSpiel player `player` (``player_0``, ``player_1``, ...)."""
    return f"player_{player}"


# --- loading games -----------------------------------------------------------------------------


@lru_cache(maxsize=1)
def _registered_types() -> dict[str, pyspiel.GameType]:
    return {game_type.short_name: game_type for game_type in pyspiel.registered_games()}


_GAME_CACHE: dict[tuple[str, tuple[tuple[str, Any], ...]], pyspiel.Game] = {}


def load_game(name: str, params: dict[str, Any] | None = None) -> pyspiel.Game:
    """Load (and cache) an OpenSpiel game, converting `params` to the types of its parameter defaults.

    `name` is a registered short name (``kuhn_poker``) or an OpenSpiel game string
    (``kuhn_poker(players=3)``), whose parameters `params` then overrides. Unknown names raise
    `UnknownGameError`; unknown parameters and values OpenSpiel rejects raise `GameOptionError`.
    """
    if not isinstance(name, str):
        raise UnknownGameError(f"an OpenSpiel game name must be a string, got {name!r}")
    merged: dict[str, Any] = {}
    if "(" in name:
        try:
            parsed = dict(pyspiel.game_parameters_from_string(name))
        except pyspiel.SpielError as error:
            raise UnknownGameError(f"cannot parse OpenSpiel game string {name!r}: {error}") from None
        name = parsed.pop("name")
        merged.update(parsed)
    merged.update(params or {})

    types = _registered_types()
    if name not in types:
        close = difflib.get_close_matches(name, list(types), n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise UnknownGameError(f"unknown OpenSpiel game {name!r}{hint}")
    game_type = types[name]
    spec = game_type.parameter_specification

    converted: dict[str, Any] = {}
    for key, value in merged.items():
        if key not in spec:
            valid = ", ".join(sorted(spec)) or "none"
            raise GameOptionError(f"OpenSpiel game {name!r} has no parameter {key!r} (valid parameters: {valid})")
        converted[key] = _convert_parameter(name, key, value, spec[key])
    for key, value in converted.items():
        _check_range(name, key, value, spec[key])
    _check_relations(name, {**dict(spec), **converted})
    players = converted.get("players")
    # Checked here because pyspiel prints its own failure to stderr before raising.
    if players is not None and not game_type.min_num_players <= players <= game_type.max_num_players:
        raise GameOptionError(
            f"OpenSpiel game {name!r} takes {game_type.min_num_players} to {game_type.max_num_players} players, got {players}"
        )

    cache_key = (name, tuple(sorted((k, repr(v) if isinstance(v, dict) else v) for k, v in converted.items())))
    game = _GAME_CACHE.get(cache_key)
    if game is None:
        try:
            with _quiet_stderr():
                game = pyspiel.load_game(name, converted)
                game.new_initial_state()  # some parameter checks only run when a state is made
        except (pyspiel.SpielError, RuntimeError, ValueError) as error:
            reason = str(error).strip().splitlines()[-1] if str(error).strip() else type(error).__name__
            raise GameOptionError(f"OpenSpiel game {name!r} rejected parameters {converted}: {reason}") from None
        # pyspiel games are immutable, so one instance can be shared by every env and evaluator.
        _GAME_CACHE[cache_key] = game
    return game


# Integer parameters whose default is positive are counts (players, cards, dice, rows, ...):
# OpenSpiel asserts on, or crashes (a segfault for connect_four's rows=0) at, a count below 1, so
# such a value is refused before it reaches OpenSpiel. Sizes are bounded too, so that an option
# cannot ask for a board or deck too large to allocate or to play out.
MAX_COUNT = 10_000
_MAX_SIZES: dict[str, dict[str, int]] = {
    "connect_four": {"rows": 100, "columns": 100, "x_in_row": 100},
    "tic_tac_toe": {},
    "goofspiel": {"num_cards": 100},
    "liars_dice": {"numdice": 20, "dice_sides": 100},
    "leduc_poker": {"suits": 100, "cards": 100},
}


def _check_range(game: str, key: str, value: Any, default: Any) -> None:
    """Refuse a count (an int parameter with a positive default) below 1 or above its bound."""
    if isinstance(default, bool) or not isinstance(default, int) or isinstance(value, bool) or not isinstance(value, int):
        return
    if default < 1:
        return
    if value < 1:
        raise GameOptionError(f"parameter {key!r} of OpenSpiel game {game!r} is a count and must be >= 1, got {value}")
    high = _MAX_SIZES.get(game, {}).get(key, MAX_COUNT)
    if value > high:
        raise GameOptionError(f"parameter {key!r} of OpenSpiel game {game!r} must be <= {high}, got {value}")


@contextlib.contextmanager
def _quiet_stderr() -> Any:
    """Silence file descriptor 2 for a block: OpenSpiel prints a failed check to it before raising SpielError."""
    import os
    import sys

    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


# String parameters of the built-in games and the values OpenSpiel accepts.
_CHOICES: dict[str, dict[str, tuple[str, ...]]] = {
    "goofspiel": {
        "points_order": ("random", "descending", "ascending"),
        "returns_type": ("win_loss", "point_difference", "total_points"),
    },
    "liars_dice": {"bidding_rule": ("reset-face", "reset-quantity")},
}


def _check_relations(game: str, params: dict[str, Any]) -> None:
    """Refuse the parameter values and combinations of the built-in games that OpenSpiel cannot play or checks noisily."""
    for key, choices in _CHOICES.get(game, {}).items():
        if key in params and params[key] not in choices:
            raise GameOptionError(
                f"parameter {key!r} of OpenSpiel game {game!r} must be one of {', '.join(choices)}, got {params[key]!r}"
            )
    if game == "goofspiel":
        turns, cards = params.get("num_turns"), params.get("num_cards")
        if isinstance(turns, int) and isinstance(cards, int) and turns != -1 and not 1 <= turns <= cards:
            raise GameOptionError(
                f"parameter 'num_turns' of OpenSpiel game 'goofspiel' must be -1 (all cards) or in [1, num_cards={cards}], got {turns}"
            )
    if game == "leduc_poker":
        first, players = params.get("starting_player"), params.get("players")
        if isinstance(first, int) and isinstance(players, int) and not 0 <= first < players:
            raise GameOptionError(
                f"parameter 'starting_player' of OpenSpiel game 'leduc_poker' must be in [0, {players - 1}], got {first}"
            )


def _convert_parameter(game: str, key: str, value: Any, default: Any) -> Any:
    def bad() -> GameOptionError:
        return GameOptionError(
            f"parameter {key!r} of OpenSpiel game {game!r} must be {type(default).__name__}, got {value!r}"
        )

    if isinstance(default, bool):
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        # The registry guesses types of CLI strings, so "1" may arrive as the int 1.
        if isinstance(value, numbers.Integral) and value in (0, 1):
            return bool(value)
        if isinstance(value, str) and value.strip().lower() in ("1", "true", "yes", "on", "0", "false", "no", "off"):
            return value.strip().lower() in ("1", "true", "yes", "on")
        raise bad()
    if isinstance(default, int):
        if isinstance(value, (bool, np.bool_)):
            raise bad()
        if isinstance(value, numbers.Integral):
            return int(value)
        if isinstance(value, str):
            try:
                return int(value.strip())
            except ValueError:
                raise bad() from None
        raise bad()
    if isinstance(default, float):
        if isinstance(value, (bool, np.bool_)):
            raise bad()
        if isinstance(value, numbers.Real):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value.strip())
            except ValueError:
                raise bad() from None
        raise bad()
    if isinstance(default, str):
        if isinstance(value, str):
            return value
        # A CLI value such as "4" reaches us as a number after the registry's type guess.
        if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
            return str(value)
        raise bad()
    if isinstance(default, dict):  # a nested game, e.g. turn_based_simultaneous_game(game=...)
        if isinstance(value, dict):
            return value
        if isinstance(value, str):
            try:
                return dict(pyspiel.game_parameters_from_string(value))
            except pyspiel.SpielError as error:
                raise GameOptionError(f"parameter {key!r} of OpenSpiel game {game!r}: {error}") from None
        raise bad()
    return value


def _as_game(game: pyspiel.Game | str) -> pyspiel.Game:
    return load_game(game, {}) if isinstance(game, str) else game


# --- shared machinery of the two environments ------------------------------------------------


class _OpenSpielBase:
    """What both environments share: spaces, chance sampling and the observation convention."""

    def _setup(self, game: pyspiel.Game, render_mode: str | None) -> None:
        if render_mode is not None and render_mode not in _RENDER_MODES:
            raise GameOptionError(f"render_mode must be None or one of {_RENDER_MODES}, got {render_mode!r}")
        game_type = game.get_type()
        if game_type.dynamics == pyspiel.GameType.Dynamics.MEAN_FIELD:
            raise GameOptionError(f"OpenSpiel game {game_type.short_name!r} is a mean-field game; it has no PettingZoo env")
        if game_type.provides_information_state_tensor:
            self._tensor_method = "information_state_tensor"
            shape = game.information_state_tensor_shape()
        elif game_type.provides_observation_tensor:
            self._tensor_method = "observation_tensor"
            shape = game.observation_tensor_shape()
        else:
            raise GameOptionError(f"OpenSpiel game {game_type.short_name!r} provides no observation tensor")
        self.game = game
        self.render_mode = render_mode
        self._num_players = game.num_players()
        self._num_actions = game.num_distinct_actions()
        # With terminal-only rewards every step's reward is zero until the end, which lets
        # step() skip reading rewards. Otherwise a step's reward is state.rewards() read once,
        # after the chance moves that follow the action, as OpenSpiel's rl_environment does:
        # games such as hanabi repeat the last move's reward at chance nodes, so summing it per
        # transition would count it twice, while reading it once per step sums to returns().
        self._terminal_rewards = game_type.reward_model == pyspiel.GameType.RewardModel.TERMINAL
        self.possible_agents = [agent_name(p) for p in range(self._num_players)]
        self._player_of = {agent: p for p, agent in enumerate(self.possible_agents)}
        size = int(np.prod(shape))
        self._observer = self._make_observer(game, size)
        self._no_actions = np.zeros(self._num_actions, dtype=np.int8)
        # One space object per agent, built once: PettingZoo requires the same object every call,
        # and separate objects keep seeding one agent's space from reseeding another's.
        self.observation_spaces = {
            agent: gymnasium.spaces.Dict(
                {
                    # OpenSpiel publishes no tensor bounds (pot sizes, points, ...): unbounded is the honest Box.
                    "observation": gymnasium.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32),
                    "action_mask": gymnasium.spaces.Box(0, 1, shape=(self._num_actions,), dtype=np.int8),
                }
            )
            for agent in self.possible_agents
        }
        self.action_spaces = {agent: gymnasium.spaces.Discrete(self._num_actions) for agent in self.possible_agents}
        self._rng = np.random.default_rng()
        self._new_state()

    def _make_observer(self, game: pyspiel.Game, size: int) -> Any:
        # OpenSpiel's observer writes the same tensor as information_state_tensor /
        # observation_tensor (its default observation types are defined as those, and the test
        # suite checks it step by step) straight into a float32 buffer, so observe() does not convert
        # the Python list those methods return.
        perfect_recall = self._tensor_method == "information_state_tensor"
        try:
            observer = make_observation(game, pyspiel.IIGObservationType(perfect_recall=perfect_recall))
        except pyspiel.SpielError:
            return None
        tensor = getattr(observer, "tensor", None)
        if not isinstance(tensor, np.ndarray) or tensor.dtype != np.float32 or tensor.size != size:
            return None
        return observer

    def _new_state(self) -> None:
        self._state = self.game.new_initial_state()
        self._done = False

    @property
    def state(self) -> pyspiel.State:
        """The current OpenSpiel state (never a chance node while an agent is to act)."""
        return self._state

    def observation_space(self, agent: str) -> gymnasium.spaces.Space:
        """The Dict(observation, action_mask) space of `agent` (the same object every call)."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Space:
        """Discrete(num_distinct_actions) for every agent (the same object every call)."""
        return self.action_spaces[agent]

    def player(self, agent: str) -> int:
        """The OpenSpiel player index of `agent`."""
        return self._player_of[agent]

    def info_state_key(self, agent: str) -> str:
        """`info_state_key` of `agent` at the current state: how exact evaluators index its policy."""
        return info_state_key(self._state, self._player_of[agent])

    def observe(self, agent: str) -> dict[str, np.ndarray]:
        """`agent`'s observation: its `observation_vector` and `legal_mask` at the current state."""
        player = self._player_of[agent]
        state = self._state
        observer = self._observer
        if observer is None:
            vector = np.asarray(getattr(state, self._tensor_method)(player), dtype=np.float32)
        else:
            observer.set_from(state, player)
            vector = observer.tensor.copy()  # the observer's buffer is overwritten by the next call
        # Every agent observes the terminal state once more (its dead step); nothing is legal there.
        mask = self._no_actions.copy() if self._done else np.asarray(state.legal_actions_mask(player), dtype=np.int8)
        return {"observation": vector, "action_mask": mask}

    def render(self) -> str | None:
        """The OpenSpiel state as text: returned for ``render_mode="ansi"``, printed for ``"human"``."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='ansi' or 'human'")
            return None
        text = str(self._state)
        if self.render_mode == "human":
            print(text)
            return None
        return text

    def close(self) -> None:
        """Nothing to release (OpenSpiel states are plain memory)."""

    def _seed(self, seed: int | None) -> None:
        if seed is not None:
            self._rng = np.random.default_rng(seed)

    def _resolve_chance(self) -> None:
        """Sample chance outcomes until a player is to move or the game is over."""
        state = self._state
        rng = self._rng
        while state.is_chance_node():
            u = rng.random()
            chosen = -1
            # Inverse-CDF sampling in plain Python: for a handful of outcomes this is cheaper than
            # rng.choice, and chance nodes come every episode.
            for action, prob in state.chance_outcomes():
                if prob > 0.0:
                    chosen = action
                    u -= prob
                    if u < 0.0:
                        break
            state.apply_action(chosen)

    def _check_action(self, agent: str, action: Any, legal: list[int]) -> int:
        try:
            chosen = operator.index(action)  # ints and numpy integers pass; floats and None do not
        except TypeError:
            raise ValueError(f"action of {agent} must be an integer, got {action!r}") from None
        if chosen not in legal:
            raise ValueError(
                f"illegal action {chosen} for {agent} in {self.game.get_type().short_name} (legal: {legal}); "
                "sample from the observation's action_mask"
            )
        return chosen


# --- turn-based games: AEC -------------------------------------------------------------------------


class OpenSpielAECEnv(_OpenSpielBase, AECEnv):
    """A turn-based OpenSpiel game as a PettingZoo AECEnv (agents ``player_0``.., chance sampled internally)."""

    metadata = {"name": "openspiel_aec", "is_parallelizable": False, "render_modes": list(_RENDER_MODES)}

    def __init__(self, game: pyspiel.Game | str, render_mode: str | None = None):
        """Wrap `game` (a pyspiel.Game or a name for `load_game`); simultaneous-move games are refused."""
        AECEnv.__init__(self)
        game = _as_game(game)
        game_type = game.get_type()
        if game_type.dynamics == pyspiel.GameType.Dynamics.SIMULTANEOUS:
            raise GameOptionError(
                f"OpenSpiel game {game_type.short_name!r} has simultaneous moves; use OpenSpielParallelEnv"
            )
        self._setup(game, render_mode)
        self.metadata = dict(self.metadata, name=f"openspiel_{game_type.short_name}")
        self.agents = []
        self._zeros = dict.fromkeys(self.possible_agents, 0.0)
        self._falses = dict.fromkeys(self.possible_agents, False)
        self.reset()

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        """Start a new episode (chance moves sampled from the generator that `seed` reseeds)."""
        self._seed(seed)
        self._new_state()
        agents = self.possible_agents
        self.agents = agents[:]
        self.rewards = self._zeros.copy()
        self._cumulative_rewards = self._zeros.copy()
        self.terminations = self._falses.copy()
        self.truncations = self._falses.copy()
        self.infos = {agent: {} for agent in agents}
        self._resolve_chance()
        if self._state.is_terminal():
            self._finish()
        else:
            self.agent_selection = agents[self._state.current_player()]

    def last(self, observe: bool = True) -> tuple[dict[str, np.ndarray] | None, float, bool, bool, dict]:
        """Observation, cumulative reward, terminated, truncated and info of the agent to act."""
        # AECEnv.last, minus its indirections: it runs before every single step.
        agent = self.agent_selection
        return (
            self.observe(agent) if observe else None,
            self._cumulative_rewards[agent],
            self.terminations[agent],
            self.truncations[agent],
            self.infos[agent],
        )

    def step(self, action: Any) -> None:
        """Apply the selected agent's action, then sample chance until the next agent moves or the game ends."""
        agent = self.agent_selection
        try:
            terminated = self.terminations[agent]
        except KeyError:
            raise ValueError("every agent has finished the episode; call reset() before step()") from None
        if terminated:
            self._dead_step(agent, action)
            return
        state = self._state
        chosen = self._check_action(agent, action, state.legal_actions())
        # The reward this agent collected since its last move was handed over by last().
        self._cumulative_rewards[agent] = 0.0
        state.apply_action(chosen)
        if self._terminal_rewards:
            if state.is_chance_node():
                self._resolve_chance()
            if state.is_terminal():
                self._finish()
            else:
                self.agent_selection = self.possible_agents[state.current_player()]
            return
        if state.is_chance_node():
            self._resolve_chance()
        for name, reward in zip(self.possible_agents, state.rewards()):
            self.rewards[name] = reward
            self._cumulative_rewards[name] += reward
        if state.is_terminal():
            self._finish(rewards_given=True)
        else:
            self.agent_selection = self.possible_agents[state.current_player()]

    def _dead_step(self, agent: str, action: Any) -> None:
        # PettingZoo's _was_dead_step, specialised: every agent terminates at the same moment,
        # so the next agent to take its dead step is simply the first one left.
        if action is not None:
            raise ValueError(f"{agent} has terminated; the only valid action is None")
        del self.terminations[agent], self.truncations[agent], self.rewards[agent]
        del self._cumulative_rewards[agent], self.infos[agent]
        agents = self.agents
        agents.remove(agent)
        rewards = self.rewards
        for name in agents:
            # Each reward was paid once, through the cumulative rewards; clearing it keeps
            # rewards[...] a per-step quantity as the AEC contract has it.
            rewards[name] = 0.0
        if agents:
            self.agent_selection = agents[0]

    def _finish(self, rewards_given: bool = False) -> None:
        if not rewards_given and self._terminal_rewards:
            # Terminal-reward games pay everything on the last transition: rewards = returns.
            for name, reward in zip(self.possible_agents, self._state.returns()):
                self.rewards[name] = reward
                self._cumulative_rewards[name] += reward
        self._done = True
        for name in self.agents:
            self.terminations[name] = True
        # Every agent now takes one dead step (action None), each seeing its final reward in last().
        self.agent_selection = self.agents[0]


# --- simultaneous-move games: Parallel -----------------------------------------------------------


class OpenSpielParallelEnv(_OpenSpielBase, ParallelEnv):
    """A simultaneous-move OpenSpiel game as a PettingZoo ParallelEnv (all players act at once)."""

    metadata = {"name": "openspiel_parallel", "is_parallelizable": True, "render_modes": list(_RENDER_MODES)}

    def __init__(self, game: pyspiel.Game | str, render_mode: str | None = None):
        """Wrap `game` (a pyspiel.Game or a name for `load_game`).

        At a node where only one player moves (a turn inside a simultaneous game, or any node
        of a turn-based game), the other agents' mask is all zeros and their actions are ignored.
        """
        game = _as_game(game)
        self._setup(game, render_mode)
        self.metadata = dict(self.metadata, name=f"openspiel_{game.get_type().short_name}")
        self.agents = []

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start a new episode; returns (observations, infos) for every agent."""
        self._seed(seed)
        self._new_state()
        self.agents = list(self.possible_agents)
        self._resolve_chance()
        if self._state.is_terminal():
            self._done = True
            self.agents = []
        return self._observations(self.possible_agents), {agent: {} for agent in self.possible_agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Apply every agent's action at once; returns observations, rewards, terminations, truncations, infos."""
        if not self.agents:
            raise ValueError("the episode is over; call reset() before step()")
        state = self._state
        if state.is_simultaneous_node():
            joint = []
            for player, agent in enumerate(self.possible_agents):
                if agent not in actions:
                    raise ValueError(f"missing action for {agent}; all agents act at a simultaneous node")
                joint.append(self._check_action(agent, actions[agent], state.legal_actions(player)))
            state.apply_actions(joint)
        else:
            current = state.current_player()
            agent = self.possible_agents[current]
            if agent not in actions:
                raise ValueError(f"missing action for {agent}, the agent to move")
            state.apply_action(self._check_action(agent, actions[agent], state.legal_actions(current)))

        agents = self.agents
        if self._terminal_rewards:
            self._resolve_chance()
            if state.is_terminal():
                rewards = dict(zip(agents, state.returns()))
            else:
                rewards = dict.fromkeys(agents, 0.0)
        else:
            self._resolve_chance()
            rewards = dict(zip(agents, state.rewards()))
        done = self._done = state.is_terminal()
        observations = self._observations(agents)
        terminations = dict.fromkeys(agents, done)
        truncations = dict.fromkeys(agents, False)
        infos = {agent: {} for agent in agents}
        if done:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _observations(self, agents: list[str]) -> dict[str, dict[str, np.ndarray]]:
        return {agent: self.observe(agent) for agent in agents}
