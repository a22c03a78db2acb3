"""PSRO on Kuhn poker with sampled payoffs: episodes the bandit schedule spends against uniform sampling, run by run.

Each run is a PSRO league (`league.loop.League`: exact best responses, Nash meta-solver) whose
payoff table is estimated from episodes only (``payoffs.method: sampled``,
`league.evaluation_schedule.sample_until_bound`): every generation, new matchups get 10 episodes,
then 20 at a time go where the schedule puts them, until the bound on the Nash meta-strategy's
NashConv over the 95% intervals is ≤ ``--epsilon`` (budget 200,000 a generation). Seeds are the
league's (they seed the episodes). Reported per schedule and seed, per generation: the episodes
played, whether the bound was reached, and the meta-strategy's exact exploitability (pyspiel's
best response, as every league reports it); and per schedule the total episodes, median and
range over seeds. The exact-payoff league's exploitability is given beside them.

    python bench/sampled_psro.py                                # 8 generations, epsilon 0.1, seeds 0 1 2
    python bench/sampled_psro.py --generations 2 --epsilon 0.3 --seeds 0 --name sampled_psro_smoke
"""

from __future__ import annotations

import argparse
import shlex
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import write_results  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=8)
    parser.add_argument("--epsilon", type=float, default=0.1)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--name", default="sampled_psro")
    args = parser.parse_args()
    from league.config import config_from_dict
    from league.loop import League

    def league(seed: int, payoffs: dict | None) -> League:
        data = {"league": {"game": "openspiel/kuhn_poker", "generations": args.generations, "seed": seed}}
        if payoffs is not None:
            data["payoffs"] = payoffs
        return League.create(config_from_dict(data)).run()

    exact = league(0, None)
    runs: dict[str, list[dict]] = {"bandit": [], "uniform": []}
    for seed in args.seeds:
        for schedule in runs:
            start = time.perf_counter()
            result = league(seed, {"method": "sampled", "schedule": schedule, "epsilon": args.epsilon})
            generations = [{"generation": h["generation"], "exploitability": h["exploitability"],
                            **h["payoff_sampling"]} for h in result.history]
            total = int(result.payoffs.count.sum())
            runs[schedule].append({"seed": seed, "total_episodes": total, "generations": generations,
                                   "wall_seconds": time.perf_counter() - start})
            print(f"{schedule} seed {seed}: {total} episodes, exploitability by generation "
                  f"{[round(g['exploitability'], 4) for g in generations]}", flush=True)
    summary = {s: {"median_total_episodes": statistics.median(r["total_episodes"] for r in group),
                   "min_total_episodes": min(r["total_episodes"] for r in group),
                   "max_total_episodes": max(r["total_episodes"] for r in group),
                   "final_exploitability": [r["generations"][-1]["exploitability"] for r in group],
                   "every_bound_reached": all(g["bound_reached"] for r in group for g in r["generations"])}
               for s, group in runs.items()}
    results = {"game": "openspiel/kuhn_poker", "generations": args.generations, "epsilon": args.epsilon,
               "exact_payoffs_exploitability": [h["exploitability"] for h in exact.history],
               "summary": summary,
               "bandit_over_uniform_episodes": [b["total_episodes"] / u["total_episodes"]
                                                for b, u in zip(runs["bandit"], runs["uniform"])],
               "runs": runs}
    command = "python " + " ".join(shlex.quote(a) for a in ["bench/sampled_psro.py", *sys.argv[1:]])
    print(write_results(args.name, command, list(args.seeds), results))


if __name__ == "__main__":
    main()
