"""COMA against its independent actor-critic baseline (IAC) on mpe/simple_spread: learning curves, 3 seeds each.

``--agents 5`` trains the five-agent presets (``*_simple_spread_n5.yaml``, the same with N=5):
more agents share the one team reward, so each agent's own action explains less of it.

Why this task: the three agents learn from one team reward (the mean of theirs: how well all
landmarks are covered, and the collisions), so an agent's return depends on what the others do.
IAC's critic Q(o_a, ·) sees only agent a's observation and must average the others' actions into
noise; COMA's critic Q(s, u_-a, ·) conditions on them, and its counterfactual baseline subtracts
the part of the team's value that agent a's own action did not cause. It is also the task the
project's other CTDE trainers are measured on (docs/benchmarks.md), so the curves sit beside theirs.

Each run trains a preset through `marl.train.train` (the code `marl train` runs) with ``seed=S``:
``configs/train/coma_simple_spread.yaml`` and ``configs/train/iac_simple_spread.yaml``, which differ
in ``trainer`` only (the same actor, hyperparameters and data per iteration). The curve is the
Trainer's greedy evaluation ``eval/mean_return`` (mean per-agent return over the preset's 20
evaluation episodes, the same episodes at every evaluation) every ``eval_every`` env steps; the
last checkpoint is evaluated once more on ``--final-episodes`` fresh episodes
(`bench.ippo_simple_spread.final_evaluation`). The uniform-random anchor of each seed is played
on the Trainer's evaluation episodes (`bench.ctde_mpe.random_anchor`). Runs go ``--jobs`` at a
time in separate processes, one torch thread each.

``bench/results/<name>.json`` (default ``coma.json``) holds every seed's curve, final evaluation,
wall and CPU seconds; per trainer and evaluation point the median and the full range (min, max)
over seeds with every seed's value; the evaluation points where the two trainers' ranges do not
overlap (``separated_at``); and the same summary of the final evaluations. ``<name>.png`` draws the
medians and ranges.

    python bench/coma.py                                      # 3 seeds each, the presets' 400k env steps
    python bench/coma.py --steps 2000 --eval-every 1000 --eval-episodes 2 --final-episodes 2 --seeds 0 --name coma_smoke
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import (  # noqa: E402
    RESULTS, plot_median_bands, pyplot, save_figure, separated, spread, summarise_curves, write_results,
)

ROOT = Path(__file__).resolve().parents[1]
PRESET_FILES = {
    3: {"coma": "coma_simple_spread.yaml", "iac": "iac_simple_spread.yaml"},
    5: {"coma": "coma_simple_spread_n5.yaml", "iac": "iac_simple_spread_n5.yaml"},
}


def preset_config(preset: str, seed: int, steps: int | None, eval_every: int | None, eval_episodes: int | None):
    """The `TrainConfig` of the preset file `preset` with `seed` and whichever of the schedule keys are given."""
    from marl.config import load_train_config

    overrides = [f"seed={seed}", "checkpoint_every=0"]
    for key, value in (("num_env_steps", steps), ("eval_every", eval_every), ("eval_episodes", eval_episodes)):
        if value is not None:
            overrides.append(f"{key}={value}")
    return load_train_config(ROOT / "configs" / "train" / preset, overrides)


def run_one(trainer: str, preset: str, seed: int, steps: int | None, eval_every: int | None, eval_episodes: int | None,
            final_episodes: int, out: Path) -> dict[str, Any]:
    """Train one preset run (in a worker process); its curve, final evaluation and times."""
    torch.set_num_threads(1)
    from bench.ippo_simple_spread import final_evaluation
    from marl.train import train

    config = preset_config(preset, seed, steps, eval_every, eval_episodes)
    if out.exists():
        shutil.rmtree(out)
    cpu0, wall0 = time.process_time(), time.perf_counter()
    summary = train(config, out, progress=False)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    curve = []
    for line in (out / "metrics.jsonl").read_text().splitlines():
        row = json.loads(line)
        if "eval/mean_return" in row:
            curve.append({"env_steps": row["env_steps"], "eval_mean_return": row["eval/mean_return"]})
    return {"trainer": trainer, "seed": seed, "env_steps": summary["env_steps"], "curve": curve,
            "final_policy": final_evaluation(out, final_episodes), "wall_seconds": wall, "cpu_seconds": cpu,
            "run_dir": str(out)}


def plot(summary: dict[str, list[dict[str, Any]]], anchor: float, path: Path, title: str) -> None:
    """Median curves with their min-max bands, and the random anchor."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    plot_median_bands(ax, summary, {"coma": "tab:blue", "iac": "tab:orange"})
    ax.axhline(anchor, color="grey", linestyle="--", label=f"uniform random {anchor:.1f}")
    save_figure(fig, ax, path, "env steps", "greedy mean return per agent", title)


