"""DIAL and RIAL (`marl.ctde.dial`, A13.264) on the switch riddle beside the paper's numbers.

Anchors (Foerster et al. 2016): rewards normalised by the oracle value (n = 3:
0.7407, n = 4: 0.7806); the best policy without communication reaches 0.711 (n = 3) and 0.732
(n = 4); DIAL reaches the optimum (1.0) for n = 3 within 5k training steps and is near-optimal
for n = 4 within tens of thousands; RIAL lies between.

Subcommands (each training run goes through `marl.train.train` with the preset, so the numbers
are those of ``marl train configs/train/<preset>.yaml --set seed=S``):

    python bench/dial_switch.py speed [--steps 300]          # ms per training step, one core
    python bench/dial_switch.py train --which dial3 --seed 0 [--train-steps N]
    python bench/dial_switch.py report --which dial3         # merge seeds: JSON + PNG curve

``train`` writes bench/results/dial_<which>_seed<S>.json (the curve of test-time normalised
return, exact over all 729 schedules for n = 3, and the learned protocol in words); ``report``
merges every seed into bench/results/dial_<which>.json and .png. One training step = one batch of
32 episodes = 32 * T env steps (T = 4n - 6).
"""

from __future__ import annotations

import argparse
import json
import shlex
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import RESULTS, write_results  # noqa: E402

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parent.parent
PRESETS = {"dial3": "dial_switch3", "dial4": "dial_switch4", "rial3": "rial_switch3"}
NO_COMMUNICATION = {3: 0.711, 4: 0.732}  # best no-communication policy, normalised (the paper)
TARGETS = {"dial3": (0.95, 5_000), "dial4": (0.90, 50_000), "rial3": (0.711, 5_000)}


def _command() -> str:
    return "python " + " ".join(shlex.quote(a) for a in ["bench/dial_switch.py", *sys.argv[1:]])


def _trainer(name: str, n: int, config: dict[str, Any] | None = None, seed: int = 0) -> Any:
    from marl.ctde.registry import build_trainer
    from marl.envs import game_handle

    return build_trainer(name, config or {}, game_handle("switch_riddle", {"n": n}), seed)


def speed(args: argparse.Namespace) -> None:
    """Median wall time of one training step (32 episodes), one thread, for DIAL n=3 (the target), RIAL n=3 and DIAL n=4."""
    results: dict[str, Any] = {"threads": torch.get_num_threads(), "target_ms_dial_n3": 60.0}
    for label, name, n in (("dial_n3", "dial", 3), ("rial_n3", "rial", 3), ("dial_n4", "dial", 4)):
        trainer = _trainer(name, n)
        for _ in range(args.warmup):
            trainer.train_step(10**9)
        times = []
        for _ in range(args.steps):
            start = time.perf_counter()
            trainer.train_step(10**9)
            times.append(time.perf_counter() - start)
        ms = [1000 * t for t in times]
        results[label] = {"median_ms": statistics.median(ms), "p10_ms": float(np.percentile(ms, 10)),
                          "p90_ms": float(np.percentile(ms, 90)), "steps": args.steps, "warmup": args.warmup}
        print(f"{label}: median {results[label]['median_ms']:.1f} ms / training step over {args.steps} steps", flush=True)
    path = write_results("dial_speed", _command(), [0], results)
    print(f"wrote {path}")


