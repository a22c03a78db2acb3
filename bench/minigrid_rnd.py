"""PPO with and without RND on MiniGrid DoorKey-6x6: learning curves at equal env steps, 3 seeds each.

Why this task: DoorKey's only reward comes at the goal, behind a locked door whose key must be
found and picked up first (1 − 0.9 × steps / 360, else 0 when the 360 steps run out), and the
layout is drawn again at every reset. Random play reaches the goal now and then, so plain PPO
gets some signal; the question is whether RND's novelty bonus (A13.240) gets it there in fewer
env steps. On DoorKey-5x5 the same PPO solves the task too early for a bonus to show
(docs/benchmarks.md); the 6x6 grid is the next size up.

Each run trains a preset through `marl.train.train` (the code `marl train` runs) with ``seed=S``:
``configs/train/ppo_minigrid_doorkey.yaml`` and ``configs/train/ppo_rnd_minigrid_doorkey.yaml``,
which hold the same PPO (its config is the RND preset's ``inner_config``), env copies and env-step
budget; the second wraps it in ``learner: intrinsic`` with ``kind: rnd``. The observation is
`games.minigrid_env`'s: the agent's 7x7x3 view, 147 floats in [0, 1]. The curve is the Trainer's
greedy evaluation ``eval/mean_return`` (the preset's 20 evaluation episodes, the same layouts at
every evaluation) every ``eval_every`` env steps, beside the mean return of the training
episodes (sampled actions) logged since the previous evaluation. The last checkpoint is
evaluated once more on ``--final-episodes`` fresh layouts, greedily and with sampled actions
(mean return and the fraction of episodes that reach the goal). Runs go ``--jobs`` at a time in
separate processes, one torch thread each. ``--coef`` overrides the RND preset's β (trials).

``bench/results/<name>.json`` (default ``minigrid_rnd.json``) holds every seed's curves, final
evaluations, wall and CPU seconds; per method and evaluation point the median and the full range
(min, max) over seeds with every seed's value; the evaluation points where the two methods'
ranges do not overlap (``separated_at``); and the same summary of the final evaluations.
``<name>.png`` draws the medians and ranges.

    python bench/minigrid_rnd.py                              # seeds 1-3, the presets' 250k env steps
    python bench/minigrid_rnd.py --steps 4096 --eval-every 2048 --eval-episodes 2 --final-episodes 4 --seeds 0 --name minigrid_rnd_smoke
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
    RESULTS, marl_greedy_returns, plot_median_bands, pyplot, save_figure, separated, spread, summarise_curves,
    write_results,
)

ROOT = Path(__file__).resolve().parents[1]
PRESETS = {"ppo": "ppo_minigrid_doorkey.yaml", "ppo_rnd": "ppo_rnd_minigrid_doorkey.yaml"}
AGENT = "agent_0"
FINAL_SEED = 10**6  # the final evaluation's layouts: never the Trainer's evaluation episodes


def preset_config(method: str, seed: int, steps: int | None, eval_every: int | None, eval_episodes: int | None,
                  coef: float | None):
    """The `TrainConfig` of `method`'s preset with `seed`, whichever schedule keys are given, and β for RND."""
    from marl.config import load_train_config

    overrides = [f"seed={seed}", "checkpoint_every=0"]
    for key, value in (("num_env_steps", steps), ("eval_every", eval_every), ("eval_episodes", eval_episodes)):
        if value is not None:
            overrides.append(f"{key}={value}")
    if coef is not None and method == "ppo_rnd":
        overrides.append(f"learner_config.coef={coef}")
    return load_train_config(ROOT / "configs" / "train" / PRESETS[method], overrides)


def final_evaluation(config: Any, run: Path, episodes: int) -> dict[str, Any]:
    """The last checkpoint on `episodes` fresh layouts, greedy and sampling: mean return and goal rate of each."""
    from marl.checkpoint import load_checkpoint
    from marl.train import CHECKPOINT_FILE, Trainer

    tensors, _ = load_checkpoint(run / CHECKPOINT_FILE)
    trainer = Trainer(config, run)  # builds the learners only; writes nothing
    trainer.learners.load_state_dict(tensors["learners"])
    out: dict[str, Any] = {"episodes": episodes}
    for mode, explore in (("greedy", False), ("sampling", True)):
        policy = trainer.learners.policies(explore=explore)[AGENT]
        returns = marl_greedy_returns(policy, trainer.game.make_env, episodes, FINAL_SEED)
        out[mode] = {"mean_return": statistics.fmean(returns),
                     "goal_rate": sum(r > 0.0 for r in returns) / len(returns)}
    return out


def curves(out: Path) -> tuple[list[dict[str, float]], list[dict[str, float]]]:
    """(greedy evaluations, mean training-episode return between evaluations) read from metrics.jsonl."""
    greedy, training, pending = [], [], []
    for line in (out / "metrics.jsonl").read_text().splitlines():
        row = json.loads(line)
        if f"charts/{AGENT}/episode_return" in row:
            pending.append((row[f"charts/{AGENT}/episode_return"], row.get("charts/episodes", 1.0)))
        if "eval/mean_return" in row:
            greedy.append({"env_steps": row["env_steps"], "eval_mean_return": row["eval/mean_return"]})
            weight = sum(n for _, n in pending)
            training.append({"env_steps": row["env_steps"],
                             "train_mean_return": sum(v * n for v, n in pending) / weight if weight else None})
            pending = []
    return greedy, training


