"""PPO (marl.learners.ppo) on gym/CartPole-v1: greedy evaluation return against env steps, several seeds.

Each seed trains for up to `--steps` environment steps with 8 environment copies driven by
`marl.collector.VectorCollector`, and every `--eval-every` steps plays `--eval-episodes` fresh
episodes with the greedy policy (its own collector, so evaluation never touches the training
data or its random streams). The target is a greedy mean return of at least 475 (of 500)
within 100k steps. Every seed's curve, its first step at or above the target, its best and its
final evaluation go to ``bench/results/ppo_cartpole.json``; the curves to ``ppo_cartpole.png``.

    python bench/ppo_cartpole.py [--seeds 0 1 2] [--steps 100000] [--eval-every 5000] [--eval-episodes 10]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import games  # noqa: E402
from common import RESULTS, write_results  # noqa: E402
from marl.collector import VectorCollector  # noqa: E402
from marl.learners.ppo import PPO, PPOConfig  # noqa: E402

GAME = "gym/CartPole-v1"
TARGET = 475.0
NUM_ENVS = 8
STEPS_PER_COLLECT = 64  # 8 copies × 64 steps = one 512-transition rollout per collect


def recipe(total_steps: int) -> PPOConfig:
    """The PPO settings benchmarked (the test suite's CartPole recipe, annealed over the whole run)."""
    return PPOConfig(
        rollout_steps=NUM_ENVS * STEPS_PER_COLLECT,
        minibatch_size=128,
        num_epochs=10,
        learning_rate=2e-3,
        lr_anneal_steps=total_steps,
        gamma=0.99,
        gae_lambda=0.95,
    )


def greedy_return(learner: PPO, episodes: int, seed: int) -> float:
    """Mean return of `episodes` fresh episodes played by the greedy policy."""
    collector = VectorCollector(lambda: games.make(GAME), min(episodes, 10), seed=seed)
    collector.collect_episodes(learner.policy(explore=False), episodes)
    return float(np.mean(collector.episode_stats().returns["agent_0"]))


def run_seed(seed: int, total_steps: int, eval_every: int, eval_episodes: int) -> dict:
    """Train one seed; returns its curve and summary figures."""
    env = games.make(GAME)
    learner = PPO(recipe(total_steps), env.observation_space("agent_0"), env.action_space("agent_0"), seed)
    collector = VectorCollector(lambda: games.make(GAME), NUM_ENVS, seed=seed)
    steps, returns = [], []
    next_eval = eval_every
    start = time.perf_counter()
    while collector.num_env_steps + NUM_ENVS * STEPS_PER_COLLECT <= total_steps:
        learner.observe(collector.collect(learner.policy(explore=True), STEPS_PER_COLLECT)["agent_0"])
        learner.update()
        if collector.num_env_steps >= next_eval:
            next_eval += eval_every
            steps.append(collector.num_env_steps)
            # Evaluation seeds differ from the training seeds and between evaluations.
            returns.append(greedy_return(learner, eval_episodes, seed=10_000 * (seed + 1) + len(steps)))
            print(f"seed {seed}  {steps[-1]:>7} steps  greedy return {returns[-1]:6.1f}", flush=True)
    reached = next((s for s, r in zip(steps, returns) if r >= TARGET), None)
    return {
        "steps": steps,
        "greedy_return": returns,
        "first_step_at_target": reached,
        "best_return": max(returns) if returns else None,
        "final_return": returns[-1] if returns else None,
        "env_steps": collector.num_env_steps,
        "updates": learner.num_updates,
        "wall_seconds": round(time.perf_counter() - start, 1),
    }


def plot(per_seed: dict[int, dict], path: Path) -> None:
    """Every seed's greedy-return curve, with the target line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for seed, result in per_seed.items():
        ax.plot(result["steps"], result["greedy_return"], marker="o", markersize=3, label=f"seed {seed}")
    ax.axhline(TARGET, color="grey", linestyle="--", linewidth=1, label=f"target {TARGET:g}")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("greedy mean return (10 episodes)")
    ax.set_title("marl PPO on gym/CartPole-v1")
    ax.set_ylim(0, 520)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    """Run the benchmark and write its JSON and PNG."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(1)
    start = time.perf_counter()
    per_seed = {seed: run_seed(seed, args.steps, args.eval_every, args.eval_episodes) for seed in args.seeds}
    reached = [r["first_step_at_target"] for r in per_seed.values()]
    results = {
        "game": GAME,
        "target_return": TARGET,
        "config": dataclasses.asdict(recipe(args.steps)),
        "num_envs": NUM_ENVS,
        "eval_every": args.eval_every,
        "eval_episodes": args.eval_episodes,
        "torch_threads": 1,
        "per_seed": {str(seed): result for seed, result in per_seed.items()},
        "seeds_reaching_target": sum(r is not None for r in reached),
        "total_wall_seconds": round(time.perf_counter() - start, 1),
    }
    command = "python bench/ppo_cartpole.py " + " ".join(sys.argv[1:])
    path = write_results("ppo_cartpole", command.strip(), list(args.seeds), results)
    plot(per_seed, RESULTS / "ppo_cartpole.png")
    print(f"wrote {path} and {RESULTS / 'ppo_cartpole.png'}")
    for seed, result in per_seed.items():
        print(f"seed {seed}: first >= {TARGET:g} at {result['first_step_at_target']}, best {result['best_return']}, "
              f"final {result['final_return']}, {result['wall_seconds']} s")


if __name__ == "__main__":
    main()
