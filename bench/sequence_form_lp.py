"""The sequence-form LP on Kuhn and Leduc poker beside pyspiel's C++ CFR+ given the same wall time, in one run.

Ours (`games.sequence_form`): the tree walk into the sequence form, the sparse matrices, HiGHS's
dual simplex, the behavioural table; its exploitability by marl's exact evaluator
(`games.extensive.exploitability`) and by `pyspiel.exploitability` on the same table. Then
`pyspiel.CFRPlusSolver` on a freshly loaded game runs iterations until it has used the wall time
ours took (solver construction included), and its average policy's `pyspiel.exploitability` is
recorded. The two sides alternate within each repeat; every run is recorded, with medians and
ranges over the repeats. One untimed solve of Kuhn poker first imports scipy and HiGHS (about
1.5 s in a cold process), which no repeat then counts.

    python bench/sequence_form_lp.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import pyspiel

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import write_results  # noqa: E402

from games import extensive  # noqa: E402
from games.sequence_form import build_sequence_form, solve_form  # noqa: E402

GAMES = ("kuhn_poker", "leduc_poker")


def spread(values: list[float]) -> dict[str, float]:
    """Median, minimum and maximum of one measure over the repeats."""
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def run_ours(name: str) -> dict[str, Any]:
    """One cold solve: walk, matrices, LP, table; then its exploitability (not timed as solving)."""
    game = pyspiel.load_game(name)
    start = time.perf_counter()
    form = build_sequence_form(game)
    walked = time.perf_counter()
    solution = solve_form(form)
    table = extensive.check_table(game, solution.table, "sequence-form LP policy")
    total = time.perf_counter() - start
    marl_result = extensive.exploitability(game, table)
    policy = extensive.to_pyspiel_policy(game, table)
    return {
        "walk_s": walked - start,
        "matrices_s": solution.build_seconds,
        "lp_s": solution.lp_seconds,
        "total_s": total,
        "value": solution.value,
        "exploitability": marl_result.exploitability,
        "pyspiel_exploitability": float(pyspiel.exploitability(game, policy)),
        "num_sequences": list(solution.num_sequences),
    }


def run_cfr_plus(name: str, budget_s: float) -> dict[str, Any]:
    """pyspiel's C++ CFR+ for `budget_s` seconds of wall time; the exploitability of its average policy."""
    game = pyspiel.load_game(name)
    start = time.perf_counter()
    solver = pyspiel.CFRPlusSolver(game)
    iterations = 0
    while True:
        solver.evaluate_and_update_policy()
        iterations += 1
        if time.perf_counter() - start >= budget_s:
            break
    elapsed = time.perf_counter() - start
    average = solver.average_policy()
    return {
        "budget_s": budget_s,
        "elapsed_s": elapsed,
        "iterations": iterations,
        "exploitability": float(pyspiel.exploitability(game, average)),
    }


def bench_game(name: str, repeats: int) -> dict[str, Any]:
    """Ours and CFR+ alternately, `repeats` times."""
    ours_runs, cfr_runs = [], []
    for _ in range(repeats):
        ours = run_ours(name)
        ours_runs.append(ours)
        cfr_runs.append(run_cfr_plus(name, ours["total_s"]))
    return {
        "ours_sequence_form_lp": {
            "runs": ours_runs,
            **{key: spread([run[key] for run in ours_runs])
               for key in ("walk_s", "matrices_s", "lp_s", "total_s", "exploitability", "pyspiel_exploitability")},
        },
        "pyspiel_cfr_plus_same_wall_time": {
            "runs": cfr_runs,
            **{key: spread([run[key] for run in cfr_runs]) for key in ("elapsed_s", "iterations", "exploitability")},
        },
    }


def main() -> None:
    """Run both games and write bench/results/sequence_form_lp.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    run_ours("kuhn_poker")  # imports scipy.sparse, scipy.optimize and HiGHS outside the timings
    results = {name: bench_game(name, args.repeats) for name in GAMES}
    command = "python bench/sequence_form_lp.py " + " ".join(sys.argv[1:])
    path = write_results("sequence_form_lp", command.strip(), [], results)
    for name, result in results.items():
        ours, cfr = result["ours_sequence_form_lp"], result["pyspiel_cfr_plus_same_wall_time"]
        print(
            f"{name}: LP total {ours['total_s']['median']:.3f} s (walk {ours['walk_s']['median']:.3f}, "
            f"matrices {ours['matrices_s']['median']:.4f}, LP {ours['lp_s']['median']:.3f}), exploitability "
            f"{ours['exploitability']['median']:.2e}; CFR+ in the same time: {cfr['iterations']['median']:.0f} "
            f"iterations, exploitability {cfr['exploitability']['median']:.2e}"
        )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
