"""`marl games`: list the registry, describe a game, play seeded random episodes."""

from __future__ import annotations

import argparse
from typing import Any

from marl.cli.args import add_command, add_command_group, bounded_int, seed_int

# Random episodes `marl games play` plays at most: past it a run takes days.
MAX_EPISODES = 10**7
from marl.cli.output import emit, table


def parse_options(pairs: list[str] | None) -> dict[str, str]:
    """`--option key=value` pairs as a dict (values converted later by the game's spec)."""
    from games.errors import GameOptionError

    options: dict[str, str] = {}
    for pair in pairs or []:
        if "=" not in pair:
            raise GameOptionError(f"--option {pair!r} is not of the form key=value")
        key, value = pair.split("=", 1)
        options[key.strip()] = value.strip()
    return options


def register(sub: Any) -> None:
    """Add `marl games list|info|play`."""
    games_sub = add_command_group(
        sub,
        "games",
        "list, describe and play the registered games",
        "The game registry. Example: marl games play openspiel/kuhn_poker --episodes 100",
    )
    add_command(games_sub, "list", "list every game id", "List every registered game. Example: marl games list --json", _list)

    p = add_command(
        games_sub,
        "info",
        "describe one game",
        "Players, moves, payoff structure, exact model and options of a game. "
        "Options go in the id (openspiel/kuhn_poker?players=3) or as --option key=value. "
        "Example: marl games info openspiel/kuhn_poker --option players=3",
        _info,
    )
    p.add_argument("game", metavar="ID")
    p.add_argument("--option", action="append", metavar="KEY=VALUE", help="a game option (repeatable)")

    p = add_command(
        games_sub,
        "play",
        "play seeded uniform-random episodes",
        "Play uniform-random episodes (legal actions only) and print the mean return per "
        "agent and the mean episode length. Example: marl games play matrix/rps --episodes 1000 --seed 1",
        _play,
    )
    p.add_argument("game", metavar="ID")
    p.add_argument(
        "--episodes", type=bounded_int(1, MAX_EPISODES, "a number of episodes"), default=10, help="number of episodes (default 10)"
    )
    p.add_argument("--seed", type=seed_int, default=0, help="random seed (default 0)")
    p.add_argument("--option", action="append", metavar="KEY=VALUE", help="a game option (repeatable)")


def _list(args: argparse.Namespace) -> int:
    import games

    specs = games.list_games()
    document = {"games": [s.to_dict() for s in specs]}
    rows = [
        (s.id, s.players(), "simultaneous" if s.simultaneous else "turn-based", s.kind, s.exact_model, s.description)
        for s in specs
    ]
    emit(document, table(["id", "players", "moves", "kind", "exact model", "description"], rows), args.json)
    return 0


def _info(args: argparse.Namespace) -> int:
    import games

    bare, query = games.parse_id(args.game)
    options: dict[str, Any] = {**query, **parse_options(args.option)}
    spec = games.spec(bare)
    document = spec.to_dict(**options)
    env = games.make(bare, **options)
    agents = list(env.possible_agents)
    document["agents"] = agents
    document["action_spaces"] = {a: str(env.action_space(a)) for a in agents}
    document["observation_spaces"] = {a: str(env.observation_space(a)) for a in agents}
    env.close()
    lines = [f"{k}: {v}" for k, v in document.items() if k not in ("action_spaces", "observation_spaces")]
    lines += [f"action space of {a}: {document['action_spaces'][a]}" for a in agents]
    lines += [f"observation space of {a}: {document['observation_spaces'][a]}" for a in agents]
    emit(document, "\n".join(lines), args.json)
    return 0


def _play(args: argparse.Namespace) -> int:
    import games
    from marl.play import play_episodes

    bare, query = games.parse_id(args.game)
    options: dict[str, Any] = {**query, **parse_options(args.option)}
    env = games.make(bare, **options)
    stats = play_episodes(env, None, episodes=args.episodes, seed=args.seed)
    env.close()
    summary = stats.summary()
    document = {"game": bare, "options": games.spec(bare).resolve_options(options), "seed": args.seed, **summary}
    rows = [(a, summary["mean_return"][a], summary["stderr_return"][a]) for a in summary["mean_return"]]
    text = (
        f"{bare}: {args.episodes} uniform-random episodes, seed {args.seed}\n"
        + table(["agent", "mean return", "std. error"], rows)
        + f"\nmean episode length: {summary['mean_length']:.4g}"
    )
    emit(document, text, args.json)
    return 0
