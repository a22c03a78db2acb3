"""Maximum-entropy IRL (marl.imitation.maxent_irl) on gridworlds: does the recovered reward's optimal policy match the expert's?

    python bench/maxent_irl.py [--seeds 0 1 2] [--demos 1 4 11 25 50 200]

Tasks (the exact models of `games.mdp`, γ = 0.95): FrozenLake 8x8 without slip, FrozenLake 4x4
slippery, CliffWalking. The expert is uniform over the optimal actions of the task's own reward;
its demonstrations start from states drawn uniformly over the non-terminal ones (seeded per run)
and end at a terminal state or after 200 steps. For each number of demonstrations and seed:

- IRL: `maxent_irl` with its defaults (arrival features, one weight per state; 1000 Adam steps),
  then value iteration on the task with the recovered reward; the score is the fraction of
  non-terminal states where its greedy action is optimal under the true reward
  (`optimal_action_agreement`);
- the same score for tabular behavioural cloning (A13.227) from the same demonstrations: the most
  frequent demonstrated action in each visited state, action 0 where the expert was never seen —
  what imitation without a reward gives on the states the demonstrations miss.

Writes bench/results/maxent_irl.json: every run, and per task and count the median and range.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import write_results  # noqa: E402
from games.mdp import cliff_walking, frozen_lake, with_gamma  # noqa: E402
from games.mdp_solvers import value_iteration  # noqa: E402
from marl.imitation.maxent_irl import maxent_irl, optimal_action_agreement, sample_trajectories  # noqa: E402

TASKS = {
    "frozen_lake_8x8": lambda: with_gamma(frozen_lake("8x8", is_slippery=False), 0.95),
    "frozen_lake_4x4_slippery": lambda: with_gamma(frozen_lake("4x4", is_slippery=True), 0.95),
    "cliff_walking": lambda: with_gamma(cliff_walking(), 0.95),
}


def expert_policy(game: Any) -> np.ndarray:
    """Uniform over the optimal actions of the game's own reward."""
    q = value_iteration(game).q
    best = np.nanmax(q, axis=1, keepdims=True)
    policy = np.where(q >= best - 1e-9, 1.0, 0.0)
    policy[np.asarray(game.terminal)] = 1.0
    return policy / policy.sum(axis=1, keepdims=True)


def bc_agreement(game: Any, demos: list) -> float:
    """The agreement score of tabular BC: the modal demonstrated action per visited state, action 0 elsewhere."""
    counts = np.zeros(np.asarray(game.rewards).shape[1:])
    for states, actions in demos:
        np.add.at(counts, (states, actions), 1.0)
    truth = value_iteration(game).q
    live = np.flatnonzero(~np.asarray(game.terminal))
    chosen = counts[live].argmax(axis=1)
    return float(np.mean(truth[live, chosen] >= np.nanmax(truth[live], axis=1) - 1e-6))


def main(argv: list[str] | None = None) -> int:
    """Every task, demonstration count and seed; the JSON after each task."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--demos", type=int, nargs="+", default=[1, 4, 11, 25, 50, 200])
    args = parser.parse_args(argv)
    command = "python bench/maxent_irl.py " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    results: dict[str, Any] = {}
    for task, build in TASKS.items():
        game = build()
        expert = expert_policy(game)
        live = ~np.asarray(game.terminal)
        runs: dict[str, dict[str, Any]] = {}
        for count in args.demos:
            for seed in args.seeds:
                demos = sample_trajectories(game, expert, count, np.random.default_rng([seed, count]),
                                            starts=live / live.sum())
                start = time.perf_counter()
                fit = maxent_irl(game, demos)
                wall = time.perf_counter() - start
                runs[f"{count}/{seed}"] = {
                    "demonstrations": count, "seed": seed, "steps": int(sum(len(s) for s, _ in demos)),
                    "irl_agreement": optimal_action_agreement(game, fit.rewards), "bc_agreement": bc_agreement(game, demos),
                    "first_gap": fit.gaps[0], "final_gap": fit.gaps[-1], "wall_s": round(wall, 2),
                }
                print(f"{task} {count} demos seed {seed}: IRL {runs[f'{count}/{seed}']['irl_agreement']:.3f}, "
                      f"BC {runs[f'{count}/{seed}']['bc_agreement']:.3f} ({wall:.1f} s)", flush=True)
        summary = {}
        for count in args.demos:
            rows = [r for r in runs.values() if r["demonstrations"] == count]
            summary[str(count)] = {key: {"median": float(np.median([r[key] for r in rows])),
                                         "range": [min(r[key] for r in rows), max(r[key] for r in rows)]}
                                   for key in ("irl_agreement", "bc_agreement")}
        results[task] = {"states": int(live.sum()), "runs": runs, "summary": summary}
        write_results("maxent_irl", command.strip(), list(args.seeds), {"demonstrations": args.demos, "tasks": results})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