def main() -> None:
    """Train every (trainer, seed) run, then write bench/results/<name>.json and .png."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, help="env steps per run (default: the presets' num_env_steps)")
    parser.add_argument("--eval-every", type=int, help="default: the presets' eval_every")
    parser.add_argument("--eval-episodes", type=int, help="default: the presets' eval_episodes")
    parser.add_argument("--final-episodes", type=int, default=200)
    parser.add_argument("--jobs", type=int, default=2, help="runs trained at the same time, one process each")
    parser.add_argument("--out-root", type=Path, default=ROOT / "runs" / "bench" / "coma")
    parser.add_argument("--name", default="coma", help="results file bench/results/<name>.json")
    parser.add_argument("--agents", type=int, choices=sorted(PRESET_FILES), default=3,
                        help="simple_spread's N: which preset pair to train")
    args = parser.parse_args()
    presets = PRESET_FILES[args.agents]
    if args.jobs < 1:
        parser.error("--jobs must be at least 1")
    torch.set_num_threads(1)
    from bench.ctde_mpe import random_anchor

    start = time.perf_counter()
    jobs = [(trainer, seed) for seed in args.seeds for trainer in presets]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(run_one, trainer, presets[trainer], seed, args.steps, args.eval_every, args.eval_episodes,
                               args.final_episodes, args.out_root / f"{trainer}_s{seed}") for trainer, seed in jobs]
        finished = [future.result() for future in futures]
    for run in finished:
        last = run["curve"][-1]["eval_mean_return"] if run["curve"] else None
        print(f"{run['trainer']} seed {run['seed']}: last evaluation {last}, final policy "
              f"{run['final_policy']['mean_return']:.2f} ({run['wall_seconds']:.0f} s)", flush=True)
    runs = {trainer: [r for r in finished if r["trainer"] == trainer] for trainer in presets}
    anchors = {seed: random_anchor(preset_config(presets["coma"], seed, args.steps, args.eval_every, args.eval_episodes))
               for seed in args.seeds}
    summary = {trainer: summarise_curves(group) for trainer, group in runs.items()}
    results = {
        "task": f"mpe/simple_spread?N={args.agents}, max_cycles 25, team reward = the agents' mean "
                "(greedy mean per-agent return)",
        "presets": {trainer: f"configs/train/{preset}" for trainer, preset in presets.items()},
        "steps_per_run": runs["coma"][0]["env_steps"],
        "random_anchor": {str(seed): value for seed, value in anchors.items()},
        "summary": summary,
        "separated_at": separated(summary, "coma", "iac"),
        "final_policy": {trainer: spread(group, [r["final_policy"]["mean_return"] for r in group])
                         for trainer, group in runs.items()},
        "final_episodes": args.final_episodes,
        "jobs": args.jobs,
        "wall_seconds_total": time.perf_counter() - start,
        "runs": runs,
    }
    command = "python " + " ".join(shlex.quote(a) for a in ["bench/coma.py", *sys.argv[1:]])
    path = write_results(args.name, command, list(args.seeds), results)
    plot(summary, statistics.median(anchors.values()), RESULTS / f"{args.name}.png",
         f"COMA vs IAC on mpe/simple_spread, N={args.agents}")
    print(f"separated at: {results['separated_at']}")
    print(path)


if __name__ == "__main__":
    main()
