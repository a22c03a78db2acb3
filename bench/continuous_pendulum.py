"""SAC, TD3 and DDPG (marl.learners.sac / td3 / ddpg) on gym/Pendulum-v1: greedy return against env steps.

Each (algorithm, seed) trains for `--steps` environment steps on one environment copy with the
off-policy loop — collect one step with ``policy(explore=True)``, ``observe``, ``update`` — and
every `--eval-every` steps plays `--eval-episodes` fresh episodes with the greedy policy, then
scores the final greedy policy on `--final-episodes` more. Evaluation uses its own collectors, so
it never touches the training data or its random streams. Every run sees the same sequence of
evaluation start states (the evaluation collector's seed does not depend on the algorithm or the
training seed), so curves can be compared point by point; the start states differ from point to
point, because one fixed set of five can be unrepresentative (the five starts of one seed can all
hang the pendulum far from upright, where a policy that scores about −140 on 100 random starts
scores near −255).

Targets: SAC and TD3 at least −200, DDPG at least −250, within 20k env steps (a uniformly random
policy scores about −1200; a good swing-up about −150). Every seed's curve, its first step at or
above the target, its best and final evaluation and its wall time go to
``bench/results/continuous_pendulum.json``, with the final policy's mean over the final
episodes (the steadier number); the curves to ``continuous_pendulum.png``.

The recipe follows CleanRL's ddpg/td3/sac_continuous_action (learning rates 1e-3 for DDPG/TD3,
critic 1e-3 and actor 3e-4 for SAC, τ = 0.005, γ = 0.99, Gaussian noise 0.1) with a 100k replay
and 1000 uniform-random steps first. The networks default to 128×128 with minibatches of 128
(CleanRL: 256×256, 256) so that three 20k-step runs fit in about 15 minutes on two shared CPU
cores; `--hidden 256 256 --batch-size 256` runs CleanRL's sizes.

    python bench/continuous_pendulum.py [--algorithms sac td3 ddpg] [--seeds 0] [--steps 20000]
                                        [--eval-every 2000] [--eval-episodes 5] [--final-episodes 100]
                                        [--hidden 128 128] [--batch-size 128]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import games  # noqa: E402
from common import RESULTS, write_results  # noqa: E402
from marl.collector import VectorCollector  # noqa: E402
from marl.play import UniformRandomPolicy  # noqa: E402
from marl.learners.ddpg import DDPG, DDPGConfig  # noqa: E402
from marl.learners.sac import SAC, SACConfig  # noqa: E402
from marl.learners.td3 import TD3, TD3Config  # noqa: E402

GAME = "gym/Pendulum-v1"
AGENT = "agent_0"
TARGETS = {"sac": -200.0, "td3": -200.0, "ddpg": -250.0}
EVAL_SEED = 10_000  # evaluation episodes are seeded apart from the training ones
FINAL_EVAL_SEED = 20_000


def recipe(algorithm: str, hidden: tuple[int, ...], batch_size: int) -> Any:
    """The config benchmarked for `algorithm`."""
    common = dict(buffer_size=100_000, learning_starts=1_000, batch_size=batch_size, hidden_sizes=hidden,
                  gamma=0.99, tau=0.005)
    if algorithm == "sac":
        return SACConfig(**common, actor_learning_rate=3e-4, critic_learning_rate=1e-3, alpha_learning_rate=3e-4)
    if algorithm == "td3":
        return TD3Config(**common, actor_learning_rate=1e-3, critic_learning_rate=1e-3)
    if algorithm == "ddpg":
        return DDPGConfig(**common, actor_learning_rate=1e-3, critic_learning_rate=1e-3)
    raise ValueError(f"unknown algorithm {algorithm!r}")


def make_env() -> Any:
    """A fresh Pendulum-v1 as a one-agent ParallelEnv."""
    return games.make(GAME)


def evaluate(collector: VectorCollector, policy: Any, episodes: int) -> tuple[float, float]:
    """Mean and standard error of the return of `policy` over the next `episodes` fresh episodes of `collector`."""
    collector.collect_episodes(policy, episodes)
    returns = np.asarray(collector.episode_stats().returns[AGENT], dtype=np.float64)
    return float(returns.mean()), float(returns.std(ddof=1) / np.sqrt(len(returns))) if len(returns) > 1 else 0.0


def run(algorithm: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    """Train one (algorithm, seed) and return its curve and summary."""
    env = make_env()
    config = recipe(algorithm, tuple(args.hidden), args.batch_size)
    learner_class = {"sac": SAC, "td3": TD3, "ddpg": DDPG}[algorithm]
    learner = learner_class(config, env.observation_space(AGENT), env.action_space(AGENT), seed)
    collector = VectorCollector(make_env, 1, seed=seed)
    evaluation = VectorCollector(make_env, args.eval_episodes, seed=EVAL_SEED)
    steps, means, stderrs, last_metrics = [], [], [], {}
    start = time.perf_counter()
    for step in range(1, args.steps + 1):
        learner.observe(collector.collect(learner.policy(explore=True), 1)[AGENT])
        metrics = learner.update()
        if metrics:
            last_metrics = metrics
        if step % args.eval_every == 0 or step == args.steps:
            mean, stderr = evaluate(evaluation, learner.policy(explore=False), args.eval_episodes)
            steps.append(step)
            means.append(mean)
            stderrs.append(stderr)
            print(f"{algorithm} seed {seed} step {step:6d}: greedy return {mean:8.1f} ± {stderr:5.1f} "
                  f"({time.perf_counter() - start:6.1f} s)", flush=True)
    wall = time.perf_counter() - start
    final = VectorCollector(make_env, 10, seed=FINAL_EVAL_SEED)
    final_mean, final_stderr = evaluate(final, learner.policy(explore=False), args.final_episodes)
    print(f"{algorithm} seed {seed} final policy over {args.final_episodes} episodes: {final_mean:8.1f} ± {final_stderr:5.1f}",
          flush=True)
    for used in (collector, evaluation, final):
        used.close()
    target = TARGETS[algorithm]
    reached = next((s for s, m in zip(steps, means) if m >= target), None)
    return {
        "env_steps": steps,
        "eval_mean_return": means,
        "eval_stderr_return": stderrs,
        "final_return": means[-1],
        "best_return": max(means),
        "target": target,
        "first_step_at_target": reached,
        "reached_target": reached is not None,
        "final_policy_mean_return": final_mean,
        "final_policy_stderr_return": final_stderr,
        "final_policy_episodes": args.final_episodes,
        "final_policy_meets_target": final_mean >= target,
        "wall_seconds": round(wall, 1),
        "seconds_per_env_step": round(wall / args.steps, 5),
        "last_update_metrics": {k: round(float(v), 4) for k, v in last_metrics.items()},
        "config": dataclasses.asdict(config),
    }


def plot(results: dict[str, Any], path: Path) -> None:
    """Greedy return against env steps, one line per (algorithm, seed), targets dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"sac": "tab:blue", "td3": "tab:orange", "ddpg": "tab:green"}
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for algorithm, seeds in results["runs"].items():
        for seed, curve in seeds.items():
            ax.plot(curve["env_steps"], curve["eval_mean_return"], marker="o", color=colors.get(algorithm),
                    label=f"{algorithm} (seed {seed})", alpha=0.9)
        ax.axhline(TARGETS[algorithm], color=colors.get(algorithm), linestyle="--", linewidth=0.8)
    ax.axhline(results["random_policy_return"], color="grey", linestyle=":", label="uniform random")
    for algorithm, seeds in results["runs"].items():
        for curve in seeds.values():  # the final policy's score over many episodes, at the last step
            ax.errorbar([curve["env_steps"][-1]], [curve["final_policy_mean_return"]], yerr=[curve["final_policy_stderr_return"]],
                        marker="*", markersize=10, color=colors.get(algorithm), linestyle="none")
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"greedy return ({results['eval_episodes']} episodes)")
    ax.set_title(f"Pendulum-v1 (dashed: targets; stars: final policy over {results['final_episodes']} episodes)")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    """Run the benchmark and write its JSON and PNG."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algorithms", nargs="+", default=["sac", "td3", "ddpg"], choices=sorted(TARGETS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--eval-every", type=int, default=2_000)
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument("--final-episodes", type=int, default=100)
    parser.add_argument("--hidden", nargs="+", type=int, default=[128, 128])
    parser.add_argument("--batch-size", type=int, default=128)
    args = parser.parse_args()
    torch.set_num_threads(1)
    command = "python bench/continuous_pendulum.py " + " ".join(sys.argv[1:])
    random_policy = UniformRandomPolicy(make_env().action_space(AGENT))
    random_mean, _ = evaluate(VectorCollector(make_env, 10, seed=FINAL_EVAL_SEED), random_policy, args.final_episodes)
    results: dict[str, Any] = {
        "game": GAME,
        "num_env_steps": args.steps,
        "eval_every": args.eval_every,
        "eval_episodes": args.eval_episodes,
        "final_episodes": args.final_episodes,
        "torch_threads": 1,
        "random_policy_return": random_mean,
        "targets": {a: TARGETS[a] for a in args.algorithms},
        "runs": {},
    }
    for algorithm in args.algorithms:
        results["runs"][algorithm] = {}
        for seed in args.seeds:
            results["runs"][algorithm][str(seed)] = run(algorithm, seed, args)
    results["summary"] = {
        algorithm: {
            "final_returns": [seeds[str(s)]["final_return"] for s in args.seeds],
            "best_returns": [seeds[str(s)]["best_return"] for s in args.seeds],
            "seeds_reaching_target": sum(seeds[str(s)]["reached_target"] for s in args.seeds),
            "final_policy_mean_returns": [seeds[str(s)]["final_policy_mean_return"] for s in args.seeds],
            "wall_seconds": [seeds[str(s)]["wall_seconds"] for s in args.seeds],
        }
        for algorithm, seeds in results["runs"].items()
    }
    path = write_results("continuous_pendulum", command.strip(), list(args.seeds), results)
    plot(results, RESULTS / "continuous_pendulum.png")
    print(path)


if __name__ == "__main__":
    main()
