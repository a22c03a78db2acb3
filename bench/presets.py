"""Presets side by side through `marl train`: evaluation curves, env steps to a target return, final returns.

Each preset of configs/train (``--presets``) trains on every seed (``train.seed``), as
``marl train`` runs it; its greedy evaluation curve (the trainer's ``eval/mean_return`` every
``eval_every`` env steps) is read from the run's metrics.jsonl. Per run: the curve, the first
evaluated env step whose return reaches ``--target`` (None if none did), the final and the best
evaluation, and the wall time; per preset: medians and full ranges over the seeds.

The runs recorded in docs/benchmarks.md:

    python bench/presets.py --name masked_cartpole --target 475 \
        --presets r2d2_masked_cartpole dqn_masked_cartpole
    python bench/presets.py --name policy_search_cartpole --target 475 \
        --presets cem_cartpole openai_es_cartpole snes_cartpole evolution_strategy_cartpole \
                  genetic_algorithm_cartpole simulated_annealing_cartpole metropolis_hastings_cartpole \
                  random_search_cartpole ppo_cartpole trpo_cartpole
    python bench/presets.py --name her_point_reach --target -20 --presets td3_her_point_reach td3_point_reach
    python bench/presets.py --name hierarchy_four_rooms --target 1 --presets hdqn_four_rooms dqn_four_rooms ppo_four_rooms
    python bench/presets.py --name hierarchy_four_rooms_hiro --target 1 --presets hiro_four_rooms

(masked-velocity CartPole observes the cart position and the pole angle only, so a policy must
infer both velocities from the history: R2D2 against a feed-forward DQN with the same budget).
The JSON is rewritten after every run, so an interrupted benchmark keeps the runs it finished.

    python bench/presets.py --presets P [P ...] --name NAME [--target R] [--seeds 0 1 2] [--num-env-steps N]
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import write_results  # noqa: E402
from marl.config import load_train_config  # noqa: E402
from marl.train import train  # noqa: E402

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parent.parent


def run(preset: str, seed: int, num_env_steps: int | None, target: float) -> dict[str, Any]:
    """Train `preset` on `seed`; its evaluation curve, final and best evaluation and wall time."""
    overrides = [f"train.seed={seed}"] + ([f"train.num_env_steps={num_env_steps}"] if num_env_steps else [])
    config = load_train_config(ROOT / "configs" / "train" / f"{preset}.yaml", overrides)
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        train(config, out, progress=False)
        wall = time.perf_counter() - start
        rows = [json.loads(line) for line in (Path(out) / "metrics.jsonl").read_text(encoding="utf-8").splitlines()]
    curve = [{"env_steps": int(r["env_steps"]), "mean_return": float(r["eval/mean_return"]),
              **({"mean_length": float(r["eval/mean_length"])} if "eval/mean_length" in r else {})}
             for r in rows if "eval/mean_return" in r]
    means = [p["mean_return"] for p in curve]
    reached = [p["env_steps"] for p in curve if p["mean_return"] >= target]
    return {"curve": curve, "final_mean_return": means[-1] if means else None,
            "best_mean_return": max(means) if means else None, "wall_s": round(wall, 1),
            "env_steps_to_target": reached[0] if reached else None,
            "reached_target": bool(means and means[-1] >= target)}


def main(argv: list[str] | None = None) -> int:
    """Every preset on every seed; the JSON after each run."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", required=True)
    parser.add_argument("--target", type=float, default=475.0, help="the return a run must reach (default 475)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--num-env-steps", type=int, default=None, help="override the presets' num_env_steps")
    parser.add_argument("--name", required=True)
    args = parser.parse_args(argv)
    command = "python bench/presets.py " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    per_preset: dict[str, dict[str, Any]] = {p: {} for p in args.presets}
    for seed in args.seeds:
        for preset in args.presets:
            result = run(preset, seed, args.num_env_steps, args.target)
            per_preset[preset][str(seed)] = result
            print(f"{preset} seed {seed}: final {result['final_mean_return']}, best {result['best_mean_return']}, "
                  f"target at {result['env_steps_to_target']}, {result['wall_s']} s", flush=True)
            summary = {}
            for name, runs in per_preset.items():
                finals = [r["final_mean_return"] for r in runs.values() if r["final_mean_return"] is not None]
                if finals:
                    to_target = [r["env_steps_to_target"] for r in runs.values() if r["env_steps_to_target"] is not None]
                    summary[name] = {"final_median": float(np.median(finals)), "final_range": [min(finals), max(finals)],
                                     "seeds_at_target": sum(r["reached_target"] for r in runs.values()),
                                     "env_steps_to_target": [r["env_steps_to_target"] for r in runs.values()],
                                     "env_steps_to_target_median_of_reached": float(np.median(to_target)) if to_target else None,
                                     "seeds_run": len(runs)}
            write_results(args.name, command.strip(), list(args.seeds),
                          {"target": args.target, "num_env_steps": args.num_env_steps, "per_preset": per_preset,
                           "summary": summary})
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
