"""The built-in games: `BUILTIN_SPECS`, the specs `games.registry` serves.

Only light modules are imported here (the MPE, classic and VMAS tables; no pettingzoo, pyspiel,
mpe2, torch or vmas): each spec builds its environment and exact model on demand.
"""

from __future__ import annotations

from typing import Any, Callable

from games.classic import CLASSIC_GAMES, make_classic
from games.mpe import MPE_SCENARIOS, make_mpe
from games.spec import GameSpec
from games.vmas_scenarios import VMAS_SCENARIOS, make_vmas, make_vmas_batched

BUILTIN_SPECS: list[GameSpec] = []
_add = BUILTIN_SPECS.append

# --- normal-form games (repeated-game ParallelEnv; exact model: NormalFormGame) ---------------
_MATRIX = {
    "rps": ("rock-paper-scissors", "zero-sum"),
    "biased_rps": ("biased rock-paper-scissors (OpenSpiel matrix_brps)", "zero-sum"),
    "matching_pennies": ("matching pennies", "zero-sum"),
    "prisoners_dilemma": ("the prisoner's dilemma", "general-sum"),
    "battle_of_sexes": ("battle of the sexes", "general-sum"),
    "stag_hunt": ("stag hunt", "general-sum"),
    "chicken": ("chicken (hawk-dove)", "general-sum"),
    "shapley": ("Shapley's 3x3 game (fictitious play cycles)", "general-sum"),
    "coordination": ("a pure coordination game (identical payoffs)", "cooperative"),
}


def _matrix_model(name: str):
    def build(options: dict[str, Any]):
        from games.normal_form import matrix_game

        return matrix_game(name)

    return build


def _matrix_env(name: str):
    def build(options: dict[str, Any]):
        from games.normal_form import matrix_game

        return matrix_game(name).parallel_env(rounds=options["rounds"])

    return build


for _name, (_desc, _kind) in _MATRIX.items():
    _add(
        GameSpec(
            id=f"matrix/{_name}",
            description=f"{_desc}; the env is the repeated game, observation = previous joint action",
            api="parallel",
            kind=_kind,  # type: ignore[arg-type]
            exact_model="normal-form",
            options={"rounds": 1},
            env_fn=_matrix_env(_name),
            model_fn=_matrix_model(_name),
        )
    )

# --- tabular Markov games (exact model: MarkovGame) -----------------------------------------
_MARKOV = {
    "soccer": ("Littman's (1994) two-player zero-sum soccer on a 4x5 grid", "zero-sum"),
    "grid_game": ("Hu & Wellman's (2003) general-sum grid game 1 on a 3x3 grid", "general-sum"),
    "riverswim": ("Strehl & Littman's (2008) RiverSwim, one swimmer on a chain (?states=6); a test of exploration",
                  "cooperative"),
    "dyna_maze": ("Sutton & Barto's Dyna maze (Example 8.1): 6x9 grid, +1 at the goal, 14 steps at best, gamma 0.95",
                  "cooperative"),
    "blocking_maze": ("Sutton & Barto's blocking maze (Example 8.2), one layout (?layout=initial|changed); "
                      "games.mazes.ChangingMazeEnv switches mid-run", "cooperative"),
    "shortcut_maze": ("Sutton & Barto's shortcut maze (Example 8.3), one layout (?layout=initial|changed); "
                      "games.mazes.ChangingMazeEnv switches mid-run", "cooperative"),
    "four_rooms": ("Sutton, Precup & Singh's (1999) four rooms: 13x13, +1 in the far corner (20 steps at best), "
                   "100 steps (?max_steps), in which a random walk arrives 0.7% of the time; ?scale=2: 26x26, "
                   "40 steps at best (a random walk: 0.04% within 200)", "cooperative"),
}
_ONE_PLAYER_MARKOV = ("riverswim", "dyna_maze", "blocking_maze", "shortcut_maze", "four_rooms")


# Options of a Markov game beyond max_steps, passed to its builder (soccer's start possession, say).
# The mazes' episodes end at the goal; their time limit (a truncation) is one a run practically never meets
# (a uniformly random walk from the Dyna maze's start takes 869 steps on average).
_MARKOV_OPTIONS: dict[str, dict[str, Any]] = {
    "soccer": {"start_ball": "random"}, "riverswim": {"states": 6}, "dyna_maze": {"max_steps": 100_000},
    "blocking_maze": {"max_steps": 100_000, "layout": "initial"}, "shortcut_maze": {"max_steps": 100_000, "layout": "initial"},
    "four_rooms": {"max_steps": 100, "scale": 1},
}


