"""UCRL2 and R-max against ε-greedy Q-learning on RiverSwim (6 cells): regret over 100,000 steps, 10 seeds.

`games.mdp.river_swim` (registered as ``markov/riverswim``), the optimal average reward ρ* from
relative value iteration on the model (`optimal_average_reward`). Each learner
(`marl.exploration.optimism`) plays one continuing stream of ``--steps`` steps per seed from the
leftmost cell; its regret is T ρ* − Σ_t r(s_t, a_t). Reported per learner: the regret at 100
checkpoints (median and full range over seeds, every seed's final value), the number of seeds
that ever reach the rightmost cell and the first step they do, the share of steps spent there
(the optimal policy's stationary share is given beside them), wall seconds.

Learners: UCRL2 with δ = 0.05 (Jaksch et al. 2010's confidence widths, unchanged); R-max with
m = 20 visits to know a pair and planning discount 0.95; Q-learning with ε = 0.1, α = 0.1,
γ = 0.95, Q_0 = 0.

    python bench/riverswim.py
    python bench/riverswim.py --steps 5000 --seeds 0 1 --name riverswim_smoke
"""

from __future__ import annotations

import argparse
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import RESULTS, pyplot, save_figure, write_results  # noqa: E402
from games.mdp import river_swim  # noqa: E402
from marl.exploration.optimism import UCRL2, EpsilonGreedyQ, RMax, optimal_average_reward, run_mdp  # noqa: E402

LEARNERS = {
    "ucrl2": lambda S, A: UCRL2(S, A, delta=0.05),
    "rmax_m20": lambda S, A: RMax(S, A, m=20, gamma=0.95),
    "epsilon_greedy_q": lambda S, A: EpsilonGreedyQ(S, A, epsilon=0.1, alpha=0.1, gamma=0.95),
}


def stationary_share_of_last_cell(game, policy: np.ndarray) -> float:
    """The share of steps the policy's chain spends in the last cell in the long run."""
    chain = game.transitions[np.arange(game.num_states), policy, :]
    values, vectors = np.linalg.eig(chain.T)
    stationary = np.real(vectors[:, np.argmin(np.abs(values - 1))])
    return float(stationary[-1] / stationary.sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    parser.add_argument("--states", type=int, default=6)
    parser.add_argument("--name", default="riverswim")
    args = parser.parse_args()
    if args.steps < 100:
        parser.error("--steps must be at least 100")
    game = river_swim(states=args.states)
    optimum = optimal_average_reward(game)
    S, A = game.num_states, 2
    results: dict = {"game": f"markov/riverswim?states={args.states}", "steps": args.steps,
                     "optimal_average_reward": optimum.gain,
                     "optimal_share_in_last_cell": stationary_share_of_last_cell(game, optimum.policy),
                     "learners": {}}
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for name, build in LEARNERS.items():
        start = time.perf_counter()
        runs = [run_mdp(game, build(S, A), args.steps, seed=seed, gain=optimum.gain) for seed in args.seeds]
        wall = time.perf_counter() - start
        curves = np.stack([run.regret for run in runs])
        finals = [float(run.regret[-1]) for run in runs]
        reached = [int(run.first_visit[-1]) for run in runs]
        entry = {
            "checkpoints": runs[0].checkpoints.tolist(),
            "median_regret": np.median(curves, axis=0).tolist(),
            "min_regret": curves.min(axis=0).tolist(),
            "max_regret": curves.max(axis=0).tolist(),
            "final_regret": {"median": statistics.median(finals), "min": min(finals), "max": max(finals),
                             "per_seed": {str(s): v for s, v in zip(args.seeds, finals)}},
            "seeds_reaching_last_cell": sum(r >= 0 for r in reached),
            "first_step_in_last_cell": {str(s): r for s, r in zip(args.seeds, reached)},
            "share_in_last_cell": {str(s): float(run.state_visits[-1] / args.steps) for s, run in zip(args.seeds, runs)},
            "wall_seconds": wall,
        }
        results["learners"][name] = entry
        print(f"{name}: final regret median {entry['final_regret']['median']:.1f} ({min(finals):.1f} to "
              f"{max(finals):.1f}); {entry['seeds_reaching_last_cell']}/{len(args.seeds)} seeds reach the far end; "
              f"{wall:.1f} s", flush=True)
        x = entry["checkpoints"]
        ax.plot(x, entry["median_regret"], label=f"{name} (median)")
        ax.fill_between(x, entry["min_regret"], entry["max_regret"], alpha=0.2)
    ax.plot([0, args.steps], [0, args.steps * optimum.gain], "k:", label="regret of never reaching the far end")
    command = "python " + " ".join(shlex.quote(a) for a in ["bench/riverswim.py", *sys.argv[1:]])
    path = write_results(args.name, command, list(args.seeds), results)
    save_figure(fig, ax, RESULTS / f"{args.name}.png", "steps", "regret T rho* - sum r", f"RiverSwim ({S} cells)")
    print(path)


if __name__ == "__main__":
    main()
