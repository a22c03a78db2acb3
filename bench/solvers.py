"""Speed of marl's exact solvers side by side with their anchors, in one run.

(a) zero-sum LP (`games.nash.zero_sum_lp`, scipy HiGHS) on random 100x100 and 300x300 matrices;
(b) exact exploitability of a torch MLP policy on Leduc poker through `games.extensive.exploitability`
    (one batched policy call per player, table, pyspiel C++ best response) against pyspiel's own
    `TabularBestResponseMDP` and `exploitability` on the same policy already in tabular form
    (quoted anchors, not measured here: ≈58 ms and ≈180 ms); target ratio ≤ 1.5x;
(c) alpha-rank of a 50x50 single-population meta-game: `games.alpharank.alpharank` against
    `open_spiel.python.egt.alpharank.compute` (local selection model, which both implement);
(d) Shapley value iteration on Littman's soccer (763 states), for the record.

Runs of the two sides alternate and medians are compared (the machines are noisy).

    python bench/solvers.py [--repeats 7]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import write_results  # noqa: E402

torch.set_num_threads(1)


def timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    """Wall-clock seconds of one call, and its result."""
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def summary(times: list[float]) -> dict[str, Any]:
    """Every run's seconds and their median."""
    return {"runs_s": [round(t, 6) for t in times], "median_s": round(statistics.median(times), 6)}


def bench_lp(repeats: int, seed: int) -> dict[str, Any]:
    """(a) games.nash.zero_sum_lp on random normal matrices."""
    from games.nash import zero_sum_lp

    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {}
    for n in (100, 300):
        matrices = [rng.normal(size=(n, n)) for _ in range(repeats)]
        zero_sum_lp(matrices[0])  # scipy import and HiGHS warm-up
        times, values = [], []
        for matrix in matrices:
            seconds, (value, row, col) = timed(lambda: zero_sum_lp(matrix))
            times.append(seconds)
            # The certificate that the LP answered correctly: the two strategies bracket the value.
            gap = float((matrix @ col).max() - (row @ matrix).min())
            values.append({"value": value, "certified_gap": gap})
        out[f"{n}x{n}"] = {**summary(times), "games": values}
    return out


class MLPPolicy:
    """A seeded 2-layer torch MLP over Leduc's information-state tensor with a masked softmax."""

    def __init__(self, obs_dim: int, num_actions: int, seed: int) -> None:
        torch.manual_seed(seed)
        self.net = torch.nn.Sequential(
            torch.nn.Linear(obs_dim, 64), torch.nn.ReLU(), torch.nn.Linear(64, num_actions)
        )

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """Masked-softmax probabilities [B, A]."""
        with torch.no_grad():
            logits = self.net(torch.as_tensor(obs, dtype=torch.float32))
            if legal_mask is not None:
                logits = logits.masked_fill(torch.as_tensor(legal_mask) == 0, float("-inf"))
            return torch.softmax(logits, dim=-1).numpy()


def bench_exploitability(repeats: int, seed: int) -> dict[str, Any]:
    """(b) exact exploitability of an MLP policy (ours) vs pyspiel on the same table."""
    import pyspiel

    from games import extensive
    from games.openspiel_env import load_game

    game = load_game("leduc_poker")
    policy = MLPPolicy(game.information_state_tensor_shape()[0], game.num_distinct_actions(), seed)
    first_s, first = timed(lambda: extensive.exploitability(game, policy))  # includes the tree walk
    table = extensive.tabularize(game, policy)
    # The anchor's input: the same policy already as a C++ TabularPolicy (built outside the timing).
    tabular = extensive.to_pyspiel_policy(game, table)

    def mdp() -> Any:
        best_response = pyspiel.TabularBestResponseMDP(game, tabular)
        return best_response.nash_conv().nash_conv

    def ours_call() -> float:
        return extensive.exploitability(game, policy).exploitability

    def mdp_call() -> float:
        return mdp() / 2

    def pyspiel_call() -> float:
        return pyspiel.exploitability(game, tabular)

    sides = {"ours": (ours_call, []), "mdp": (mdp_call, []), "exploitability": (pyspiel_call, [])}
    measured: dict[str, float] = {}
    names = list(sides)
    for repeat in range(repeats):
        # Rotate the order so that no side always runs right after the allocation-heavy one.
        for name in names[repeat % 3:] + names[: repeat % 3]:
            call, times = sides[name]
            seconds, measured[name] = timed(call)
            times.append(seconds)
    ours_t, mdp_t, expl_t = (sides[name][1] for name in names)
    ours_v, mdp_v, expl_v = (measured[name] for name in names)
    ours, mdp_s, expl_s = summary(ours_t), summary(mdp_t), summary(expl_t)
    return {
        "game": "leduc_poker",
        "policy": "torch MLP 30-64-3 (ReLU), masked softmax, seed %d" % seed,
        "info_states": sum(len(p) for p in extensive.enumerate_info_states(game)),
        "first_call_s": round(first_s, 6),
        "ours_policy_to_exploitability": ours,
        "pyspiel_TabularBestResponseMDP_on_table": mdp_s,
        "pyspiel_exploitability_on_table": expl_s,
        "ratio_vs_TabularBestResponseMDP": round(ours["median_s"] / mdp_s["median_s"], 3),
        "ratio_vs_pyspiel_exploitability": round(ours["median_s"] / expl_s["median_s"], 3),
        "target_ratio": 1.5,
        "exploitability": {"ours": ours_v, "pyspiel_mdp": mdp_v, "pyspiel_exploitability": expl_v,
                           "first_call": first.exploitability},
    }