def _markov_game(name: str, options: dict[str, Any]):
    from games.markov import markov_game, soccer

    if name == "soccer":
        return soccer(start_ball=options["start_ball"])
    if name == "riverswim":
        from games.mdp import river_swim

        return river_swim(states=options["states"])
    if name in ("dyna_maze", "blocking_maze", "shortcut_maze"):
        from games import mazes

        return mazes.dyna_maze() if name == "dyna_maze" else getattr(mazes, name)(layout=options["layout"])
    if name == "four_rooms":
        from games.mazes import four_rooms

        return four_rooms(scale=options["scale"])
    return markov_game(name)


def _markov_model(name: str):
    def build(options: dict[str, Any]):
        return _markov_game(name, options)

    return build


def _markov_env(name: str):
    def build(options: dict[str, Any]):
        return _markov_game(name, options).parallel_env(max_steps=options["max_steps"])

    return build


for _name, (_desc, _kind) in _MARKOV.items():
    _add(
        GameSpec(
            id=f"markov/{_name}",
            description=_desc,
            api="parallel",
            kind=_kind,  # type: ignore[arg-type]
            exact_model="markov",
            options={"max_steps": 100, **_MARKOV_OPTIONS.get(_name, {})},
            env_fn=_markov_env(_name),
            model_fn=_markov_model(_name),
            players_fn=(lambda options: 1) if _name in _ONE_PLAYER_MARKOV else (lambda options: 2),
        )
    )

# --- OpenSpiel games (exact model: pyspiel.Game); options are OpenSpiel game parameters -------
_OPENSPIEL = {
    "kuhn_poker": ("Kuhn poker (2 or more players: ?players=3)", "aec"),
    "leduc_poker": ("Leduc hold'em", "aec"),
    "liars_dice": ("Liar's dice", "aec"),
    "tic_tac_toe": ("tic-tac-toe (OpenSpiel)", "aec"),
    "connect_four": ("connect four (OpenSpiel)", "aec"),
    "goofspiel": ("Goofspiel, simultaneous bids (default ?num_cards=4)", "parallel"),
    "matrix_rps": ("rock-paper-scissors as an OpenSpiel matrix game", "parallel"),
}
_OPENSPIEL_DEFAULTS: dict[str, dict[str, Any]] = {"goofspiel": {"num_cards": 4}}


def _openspiel_model(name: str):
    def build(options: dict[str, Any]):
        from games.openspiel_env import load_game

        return load_game(name, options)

    return build


def _openspiel_env(name: str, api: str):
    def build(options: dict[str, Any]):
        from games.openspiel_env import OpenSpielAECEnv, OpenSpielParallelEnv, load_game

        game = load_game(name, options)
        return OpenSpielAECEnv(game) if api == "aec" else OpenSpielParallelEnv(game)

    return build


for _name, (_desc, _api) in _OPENSPIEL.items():
    _add(
        GameSpec(
            id=f"openspiel/{_name}",
            description=_desc,
            api=_api,  # type: ignore[arg-type]
            kind="zero-sum",
            exact_model="openspiel",
            options=dict(_OPENSPIEL_DEFAULTS.get(_name, {})),
            players_fn=lambda options: int(options.get("players", 2)),
            env_fn=_openspiel_env(_name, _api),
            model_fn=_openspiel_model(_name),
            open_options=True,
        )
    )

# --- MPE (mpe2) and PettingZoo classic: metadata lives with their adapters --------------------


def _add_family(prefix: str, table: dict[str, dict[str, Any]], factory: Callable[[str, dict[str, Any]], Any]) -> None:
    for name, meta in table.items():

        def build(options: dict[str, Any], _name: str = name):
            return factory(_name, options)

        _add(
            GameSpec(
                id=f"{prefix}/{name}",
                description=meta["description"],
                api=meta["api"],
                kind=meta["kind"],
                exact_model="none",
                options=dict(meta["options"]),
                players_fn=meta["players"],
                env_fn=build,
            )
        )


_add_family("mpe", MPE_SCENARIOS, make_mpe)
_add_family("classic", CLASSIC_GAMES, make_classic)

# --- bsuite (the optional bsuite extra) ------------------------------------------------------------


