"""DQN with and without hindsight experience replay on bit flipping: greedy success rate against n (HER's Figure 1 task).

    python bench/her_bit_flipping.py [--n 5 10 15 20 40] [--methods her dqn] [--seeds 0] [--name her_bit_flipping]

For each n, method and seed: the preset ``dqn_her_bit_flipping`` (method ``her``) or
``dqn_bit_flipping`` (``dqn``) of configs/train, its learner built from the preset's config on
``goals/bit_flipping?n=N``, trained with the act → observe → update loop of ``marl train`` on 4 env
copies for the budget of that n (``BUDGETS``: more bits need more steps). Every ``--eval-every``
env steps the greedy policy plays 100 episodes from fixed seeds; the success rate is the share
that reached the goal (a failure pays exactly −n). The paper's Figure 1 (Andrychowicz et al.
2017, read off the figure): DQN + HER succeeds up to n = 50, DQN alone fails beyond about 13.

Writes bench/results/NAME.json after every run: per n, method and seed the success curve, the
final success rate and the wall time (one torch thread; other work on the cores inflates it).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import games  # noqa: E402
from common import write_results  # noqa: E402
from marl.collector import VectorCollector  # noqa: E402
from marl.learners.registry import build_learner  # noqa: E402

torch.set_num_threads(1)

ROOT = Path(__file__).resolve().parent.parent
PRESETS = {"her": "dqn_her_bit_flipping", "dqn": "dqn_bit_flipping"}
BUDGETS = {5: 20_000, 10: 30_000, 15: 60_000, 20: 100_000, 30: 200_000, 40: 300_000}
AGENT = "agent_0"


def success_rate(learner: Any, n: int, episodes: int = 100) -> float:
    """The greedy policy's share of `episodes` fixed episodes that reach the goal."""
    evaluation = VectorCollector(lambda: games.make(f"goals/bit_flipping?n={n}"), 10, seed=12345)
    evaluation.collect_episodes({AGENT: learner.policy(False)}, episodes)
    return float(np.mean(np.asarray(evaluation.episode_stats().returns[AGENT]) > -n))


def run(method: str, n: int, seed: int, budget: int, eval_every: int) -> dict[str, Any]:
    """Train `method` on n bits for `budget` env steps; its success curve."""
    train = yaml.safe_load((ROOT / "configs" / "train" / f"{PRESETS[method]}.yaml").read_text())["train"]
    game = f"goals/bit_flipping?n={n}"
    env = games.make(game)
    learner = build_learner(train["learner"], train["learner_config"], env.observation_space(AGENT),
                            env.action_space(AGENT), seed)
    copies = int(train["num_envs"])
    collector = VectorCollector(lambda: games.make(game), copies, seed=seed)
    curve, start = [], time.perf_counter()
    for step in range(copies, budget + 1, copies):
        learner.observe(collector.collect({AGENT: learner.policy(True)}, 1)[AGENT])
        learner.update()
        if step % eval_every < copies:
            curve.append({"env_steps": step, "success": success_rate(learner, n)})
    return {"curve": curve, "final_success": curve[-1]["success"], "best_success": max(p["success"] for p in curve),
            "wall_s": round(time.perf_counter() - start, 1), "budget": budget}


def main(argv: list[str] | None = None) -> int:
    """Every n, method and seed; the JSON after each run."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="+", default=[5, 10, 15, 20, 40])
    parser.add_argument("--methods", nargs="+", choices=sorted(PRESETS), default=["her", "dqn"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--eval-every", type=int, default=10_000)
    parser.add_argument("--name", default="her_bit_flipping")
    args = parser.parse_args(argv)
    command = "python bench/her_bit_flipping.py " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    runs: dict[str, Any] = {}
    for n in args.n:
        for method in args.methods:
            for seed in args.seeds:
                result = run(method, n, seed, BUDGETS.get(n, 10_000 * n), min(args.eval_every, BUDGETS.get(n, 10_000 * n)))
                runs[f"{n}/{method}/{seed}"] = {"n": n, "method": method, "seed": seed, **result}
                print(f"n={n} {method} seed {seed}: final success {result['final_success']:.2f}, best "
                      f"{result['best_success']:.2f} ({result['wall_s']} s)", flush=True)
                summary = {}
                for key, r in runs.items():
                    group = summary.setdefault(f"{r['n']}/{r['method']}", [])
                    group.append(r["final_success"])
                write_results(args.name, command.strip(), list(args.seeds), {
                    "presets": PRESETS, "budgets": BUDGETS, "runs": runs,
                    "final_success": {k: {"median": float(np.median(v)), "range": [min(v), max(v)], "seeds": len(v)}
                                      for k, v in summary.items()}})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