def run_one(method: str, seed: int, steps: int | None, eval_every: int | None, eval_episodes: int | None,
            coef: float | None, final_episodes: int, out: Path) -> dict[str, Any]:
    """Train one preset run (in a worker process); its curves, final evaluation and times."""
    torch.set_num_threads(1)
    from marl.train import train

    config = preset_config(method, seed, steps, eval_every, eval_episodes, coef)
    if out.exists():
        shutil.rmtree(out)
    cpu0, wall0 = time.process_time(), time.perf_counter()
    summary = train(config, out, progress=False)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    greedy, training = curves(out)
    return {"method": method, "seed": seed, "env_steps": summary["env_steps"], "curve": greedy,
            "training_curve": training, "final_policy": final_evaluation(config, out, final_episodes),
            "wall_seconds": wall, "cpu_seconds": cpu, "run_dir": str(out)}


def plot(summary: dict[str, list[dict[str, Any]]], path: Path) -> None:
    """Median greedy curves with their min-max bands."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    plot_median_bands(ax, summary, {"ppo": "tab:orange", "ppo_rnd": "tab:blue"})
    save_figure(fig, ax, path, "env steps", "greedy mean return (20 layouts)", "PPO vs PPO + RND, MiniGrid DoorKey-6x6")


def main() -> None:
    """Train every (method, seed) run, then write bench/results/<name>.json and .png."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3],
                        help="default 1-3: seed 0 ran the trials that chose the task and budget")
    parser.add_argument("--steps", type=int, help="env steps per run (default: the presets' num_env_steps)")
    parser.add_argument("--eval-every", type=int, help="default: the presets' eval_every")
    parser.add_argument("--eval-episodes", type=int, help="default: the presets' eval_episodes")
    parser.add_argument("--final-episodes", type=int, default=200)
    parser.add_argument("--coef", type=float, help="RND's beta (default: the RND preset's)")
    parser.add_argument("--methods", nargs="+", choices=sorted(PRESETS), default=sorted(PRESETS))
    parser.add_argument("--jobs", type=int, default=2, help="runs trained at the same time, one process each")
    parser.add_argument("--out-root", type=Path, default=ROOT / "runs" / "bench" / "minigrid_rnd")
    parser.add_argument("--name", default="minigrid_rnd", help="results file bench/results/<name>.json")
    args = parser.parse_args()
    if args.jobs < 1:
        parser.error("--jobs must be at least 1")
    torch.set_num_threads(1)

    start = time.perf_counter()
    jobs = [(method, seed) for seed in args.seeds for method in args.methods]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(run_one, method, seed, args.steps, args.eval_every, args.eval_episodes, args.coef,
                               args.final_episodes, args.out_root / f"{method}_s{seed}") for method, seed in jobs]
        finished = [future.result() for future in futures]
    for run in finished:
        final = run["final_policy"]
        print(f"{run['method']} seed {run['seed']}: greedy curve {[round(p['eval_mean_return'], 2) for p in run['curve']]}; "
              f"final greedy {final['greedy']['mean_return']:.3f} (goal {final['greedy']['goal_rate']:.2f}), sampling "
              f"{final['sampling']['mean_return']:.3f} (goal {final['sampling']['goal_rate']:.2f}) "
              f"({run['cpu_seconds']:.0f} s CPU)", flush=True)
    runs = {method: [r for r in finished if r["method"] == method] for method in args.methods}
    summary = {method: summarise_curves(group) for method, group in runs.items()}
    configs = {method: preset_config(method, args.seeds[0], args.steps, args.eval_every, args.eval_episodes, args.coef)
               for method in args.methods}
    results = {
        "task": f"{configs[args.methods[0]].game} (minigrid 3.2.0; the 7x7x3 view flattened to 147 floats in [0, 1]); "
                "greedy mean return over the Trainer's evaluation layouts",
        "presets": {method: f"configs/train/{PRESETS[method]}" for method in args.methods},
        "learner_config": {method: config.learner_config for method, config in configs.items()},
        "steps_per_run": finished[0]["env_steps"],
        "summary": summary,
        "separated_at": separated(summary, "ppo_rnd", "ppo") if set(summary) == set(PRESETS) else [],
        "final_policy": {method: {mode: {key: spread(group, [r["final_policy"][mode][key] for r in group])
                                         for key in ("mean_return", "goal_rate")}
                                  for mode in ("greedy", "sampling")}
                         for method, group in runs.items()},
        "final_episodes": args.final_episodes,
        "jobs": args.jobs,
        "cpu_seconds_total": sum(r["cpu_seconds"] for r in finished),
        "wall_seconds_total": time.perf_counter() - start,
        "runs": runs,
    }
    command = "python " + " ".join(shlex.quote(a) for a in ["bench/minigrid_rnd.py", *sys.argv[1:]])
    path = write_results(args.name, command, list(args.seeds), results)
    if set(summary) == set(PRESETS):
        plot(summary, RESULTS / f"{args.name}.png")
    print(f"separated at: {results['separated_at']}")
    print(path)


if __name__ == "__main__":
    main()