def _deep_sea(options: dict[str, Any]):
    from games.bsuite_env import make_deep_sea

    return make_deep_sea(options)


_add(
    GameSpec(
        id="bsuite/deep_sea",
        description="bsuite's Deep Sea (Osband et al. 2019): an NxN grid (?size=N) the agent falls through one row a "
                    "step, moving left or right; only N moves right in a row reach the +1 treasure (each costs 0.01/N); "
                    "?deterministic=false: bsuite's windy variant; single agent agent_0 (bsuite extra)",
        api="parallel",
        kind="cooperative",
        exact_model="none",
        options={"size": 10, "deterministic": True, "mapping_seed": 42},
        players_fn=lambda options: 1,
        env_fn=_deep_sea,
    )
)

# --- VMAS (the optional vmas extra): each scenario is a one-copy ParallelEnv and natively batched ---


def _vmas_batched(name: str) -> Callable[[dict[str, Any], int, str, str, str | None], Any]:
    def build(options: dict[str, Any], num_envs: int, backend: str, device: str, seeding: str | None) -> Any:
        return make_vmas_batched(name, options, num_envs, backend, device, seeding)

    return build


for _name, _meta in VMAS_SCENARIOS.items():

    def _vmas_env(options: dict[str, Any], _scenario: str = _name) -> Any:
        return make_vmas(_scenario, options)

    _add(
        GameSpec(
            id=f"vmas/{_name}",
            description=f"{_meta['description']} (VMAS; optional extra)",
            api=_meta["api"],
            kind=_meta["kind"],
            exact_model="none",
            options=dict(_meta["options"]),
            players_fn=_meta["players"],
            env_fn=_vmas_env,
            batched_fn=_vmas_batched(_name),
        )
    )

# --- DIAL's switch riddle ----------------------------------------------------------------------


def _switch_env(options: dict[str, Any]):
    from games.switch_riddle import SwitchRiddleEnv

    return SwitchRiddleEnv(n=options["n"])


_add(
    GameSpec(
        id="switch_riddle",
        description="DIAL's switch riddle: n prisoners, a 1-bit switch, tell when all have visited",
        api="parallel",
        kind="cooperative",
        exact_model="none",
        options={"n": 3},
        players_fn=lambda options: int(options["n"]),
        env_fn=_switch_env,
    )
)

# --- the bit-flipping task of hindsight experience replay -----------------------------------------


def _bit_flipping_env(options: dict[str, Any]):
    from games.bit_flipping import BitFlippingEnv

    return BitFlippingEnv(n=options["n"])


_add(
    GameSpec(
        id="goals/bit_flipping",
        description="HER's bit flipping: flip n bits (?n=10) into a goal pattern in n steps, -1 a step until then; "
                    "observation [state bits, goal bits]; single agent agent_0",
        api="parallel",
        kind="cooperative",
        exact_model="none",
        options={"n": 10},
        players_fn=lambda options: 1,
        env_fn=_bit_flipping_env,
    )
)


def _point_reach_env(options: dict[str, Any]):
    from games.bit_flipping import PointReachEnv

    return PointReachEnv(max_steps=options["max_steps"], tolerance=options["tolerance"], speed=options["speed"])


_add(
    GameSpec(
        id="goals/point_reach",
        description="a point in [-1,1]^2 steered to a goal (Box(2) moves of 0.1), -1 a step until within 0.05 "
                    "(?tolerance), 50 steps (?max_steps); observation [position, goal]; single agent agent_0",
        api="parallel",
        kind="cooperative",
        exact_model="none",
        options={"max_steps": 50, "tolerance": 0.05, "speed": 0.1},
        players_fn=lambda options: 1,
        env_fn=_point_reach_env,
    )
)

