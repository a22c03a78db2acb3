"""Learners on mpe/simple_spread (IPPO by default; MAPPO, QMIX with ``--preset``): learning curves and final policies.

Train (one run per seed, `marl train` of ``configs/train/ippo_simple_spread.yaml`` or ``--preset``), or
record runs already made with that preset (``--runs DIR ...``: their ``metrics.jsonl`` and last checkpoint).
Either way every run's evaluation curve (greedy mean per-agent return, the preset's 100 episodes
every 200k env steps) is kept, and its final checkpoint is evaluated once more on
``--final-episodes`` fresh greedy episodes (seeds 10**6 + k, none of them seen in training), the
figure compared with the target: ≥ −12 within 2M env steps for IPPO, ≥ −11 for MAPPO and QMIX.
The JSON's ``reference_points`` (random −28.2, scripted assignment −7.7) are quoted constants,
not measured here (docs/benchmarks.md, "The simple_spread reference points"); the measured random
return is `bench/ctde_mpe.py`'s ``random_anchor``. Results go to ``bench/results/<name>.json``,
``<name>`` the preset's stem.

    python bench/ippo_simple_spread.py --seeds 0 1            # trains, then records
    python bench/ippo_simple_spread.py --runs runs/a runs/b    # records finished runs
    python bench/ippo_simple_spread.py --preset configs/train/mappo_simple_spread.yaml --runs runs/m
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import RESULTS, pyplot, write_results  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PRESET = ROOT / "configs" / "train" / "ippo_simple_spread.yaml"
TARGETS = {"ippo_simple_spread": -12.0, "mappo_simple_spread": -11.0, "qmix_simple_spread": -11.0}
TARGET = -12.0  # set from the preset in main()


def train(seed: int, out: Path) -> Path:
    """One `marl train` run of the preset (`PRESET`) with `seed` into `out`."""
    from marl.config import train_config_from_dict
    from marl.schema import apply_overrides, load_yaml, parse_overrides
    from marl.train import Trainer

    config = train_config_from_dict(apply_overrides(load_yaml(PRESET), parse_overrides([f"seed={seed}"])))
    Trainer.create(config, out).run(progress=False)
    return out


def final_evaluation(run: Path, episodes: int) -> dict:
    """Greedy mean per-agent return of the run's last checkpoint over `episodes` fresh episodes."""
    import games
    from marl.train import load_policies

    trained = load_policies(run)
    policies = trained.policies
    env = games.make(trained.game_id, **trained.game_options)
    rng = np.random.default_rng(0)
    returns = []
    for k in range(episodes):
        obs, _ = env.reset(seed=10**6 + k)
        total = 0.0
        while env.agents:
            actions = {a: int(policies[a].act(np.asarray(obs[a])[None], rng=rng)[0]) for a in env.agents}
            obs, rewards, *_ = env.step(actions)
            total += float(np.mean(list(rewards.values())))
        returns.append(total)
    returns = np.asarray(returns)
    return {"episodes": episodes, "env_steps": trained.env_steps, "mean_return": float(returns.mean()),
            "standard_error": float(returns.std(ddof=1) / np.sqrt(episodes))}


def record(run: Path, episodes: int) -> dict:
    """Curve, config and final evaluation of one run directory."""
    import yaml

    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    curve = [{"env_steps": r["env_steps"], "eval_mean_return": r["eval/mean_return"], "wall_time": r["wall_time"]}
             for r in rows if "eval/mean_return" in r]
    config = yaml.safe_load((run / "config.yaml").read_text())
    final = final_evaluation(run, episodes)
    first = next((p["env_steps"] for p in curve if p["eval_mean_return"] >= TARGET), None)
    from marl.ctde.mappo import MAPPOConfig
    from marl.ctde.qmix import QMIXConfig
    from marl.learners.ppo import PPOConfig

    section = config["train"]
    algorithm = section.get("trainer") or section.get("learner")
    learner_config = section.get("trainer_config") or section.get("learner_config") or {}
    default = {"ppo": PPOConfig, "mappo": MAPPOConfig, "qmix": QMIXConfig}[algorithm]().gamma
    return {"run": str(run), "seed": section["seed"], "algorithm": algorithm, "learner_config": learner_config,
            "gamma": learner_config.get("gamma", default),
            "curve": curve, "first_eval_at_target": first, "final": final,
            "target_reached_by_final_policy": final["mean_return"] >= TARGET}


def plot(runs: list[dict], path: Path) -> None:
    """Evaluation curves, one line per seed, with the target and the reference points."""
    plt = pyplot()
    figure, axis = plt.subplots(figsize=(6.4, 4.0))
    for run in runs:
        axis.plot([p["env_steps"] for p in run["curve"]], [p["eval_mean_return"] for p in run["curve"]], marker="o",
                  label=f"seed {run['seed']}, γ {run['gamma']} (final {run['final']['mean_return']:.2f})")
    axis.axhline(TARGET, color="grey", linestyle="--", label=f"target {TARGET:g}")
    axis.axhline(-7.7, color="green", linestyle=":", label="scripted assignment −7.7 (quoted)")
    axis.set_xlabel("env steps")
    axis.set_ylabel("greedy mean return per agent")
    axis.set_title(f"{PRESET.stem} (mpe/simple_spread)")
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=100)


def main() -> None:
    """Train or record, then write bench/results/<preset stem>.json and .png."""
    global PRESET, TARGET
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+")
    parser.add_argument("--runs", nargs="+", type=Path)
    parser.add_argument("--out-root", type=Path, default=ROOT / "runs" / "bench" / "ippo_simple_spread")
    parser.add_argument("--final-episodes", type=int, default=1000)
    parser.add_argument("--note", default="")
    parser.add_argument("--preset", type=Path, default=PRESET)
    args = parser.parse_args()
    PRESET = args.preset.resolve()
    TARGET = TARGETS.get(PRESET.stem, TARGET)
    if not args.seeds and not args.runs:
        parser.error("give --seeds to train or --runs to record")
    torch.set_num_threads(1)
    runs = list(args.runs or [])
    for seed in args.seeds or []:
        runs.append(train(seed, args.out_root / f"seed{seed}"))
    recorded = [record(run, args.final_episodes) for run in runs]
    for r in recorded:
        print(json.dumps({k: v for k, v in r.items() if k != "curve"}), flush=True)
    command = "python " + " ".join(["bench/ippo_simple_spread.py", *sys.argv[1:]])
    path = write_results(PRESET.stem, command, [r["seed"] for r in recorded],
                         {"preset": str(PRESET.relative_to(ROOT)), "target": TARGET,
                          "reference_points": {"random": -28.2, "scripted_assignment": -7.7},
                          "note": args.note, "runs": recorded})
    plot(recorded, RESULTS / f"{PRESET.stem}.png")
    print(path)


if __name__ == "__main__":
    main()
