"""Regret of ε-greedy, UCB1, Thompson sampling and EXP3 on a 10-armed Bernoulli bandit, over 1000 runs.

The instance: arm means 0.9, 0.8, ..., 0.0 (arm a pays 1 with probability 0.9 − 0.1 a), the
same for every run; ``--runs`` independent runs of ``--horizon`` steps per learner, all runs of
a learner in one vectorised `marl.exploration.bandits.simulate`. Reported per learner, at up to 50
checkpoints spaced evenly in log T (rounded to whole steps, repeats dropped: 47 at 10⁵): the mean pseudo-regret and its median and full range over the
runs; the slope of the mean regret against ln T over the last decade of steps (``log_slope``),
beside the Lai–Robbins constant Σ Δ/KL of the instance (`lai_robbins_constant`: the slope no
uniformly good learner can beat asymptotically); for UCB1, the number of (run, checkpoint) pairs
whose regret exceeds Auer et al.'s (2002) Theorem 1 bound (a bound on the expectation, checked
here on every run). EXP3 uses Corollary 3.2's rate for the horizon. Wall seconds per learner.

    python bench/bandits.py                                  # 1000 runs x 100,000 steps
    python bench/bandits.py --runs 50 --horizon 2000 --name bandits_smoke
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import RESULTS, pyplot, save_figure, write_results  # noqa: E402
from marl.exploration.bandits import (  # noqa: E402
    BernoulliBandit, BetaThompson, EpsilonGreedy, Exp3, UCB1, exp3_gamma, lai_robbins_constant, log_slope, simulate,
    ucb1_regret_bound,
)

MEANS = [round(0.9 - 0.1 * a, 1) for a in range(10)]


def learners(runs: int, horizon: int) -> dict:
    """The learners by name, each a function of nothing that builds a fresh one for `runs` runs."""
    k = len(MEANS)
    return {
        "epsilon_greedy_0.1": lambda: EpsilonGreedy(runs, k, epsilon=0.1),
        "ucb1": lambda: UCB1(runs, k),
        "thompson_beta": lambda: BetaThompson(runs, k),
        "exp3": lambda: Exp3(runs, k, gamma=exp3_gamma(k, horizon)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--horizon", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--name", default="bandits")
    args = parser.parse_args()
    if args.runs < 1 or args.horizon < 10:
        parser.error("--runs must be at least 1 and --horizon at least 10")
    bandit = BernoulliBandit(MEANS)
    constant = lai_robbins_constant(MEANS)
    results: dict = {"means": MEANS, "runs": args.runs, "horizon": args.horizon,
                     "lai_robbins_constant": constant, "learners": {}}
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for index, (name, build) in enumerate(learners(args.runs, args.horizon).items()):
        start = time.perf_counter()
        run = simulate(bandit, build(), args.horizon, seed=args.seed + index)
        wall = time.perf_counter() - start
        mean = run.regret.mean(axis=0)
        entry = {
            "checkpoints": run.checkpoints.tolist(),
            "mean_regret": mean.tolist(),
            "median_regret": np.median(run.regret, axis=0).tolist(),
            "min_regret": run.regret.min(axis=0).tolist(),
            "max_regret": run.regret.max(axis=0).tolist(),
            "final": {"mean": float(mean[-1]), "median": float(np.median(run.regret[:, -1])),
                      "min": float(run.regret[:, -1].min()), "max": float(run.regret[:, -1].max())},
            "log_slope_last_decade": log_slope(run.checkpoints, mean),
            "best_arm_share_final": float(run.pulls[:, 0].mean() / args.horizon),
            "wall_seconds": wall,
        }
        if name == "ucb1":
            bound = ucb1_regret_bound(MEANS, run.checkpoints)
            entry["auer_bound"] = bound.tolist()
            entry["runs_over_bound"] = int(np.any(run.regret > bound[None, :], axis=1).sum())
        results["learners"][name] = entry
        print(f"{name}: mean regret {mean[-1]:.1f} (runs {run.regret[:, -1].min():.1f} to "
              f"{run.regret[:, -1].max():.1f}), slope {entry['log_slope_last_decade']:.2f} vs Lai-Robbins "
              f"{constant:.2f}, {wall:.1f} s", flush=True)
        ax.plot(run.checkpoints, mean, label=name)
        ax.fill_between(run.checkpoints, run.regret.min(axis=0), run.regret.max(axis=0), alpha=0.15)
    steps = np.asarray(results["learners"]["ucb1"]["checkpoints"], dtype=float)
    ax.plot(steps, constant * np.log(steps), "k--", label=f"Lai-Robbins {constant:.2f} ln T")
    ax.set_xscale("log")
    command = "python " + " ".join(shlex.quote(a) for a in ["bench/bandits.py", *sys.argv[1:]])
    path = write_results(args.name, command, [args.seed], results)
    save_figure(fig, ax, RESULTS / f"{args.name}.png", "steps T (log scale)", "pseudo-regret (mean, range over runs)",
                f"10-armed Bernoulli bandit, {args.runs} runs")
    print(path)


if __name__ == "__main__":
    main()