# --- gymnasium single-agent environments, as one-agent ParallelEnvs (agent "agent_0") ----------
# `max_episode_steps` is the TimeLimit, a truncation; the defaults are gymnasium's registered
# limits, except CliffWalking-v1, which gymnasium registers without one: a uniformly random walk
# there can take tens of thousands of steps to reach the goal, so 500 keeps contract tests and
# early exploration bounded (the optimal episode takes 13).
_GYM: dict[str, tuple[str, dict[str, Any]]] = {
    "CartPole-v1": (
        "gymnasium CartPole-v1: balance a pole (Discrete(2) actions, Box(4) observations; ?mask_velocity=true: "
        "Box(2) cart position and pole angle only, the partially observed variant)",
        {"max_episode_steps": 500, "mask_velocity": False},
    ),
    "Acrobot-v1": ("gymnasium Acrobot-v1: swing a two-link arm up (Discrete(3), Box(6))", {"max_episode_steps": 500}),
    "Pendulum-v1": ("gymnasium Pendulum-v1: swing a pendulum up (Box(1) torque, Box(3))", {"max_episode_steps": 200}),
    "MountainCarContinuous-v0": (
        "gymnasium MountainCarContinuous-v0: drive up a hill (Box(1) force, Box(2))",
        {"max_episode_steps": 999},
    ),
    "CliffWalking-v1": (
        "gymnasium CliffWalking-v1: Discrete(48) cells, 4 moves, -100 off the cliff; time limit 500 added",
        {"max_episode_steps": 500, "is_slippery": False},
    ),
    "FrozenLake-v1": (
        "gymnasium FrozenLake-v1: Discrete cells, 4 moves, slippery ice (?is_slippery=false, ?map_name=8x8)",
        {"max_episode_steps": 100, "is_slippery": True, "map_name": "4x4"},
    ),
    "Taxi-v3": (
        "gymnasium Taxi-v3: Discrete(500) states, 6 actions (moves, pickup, dropoff), info action_mask",
        {"max_episode_steps": 200, "is_rainy": False, "fickle_passenger": False},
    ),
    "Blackjack-v1": (
        "gymnasium Blackjack-v1, Sutton & Barto's rules (sab): observation (player sum, dealer card, usable ace) "
        "as a MultiDiscrete int vector, 2 actions (stick, hit)",
        {"sab": True},
    ),
}
# The gym/* games with an exact model (games.mdp: a one-player MarkovGame read from gymnasium's
# transition table, Blackjack's by enumeration). The model has no TimeLimit: max_episode_steps
# is a truncation, not part of the MDP.
_GYM_MODELS = ("CliffWalking-v1", "FrozenLake-v1", "Taxi-v3", "Blackjack-v1")


def _gym_env(name: str):
    def build(options: dict[str, Any]):
        from games.gym_env import make_gym

        return make_gym(name, options)

    return build


def _gym_model(name: str):
    def build(options: dict[str, Any]):
        from games.mdp import gym_model

        return gym_model(name, options)

    return build


for _name, (_desc, _options) in _GYM.items():
    _add(
        GameSpec(
            id=f"gym/{_name}",
            description=f"{_desc}; single agent agent_0",
            api="parallel",
            kind="cooperative",  # one player: its interests coincide with the "team's"
            exact_model="markov" if _name in _GYM_MODELS else "none",
            options=dict(_options),
            players_fn=lambda options: 1,
            env_fn=_gym_env(_name),
            model_fn=_gym_model(_name) if _name in _GYM_MODELS else None,
        )
    )

# --- MiniGrid (the optional minigrid extra), in the gym/ family: the 7x7 view flattened ----------
# gymnasium id -> (what the task is, minigrid's own default max_steps: its truncation).
_MINIGRID: dict[str, tuple[str, int]] = {
    "MiniGrid-Empty-5x5-v0": ("an empty 5x5 room (3x3 floor), the goal in the far corner", 100),
    "MiniGrid-DoorKey-5x5-v0": ("pick up the key, unlock the door in the wall, reach the goal; 5x5, the layout drawn "
                                "at every reset", 250),
    "MiniGrid-DoorKey-6x6-v0": ("DoorKey on a 6x6 grid", 360),
    "MiniGrid-MultiRoom-N2-S4-v0": ("two small rooms joined by a closed door: open it, reach the goal", 40),
}


def _minigrid_env(name: str):
    def build(options: dict[str, Any]):
        from games.minigrid_env import make_minigrid

        return make_minigrid(name, options)

    return build


for _name, (_desc, _max_steps) in _MINIGRID.items():
    _add(
        GameSpec(
            id=f"gym/{_name}",
            description=f"MiniGrid {_name}: {_desc}; observation the agent's 7x7x3 view as Box(0, 1, (147,)), "
                        f"7 actions, ?max_steps= (truncation); single agent agent_0 (minigrid extra)",
            api="parallel",
            kind="cooperative",
            exact_model="none",
            options={"max_steps": _max_steps},
            players_fn=lambda options: 1,
            env_fn=_minigrid_env(_name),
        )
    )
