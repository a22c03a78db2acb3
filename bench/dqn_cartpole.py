"""DQN (`marl.learners.dqn`) on gym/CartPole-v1: learning curves of the greedy policy, every seed.

Each seed trains for up to ``--num-env-steps`` env steps (default 100k) with the standard loop —
`VectorCollector.collect` one lockstep step with the ε-greedy snapshot, `observe`, `update` —
and every ``--eval-every`` env steps (default 5k) plays ``--eval-episodes`` (default 10) fresh
episodes with the greedy policy. Target: mean evaluation return ≥ 475 within 100k env steps.

The recipe (`RECIPE`, overridable with ``--config '{"field": value}'``) is double DQN with dueling
heads and 3-step returns (A13.151, A13.152, A13.155), Huber loss, and a Polyak-averaged target
network (τ = 0.005 after every gradient step, A13.148), one gradient step per two env steps.
CartPole's 500-step time limit is a truncation, so the learner bootstraps there.

Writes bench/results/dqn_cartpole.json (every seed's curve and wall time) and
bench/results/dqn_cartpole.png.

    python bench/dqn_cartpole.py [--seeds 0 1 2] [--num-env-steps 100000]
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import games  # noqa: E402
from common import RESULTS, write_results  # noqa: E402
from marl.collector import VectorCollector  # noqa: E402
from marl.learners.dqn import DQN, DQNConfig  # noqa: E402

torch.set_num_threads(1)

GAME = "gym/CartPole-v1"
AGENT = "agent_0"
TARGET = 475.0
RECIPE: dict[str, Any] = dict(
    hidden_sizes=(128, 128),
    learning_rate=5e-4,
    batch_size=64,
    buffer_size=100_000,
    learning_starts=1_000,
    train_frequency=2,
    gradient_steps=1,
    target_update_interval=1,  # with tau: Polyak averaging after every gradient step (A13.148)
    tau=0.005,
    epsilon_start=1.0,
    epsilon_end=0.02,
    epsilon_decay_steps=10_000,
    double=True,
    dueling=True,
    n_step=3,
)


def make_env() -> Any:
    """A fresh CartPole as a one-agent parallel game."""
    return games.make(GAME)


def evaluate(learner: DQN, episodes: int, seed: int) -> list[float]:
    """Returns of `episodes` fresh episodes (one per env copy) under the greedy policy."""
    collector = VectorCollector(make_env, episodes, seed=seed)
    collector.collect_episodes({AGENT: learner.policy(explore=False)}, episodes)
    returns = collector.episode_stats().returns[AGENT]
    collector.close()
    return [float(r) for r in returns]


def run_seed(config: DQNConfig, seed: int, num_env_steps: int, eval_every: int, eval_episodes: int, num_envs: int) -> dict[str, Any]:
    """Train one seed, evaluating on schedule; the curve, timings and summary figures."""
    from tqdm import tqdm

    env = make_env()
    learner = DQN(config, env.observation_space(AGENT), env.action_space(AGENT), seed)
    collector = VectorCollector(make_env, num_envs, seed=seed)
    curve: list[dict[str, Any]] = []
    next_eval = eval_every
    eval_seconds = 0.0
    start = time.perf_counter()
    with tqdm(total=num_env_steps, desc=f"seed {seed}", unit="step", file=sys.stderr, mininterval=5.0) as bar:
        while collector.num_env_steps < num_env_steps:
            before = collector.num_env_steps
            batch = collector.collect({AGENT: learner.policy(explore=True)}, 1)[AGENT]
            learner.observe(batch)
            learner.update()
            bar.update(collector.num_env_steps - before)
            if collector.num_env_steps >= next_eval:
                t0 = time.perf_counter()
                # Evaluation episodes get their own seeds, disjoint from training's.
                returns = evaluate(learner, eval_episodes, seed=10_000 * (seed + 1) + len(curve))
                eval_seconds += time.perf_counter() - t0
                curve.append({"env_steps": int(collector.num_env_steps), "mean_return": float(np.mean(returns)), "returns": returns})
                bar.set_postfix(eval=f"{np.mean(returns):.0f}")
                next_eval += eval_every
    wall = time.perf_counter() - start
    means = [point["mean_return"] for point in curve]
    reached = next((point["env_steps"] for point in curve if point["mean_return"] >= TARGET), None)
    return {
        "curve": curve,
        "final_mean_return": means[-1] if means else None,
        "best_mean_return": max(means) if means else None,
        "first_env_steps_at_target": reached,
        "gradient_steps": learner.num_gradient_steps,
        "wall_s": round(wall, 1),
        "eval_wall_s": round(eval_seconds, 1),
        "train_env_steps_per_s": round(collector.num_env_steps / max(wall - eval_seconds, 1e-9), 1),
    }


def plot(per_seed: dict[int, dict[str, Any]], path: Path) -> None:
    """Every seed's curve, their mean, and the target line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for seed, result in per_seed.items():
        steps = [p["env_steps"] for p in result["curve"]]
        ax.plot(steps, [p["mean_return"] for p in result["curve"]], marker="o", ms=3, lw=1, alpha=0.7, label=f"seed {seed}")
    lengths = {len(r["curve"]) for r in per_seed.values()}
    if len(per_seed) > 1 and len(lengths) == 1:
        first = next(iter(per_seed.values()))
        steps = [p["env_steps"] for p in first["curve"]]
        mean = np.mean([[p["mean_return"] for p in r["curve"]] for r in per_seed.values()], axis=0)
        ax.plot(steps, mean, color="black", lw=2, label="mean over seeds")
    ax.axhline(TARGET, color="grey", ls="--", lw=1, label=f"target {TARGET:.0f}")
    ax.set_xlabel("env steps")
    ax.set_ylabel("greedy eval return (10 episodes)")
    ax.set_title("DQN (double, dueling, 3-step, Polyak target) on CartPole-v1")
    ax.set_ylim(0, 520)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and write its JSON and PNG."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--num-env-steps", type=int, default=100_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--num-envs", type=int, default=1, help="env copies feeding the learner")
    parser.add_argument("--config", type=str, default="{}", help="JSON overrides of the recipe's DQNConfig fields")
    parser.add_argument("--name", type=str, default="dqn_cartpole", help="results file name (bench/results/NAME.json/.png)")
    args = parser.parse_args(argv)
    recipe = dict(RECIPE, **json.loads(args.config))
    config = DQNConfig(**recipe)
    per_seed: dict[int, dict[str, Any]] = {}
    start = time.perf_counter()
    for seed in args.seeds:
        per_seed[seed] = run_seed(config, seed, args.num_env_steps, args.eval_every, args.eval_episodes, args.num_envs)
        r = per_seed[seed]
        print(
            f"seed {seed}: final {r['final_mean_return']:.1f}, best {r['best_mean_return']:.1f}, "
            f"first at target {r['first_env_steps_at_target']}, {r['wall_s']} s",
            flush=True,
        )
    total = time.perf_counter() - start
    curves = [[p["mean_return"] for p in r["curve"]] for r in per_seed.values()]
    summary: dict[str, Any] = {"total_wall_s": round(total, 1), "target": TARGET}
    if len({len(c) for c in curves}) == 1 and curves[0]:
        mean_curve = np.mean(curves, axis=0)
        steps = [p["env_steps"] for p in next(iter(per_seed.values()))["curve"]]
        summary["mean_curve"] = [{"env_steps": s, "mean_return": float(m)} for s, m in zip(steps, mean_curve)]
        summary["best_mean_over_seeds"] = float(mean_curve.max())
        summary["final_mean_over_seeds"] = float(mean_curve[-1])
        summary["first_env_steps_mean_at_target"] = next((s for s, m in zip(steps, mean_curve) if m >= TARGET), None)
        summary["target_met"] = summary["first_env_steps_mean_at_target"] is not None
    results = {
        "game": GAME,
        "config": asdict(config),
        "num_env_steps": args.num_env_steps,
        "eval_every": args.eval_every,
        "eval_episodes": args.eval_episodes,
        "num_envs": args.num_envs,
        "torch_threads": torch.get_num_threads(),
        "per_seed": {str(seed): r for seed, r in per_seed.items()},
        "summary": summary,
    }
    command = "python bench/dqn_cartpole.py " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    path = write_results(args.name, command.strip(), list(args.seeds), results)
    plot(per_seed, RESULTS / f"{args.name}.png")
    print(f"wrote {path} and {RESULTS / (args.name + '.png')} ({total:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
