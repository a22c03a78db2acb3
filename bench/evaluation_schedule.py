"""Payoff samples a bandit schedule needs against uniform sampling, on the meta-game of a PSRO run on Kuhn poker.

The PSRO run: ``configs/league/kuhn_psro_exact.yaml`` (exact best responses, Nash meta-solver)
for ``--generations`` generations, in this process. Its populations' matchups are then
estimated from episodes only (pyspiel play of the members' tables, `openspiel_sampler`), as a
league without an exact model would, by each schedule of `league.evaluation_schedule` until the
Nash meta-strategy of the estimated table is within ``--epsilon`` of an equilibrium of every
table its 95% intervals allow (the bound B ≤ ε). Reported per schedule and sampling seed: the
episodes used, whether the bound was reached, and the meta-strategy's NashConv in the exact
meta-game (the run's exact payoff table), with the exact meta-strategy's value beside it.

    python bench/evaluation_schedule.py                       # 8 generations, epsilon 0.1, seeds 0 1 2
    python bench/evaluation_schedule.py --generations 3 --epsilon 0.3 --seeds 0 --name evaluation_schedule_smoke
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import write_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=8)
    parser.add_argument("--epsilon", type=float, default=0.1)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--budget", type=int, default=2_000_000)
    parser.add_argument("--name", default="evaluation_schedule")
    args = parser.parse_args()
    import pyspiel

    from games.nash_lp import zero_sum_lp
    from league.config import load_config
    from league.evaluation_schedule import SCHEDULES, evaluate_meta_game, openspiel_sampler
    from league.loop import League

    config = load_config(ROOT / "configs" / "league" / "kuhn_psro_exact.yaml")
    config = dataclasses.replace(config, league=dataclasses.replace(config.league, generations=args.generations))
    league = League.create(config)
    league.run()
    tables = [[m.policy.table for m in league.populations[league.seat_population[s]].members] for s in (0, 1)]
    exact = league.payoffs.values()[0]
    value, _, _ = zero_sum_lp(exact)
    sampler = openspiel_sampler(pyspiel.load_game("kuhn_poker"), tables[0], tables[1])
    runs: dict[str, list[dict]] = {s: [] for s in SCHEDULES}
    for seed in args.seeds:
        for schedule in SCHEDULES:
            start = time.perf_counter()
            result = evaluate_meta_game(sampler, exact.shape, schedule, args.epsilon, budget=args.budget, seed=seed)
            row, col = result.meta_strategy
            runs[schedule].append({
                "seed": seed, "samples": result.samples, "stopped": result.stopped, "bound": result.bound,
                "exact_nash_conv": float((exact @ col).max() - (row @ exact).min()),
                "meta_strategy": [row.tolist(), col.tolist()],
                "samples_per_matchup": result.table.count.tolist(),
                "trace": result.trace, "wall_seconds": time.perf_counter() - start,
            })
            print(f"{schedule} seed {seed}: {result.samples} episodes, bound {result.bound:.4f}, "
                  f"exact NashConv {runs[schedule][-1]['exact_nash_conv']:.4f}", flush=True)
    summary = {}
    for schedule, group in runs.items():
        samples = [r["samples"] for r in group]
        summary[schedule] = {"median_samples": statistics.median(samples), "min_samples": min(samples),
                             "max_samples": max(samples), "all_stopped": all(r["stopped"] for r in group),
                             "exact_nash_conv": [r["exact_nash_conv"] for r in group]}
    ratio = [b["samples"] / u["samples"] for b, u in zip(runs["bandit"], runs["uniform"])]
    results = {
        "psro": {"preset": "configs/league/kuhn_psro_exact.yaml", "generations": args.generations,
                 "population_sizes": list(exact.shape), "exact_meta_value": value},
        "epsilon": args.epsilon, "min_samples": 10, "chunk": 20,
        "summary": summary, "bandit_over_uniform_samples": ratio, "runs": runs,
    }
    command = "python " + " ".join(shlex.quote(a) for a in ["bench/evaluation_schedule.py", *sys.argv[1:]])
    print(write_results(args.name, command, list(args.seeds), results))


if __name__ == "__main__":
    main()