def bench_alpharank(repeats: int, seed: int) -> dict[str, Any]:
    """(c) alpha-rank on a 50x50 meta-game, ours vs OpenSpiel's Python implementation."""
    try:
        from games.alpharank import alpharank
    except ImportError as error:  # written by another engineer; guarded so (a), (b) still run
        return {"skipped": f"games.alpharank is not available: {error}"}
    from open_spiel.python.egt import alpharank as openspiel_alpharank

    rng = np.random.default_rng(seed)
    half = rng.normal(size=(50, 50))
    meta_game = half - half.T  # a symmetric zero-sum meta-game, as PSRO's payoff tables are
    alpha, m = 10.0, 50
    ours_t, theirs_t = [], []
    ours_pi = theirs_pi = None
    overflow_warnings = 0
    for _ in range(repeats):
        seconds, result = timed(lambda: alpharank(meta_game, alpha=alpha, population_size=m, local=True, symmetric=True))
        ours_t.append(seconds)
        ours_pi = result.pi
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            seconds, computed = timed(
                lambda: openspiel_alpharank.compute([meta_game], m=m, alpha=alpha, use_local_selection_model=True)
            )
        # OpenSpiel evaluates exp(m * alpha * Delta) directly, which overflows at large alpha.
        overflow_warnings += sum("overflow" in str(w.message) for w in caught)
        theirs_t.append(seconds)
        theirs_pi = np.asarray(computed[2])
    ours, theirs = summary(ours_t), summary(theirs_t)
    return {
        "meta_game": "50x50 antisymmetric normal(0,1), single population",
        "alpha": alpha,
        "population_size": m,
        "ours": ours,
        "openspiel_python": theirs,
        "speedup_vs_openspiel": round(theirs["median_s"] / ours["median_s"], 3),
        "max_abs_pi_difference": float(np.abs(ours_pi - theirs_pi).max()),
        "openspiel_overflow_warnings": overflow_warnings,
    }


def bench_shapley(repeats: int) -> dict[str, Any]:
    """(d) Shapley value iteration on soccer: time, sweeps and how many matrix games needed the LP."""
    from games import markov_solvers
    from games.markov import markov_game

    game = markov_game("soccer")
    times = []
    solution = None
    for _ in range(repeats):
        seconds, solution = timed(lambda: markov_solvers.shapley_value_iteration(game, epsilon=1e-8))
        times.append(seconds)
    assert solution is not None
    live = int((~game.terminal).sum())
    return {
        **summary(times),
        "states": game.num_states,
        "sweeps": solution.iterations,
        "error_bound": solution.error_bound,
        "matrix_games_solved": solution.iterations * live,
        "lp_calls": solution.lp_calls,
        "value_at_start": solution.value(game.initial),
    }


def main() -> None:
    """Run every part and write bench/results/solvers.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    results = {
        "zero_sum_lp": bench_lp(args.repeats, args.seed),
        "leduc_exploitability": bench_exploitability(args.repeats, args.seed),
        "alpharank_50x50": bench_alpharank(args.repeats, args.seed),
        "shapley_soccer": bench_shapley(max(3, args.repeats // 2)),
    }
    command = "python bench/solvers.py " + " ".join(sys.argv[1:])
    path = write_results("solvers", command.strip(), [args.seed], results)
    lp = results["zero_sum_lp"]
    ex = results["leduc_exploitability"]
    print(f"zero_sum_lp 100x100 {lp['100x100']['median_s'] * 1e3:.1f} ms, 300x300 {lp['300x300']['median_s'] * 1e3:.1f} ms")
    print(
        f"leduc exploitability: ours (MLP) {ex['ours_policy_to_exploitability']['median_s'] * 1e3:.1f} ms, "
        f"pyspiel MDP {ex['pyspiel_TabularBestResponseMDP_on_table']['median_s'] * 1e3:.1f} ms "
        f"(x{ex['ratio_vs_TabularBestResponseMDP']}), pyspiel.exploitability "
        f"{ex['pyspiel_exploitability_on_table']['median_s'] * 1e3:.1f} ms (x{ex['ratio_vs_pyspiel_exploitability']})"
    )
    ar = results["alpharank_50x50"]
    if "skipped" in ar:
        print("alpharank:", ar["skipped"])
    else:
        print(
            f"alpharank 50x50: ours {ar['ours']['median_s'] * 1e3:.1f} ms, OpenSpiel {ar['openspiel_python']['median_s'] * 1e3:.1f} ms, "
            f"max |pi diff| {ar['max_abs_pi_difference']:.2e}"
        )
    sh = results["shapley_soccer"]
    print(f"shapley soccer: {sh['median_s']:.2f} s, {sh['sweeps']} sweeps, {sh['lp_calls']} LPs of {sh['matrix_games_solved']}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