def train(args: argparse.Namespace) -> None:
    """One seed of a preset through `marl.train.train`; the eval curve and the protocol go to dial_<which>_seed<S>.json."""
    from marl.checkpoint import load_checkpoint
    from marl.config import load_train_config
    from marl.train import CHECKPOINT_FILE, METRICS_FILE, Trainer
    from marl.train import train as run_training

    preset = ROOT / "configs" / "train" / f"{PRESETS[args.which]}.yaml"
    overrides = [f"seed={args.seed}"]
    config = load_train_config(preset, overrides)
    n = int(config.game.split("n=")[1]) if "n=" in config.game else int(config.game_options["n"])
    per_step = 32 * (4 * n - 6)
    steps = args.train_steps if args.train_steps else config.num_env_steps // per_step
    overrides.append(f"num_env_steps={steps * per_step}")
    config = load_train_config(preset, overrides)
    out = Path(args.out or f"/tmp/dial_bench/{args.which}_seed{args.seed}")
    start = time.perf_counter()
    summary = run_training(config, out, progress=False)
    wall = time.perf_counter() - start
    rows = [json.loads(line) for line in (out / METRICS_FILE).read_text().splitlines()]
    key = "eval/exact_normalized_return" if n == 3 else "eval/normalized_return"
    curve = [{"train_steps": r["env_steps"] // per_step, "normalized": r[key],
              "sampled_normalized": r["eval/normalized_return"]} for r in rows if key in r]
    trainer = Trainer(config, out)  # builds the learners only
    trainer.learners.load_state_dict(load_checkpoint(out / CHECKPOINT_FILE)[0]["learners"])
    protocol = trainer.learners.describe_protocol()
    final = trainer.learners.evaluate(10_000, 12345)
    threshold, budget = TARGETS[args.which]
    reached = next((p["train_steps"] for p in curve if p["normalized"] >= threshold), None)
    above_no_comm = next((p["train_steps"] for p in curve if p["normalized"] > NO_COMMUNICATION[n]), None)
    result = {
        "preset": f"configs/train/{PRESETS[args.which]}.yaml", "n": n, "seed": args.seed, "train_steps": steps,
        "env_steps": summary["env_steps"], "wall_s": wall, "curve_metric": key, "curve": curve,
        "final_normalized": curve[-1]["normalized"] if curve else None,
        "final_10k_sampled_normalized": final["eval/normalized_return"],
        "final_exact_normalized": final.get("eval/exact_normalized_return"),
        "target": {"normalized": threshold, "within_train_steps": budget, "first_reached_at": reached},
        "first_above_no_communication_at": above_no_comm, "protocol": protocol,
        "run_command": f"marl train {shlex.quote(str(preset.relative_to(ROOT)))} --set seed={args.seed} --set num_env_steps={steps * per_step}",
    }
    path = write_results(f"dial_{args.which}_seed{args.seed}", _command(), [args.seed], result)
    print(protocol)
    print(f"{args.which} seed {args.seed}: final {result['final_normalized']}, >= {threshold} first at step {reached}; wrote {path}")


def report(args: argparse.Namespace) -> None:
    """Every seed of one preset in one JSON, and the curves with the paper's anchors in one PNG."""
    per_seed = sorted(RESULTS.glob(f"dial_{args.which}_seed*.json"))
    if not per_seed:
        raise SystemExit(f"no bench/results/dial_{args.which}_seed*.json yet; run `train` first")
    documents = [json.loads(p.read_text()) for p in per_seed]
    runs = [d["results"] for d in documents]
    n = runs[0]["n"]
    results = {
        "anchors": {"optimal": 1.0, "no_communication": NO_COMMUNICATION[n], "paper": "DIAL optimal within 5k steps (n=3), near-optimal within tens of thousands (n=4)"},
        "target": {k: runs[0]["target"][k] for k in ("normalized", "within_train_steps")},
        "runs": runs,
        "per_seed_commands": [d["command"] for d in documents],
    }
    path = write_results(f"dial_{args.which}", _command(), [r["seed"] for r in runs], results)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for run in runs:
        xs = [p["train_steps"] for p in run["curve"]]
        ax.plot(xs, [p["normalized"] for p in run["curve"]], label=f"seed {run['seed']}")
    ax.axhline(1.0, color="k", lw=0.8, ls=":", label="oracle")
    ax.axhline(NO_COMMUNICATION[n], color="r", lw=0.8, ls="--", label=f"no communication ({NO_COMMUNICATION[n]})")
    ax.set_xlabel("training steps (batches of 32 episodes)")
    ax.set_ylabel("normalised test reward" + (" (exact)" if n == 3 else " (1000 episodes)"))
    ax.set_title(f"{args.which[:4].upper()} on the {n}-prisoner switch riddle")
    ax.set_ylim(-0.2, 1.05)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(RESULTS / f"dial_{args.which}.png", dpi=100)
    print(f"wrote {path} and {RESULTS / f'dial_{args.which}.png'}")


def main() -> None:
    """Parse the subcommand and run it."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("speed")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--warmup", type=int, default=20)
    p.set_defaults(run=speed)
    p = sub.add_parser("train")
    p.add_argument("--which", choices=sorted(PRESETS), required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--train-steps", type=int, default=0, help="training steps (default: the preset's)")
    p.add_argument("--out", default=None)
    p.set_defaults(run=train)
    p = sub.add_parser("report")
    p.add_argument("--which", choices=sorted(PRESETS), required=True)
    p.set_defaults(run=report)
    args = parser.parse_args()
    args.run(args)


if __name__ == "__main__":
    main()
