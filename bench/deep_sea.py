"""DQN with and without intrinsic rewards on bsuite's Deep Sea: the first episode that reaches the treasure.

`games.bsuite_env.DeepSeaParallelEnv` (bsuite's ``DeepSea``, deterministic, ``mapping_seed=42``
as in bsuite's sweep) at each ``--sizes`` N. Every method is the same DQN (`marl.learners.dqn`:
double DQN, a 64-64 ReLU MLP, Adam 1e-3, a gradient step of 64 transitions per env step from
env step 100, target copy every 100 gradient steps, γ = 0.99, ε fixed at 0.1), alone or wrapped
by `marl.exploration.intrinsic` (``learner: intrinsic``) with a count bonus β/√N(s') (β = 1) or
RND (β = 10; its other options the defaults). One env copy; a run stops at the first episode
whose return exceeds 0.5 (the treasure pays +1, the moves cost 0.01 in all) or after
``--episodes`` episodes. Reported per method and size: every seed's first treasure episode
(null: not within the budget), the env steps and wall seconds it took, and the largest size at
which every seed found the treasure. Dithering alone: once the greedy path points left, ε-greedy
goes right N times in a row with probability (ε/2)^N = 0.05^N per episode.

    python bench/deep_sea.py
    python bench/deep_sea.py --sizes 6 --episodes 200 --seeds 0 --name deep_sea_smoke
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import write_results  # noqa: E402
from games.bsuite_env import AGENT, DeepSeaParallelEnv  # noqa: E402
from marl.collector import VectorCollector  # noqa: E402
from marl.learners.registry import build_learner  # noqa: E402

DQN = {"hidden_sizes": [64, 64], "learning_rate": 1e-3, "learning_starts": 100, "train_frequency": 1, "batch_size": 64,
       "buffer_size": 100_000, "epsilon_start": 0.1, "epsilon_end": 0.1, "epsilon_decay_steps": 0,
       "target_update_interval": 100, "gamma": 0.99, "double": True}

METHODS: dict[str, tuple[str, dict[str, Any]]] = {
    "dqn": ("dqn", DQN),
    "dqn_count": ("intrinsic", {"inner": "dqn", "inner_config": DQN, "kind": "count", "coef": 1.0}),
    "dqn_rnd": ("intrinsic", {"inner": "dqn", "inner_config": DQN, "kind": "rnd", "coef": 10.0}),
    "dqn_simhash": ("intrinsic", {"inner": "dqn", "inner_config": DQN, "kind": "simhash", "coef": 1.0}),
    "dqn_icm": ("intrinsic", {"inner": "dqn", "inner_config": DQN, "kind": "icm", "coef": 1.0}),
}


def first_treasure(method: str, size: int, seed: int, episodes: int) -> dict[str, Any]:
    """Train one learner on Deep Sea `size` until the treasure is reached or `episodes` episodes have ended."""
    name, config = METHODS[method]
    env = DeepSeaParallelEnv(size=size)
    learner = build_learner(name, config, env.observation_space(AGENT), env.action_space(AGENT), seed)
    collector = VectorCollector(lambda: DeepSeaParallelEnv(size=size), 1, seed)
    start, finished, found = time.perf_counter(), 0, None
    while found is None and finished < episodes:
        data = collector.collect({AGENT: learner.policy(True)}, 1)[AGENT]
        learner.observe(data)
        learner.update()
        for value in collector.episode_stats().returns[AGENT]:
            finished += 1
            if value > 0.5 and found is None:
                found = finished
    collector.close()
    return {"first_treasure_episode": found, "episodes": finished, "env_steps": int(collector.num_env_steps),
            "wall_seconds": time.perf_counter() - start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 14])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--methods", nargs="+", default=["dqn", "dqn_count", "dqn_rnd"], choices=list(METHODS))
    parser.add_argument("--name", default="deep_sea")
    args = parser.parse_args()
    torch.set_num_threads(1)
    results: dict[str, Any] = {"game": "bsuite deep_sea (deterministic, mapping_seed=42)", "episode_budget": args.episodes,
                               "dqn_config": DQN, "methods": {}}
    for method in args.methods:
        entry: dict[str, Any] = {"config": METHODS[method][1] if METHODS[method][0] == "intrinsic" else {}, "sizes": {}}
        largest = None
        for size in args.sizes:
            runs = {str(seed): first_treasure(method, size, seed, args.episodes) for seed in args.seeds}
            solved = sum(run["first_treasure_episode"] is not None for run in runs.values())
            entry["sizes"][str(size)] = {"seeds_solved": solved, "per_seed": runs}
            if solved == len(args.seeds):
                largest = size if largest is None else max(largest, size)
            firsts = [run["first_treasure_episode"] for run in runs.values()]
            print(f"{method} size {size}: {solved}/{len(args.seeds)} seeds reach the treasure; first episodes {firsts}; "
                  f"{sum(run['wall_seconds'] for run in runs.values()):.0f} s", flush=True)
        entry["largest_size_solved_by_every_seed"] = largest
        results["methods"][method] = entry
    command = "python " + " ".join(shlex.quote(a) for a in ["bench/deep_sea.py", *sys.argv[1:]])
    print(write_results(args.name, command, list(args.seeds), results))


if __name__ == "__main__":
    main()
