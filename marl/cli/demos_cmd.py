"""`marl demos`: record demonstrations from a trained run, and describe a demonstrations file.

    marl demos record runs/ppo_cartpole --episodes 25 --out demos/cartpole.npz
    marl demos show demos/cartpole.npz

The file format is `marl.imitation.demonstrations`'s (an ``.npz`` that loads without pickle);
``learner: bc``, ``gail`` and ``gaifo`` read it through ``learner_config.demonstrations``.
"""

from __future__ import annotations

import argparse
from typing import Any

from marl.cli.args import add_command, add_command_group, bounded_int, output_file, seed_int
from marl.cli.output import emit, table

MAX_EPISODES = 10**6


def register(sub: Any) -> None:
    """Add `marl demos record|show`."""
    group = add_command_group(sub, "demos", "record and describe demonstrations (imitation learning)",
                              "Demonstrations for imitation learners. Example: "
                              "marl demos record runs/ppo_cartpole --episodes 25 --out demos/cartpole.npz")
    p = add_command(group, "record", "play a trained run's policies and save their trajectories",
                    "Play complete episodes with the greedy policies of a `marl train` run (its last checkpoint) "
                    "and write every chosen agent's transitions to a demonstrations file. Example: "
                    "marl demos record runs/ppo_cartpole --episodes 25 --out demos/cartpole.npz", _record)
    p.add_argument("run", metavar="RUN", help="a run directory of marl train (or its checkpoint.pt)")
    p.add_argument("--episodes", type=bounded_int(1, MAX_EPISODES, "a number of episodes"), required=True,
                   help="complete episodes to record")
    p.add_argument("--out", type=output_file, required=True, metavar="FILE", help="the demonstrations file (.npz)")
    p.add_argument("--seed", type=seed_int, default=0, help="seed of the episodes and of the actions drawn (default 0)")
    p.add_argument("--agent", action="append", metavar="AGENT", help="record this agent only (repeatable; default all)")
    p.add_argument("--explore", action="store_true", help="act with the exploring policies instead of the greedy ones")
    p = add_command(group, "show", "describe a demonstrations file",
                    "Game, agents, episodes, transitions and returns of a demonstrations file. "
                    "Example: marl demos show demos/cartpole.npz", _show)
    p.add_argument("file", metavar="FILE")


def _summary(demos: Any) -> dict[str, Any]:
    import numpy as np

    returns = demos.episode_returns()
    return {
        "game": demos.meta.get("game"), "game_options": demos.meta.get("game_options", {}), "agents": demos.agents,
        "episodes": demos.num_episodes, "transitions": len(demos), "masks": demos.legal_mask is not None,
        "mean_return": float(np.mean(returns)), "min_return": float(np.min(returns)),
        "max_return": float(np.max(returns)), "source": demos.meta.get("source", ""),
    }


def _text(summary: dict[str, Any], head: str) -> str:
    rows = [(key, summary[key]) for key in ("game", "agents", "episodes", "transitions", "masks", "mean_return",
                                             "min_return", "max_return", "source")]
    return head + "\n" + table(["field", "value"], rows)


def _record(args: argparse.Namespace) -> int:
    from marl.imitation.demonstrations import record_from_run, save_demonstrations

    demos = record_from_run(args.run, episodes=args.episodes, seed=args.seed, agents=args.agent, explore=args.explore)
    path = save_demonstrations(args.out, demos)
    summary = {**_summary(demos), "file": str(path)}
    emit(summary, _text(summary, f"wrote {path}"), args.json)
    return 0


def _show(args: argparse.Namespace) -> int:
    from marl.imitation.demonstrations import load_demonstrations

    summary = {**_summary(load_demonstrations(args.file)), "file": args.file}
    emit(summary, _text(summary, args.file), args.json)
    return 0
