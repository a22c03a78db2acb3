"""Exact-oracle PSRO on Kuhn and Leduc poker: marl's league against OpenSpiel's Python PSRO, in one run.

For each game both sides get the same wall-time budget and run one after the other in this
process:

* marl: `configs/league/{kuhn,leduc}_psro_exact.yaml` (exact payoffs, exact best responses,
  Nash meta-solver), driven in-process through `league.loop.League` with its directory in a
  temporary folder; it steps until the config ends it (generations / target exploitability) or
  its recorded wall time reaches the budget. Its curve is the league history
  (generation, wall_time, exploitability).
* OpenSpiel 2.0.2: `psro_v2.PSROSolver` with `best_response_oracle.BestResponseOracle`
  (cpp backend), meta_strategy_method="nash", uniform tabular initial policies,
  sims_per_entry episodes per meta-game entry (sampled payoffs, OpenSpiel's only way),
  sample_from_marginals=True and the "probabilistic" training-strategy selector with one policy
  per player per iteration, as `open_spiel/python/examples/psro_v2_example.py` sets them up.
  After every iteration the meta-strategy is aggregated with `PolicyAggregator` and scored with
  `exploitability.exploitability` (NashConv / 2, the quantity marl records as exploitability).

Wall time INCLUDES the exploitability evaluation on both sides: marl's history records wall time
with its exploitability job inside, so OpenSpiel's clock also runs through its evaluation
(its evaluation seconds are recorded separately, so it can be subtracted). Both clocks start
before the game and the oracle are built (marl: `League.__init__`; OpenSpiel: `load_game`,
`BestResponseOracle`, `PSROSolver`), and generation / iteration 0 is the initial uniform profile.
A step that starts before the budget may end after it; figures "at the budget" use only the
points recorded by then.

OpenSpiel's LP meta-solver (`lp_solver.solve_zero_sum_matrix_game`) imports cvxpy at module
import time (and psro_v2 imports it). Where cvxpy is not installed, a stub module lets the
import through and `solve_zero_sum_matrix_game` is replaced by the same two LPs solved by
scipy's HiGHS; the JSON says which backend ran ("openspiel_lp_backend").

    python bench/psro_exact.py [--kuhn-seconds 30] [--leduc-seconds 300] [--sims-per-entry 1000]
                               [--seeds 0] [--checkpoints 2,10,30,60,150,300]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import random
import sys
import tempfile
import time
import types
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from common import RESULTS, write_results  # noqa: E402

GAMES = {
    "kuhn_poker": ROOT / "configs" / "league" / "kuhn_psro_exact.yaml",
    "leduc_poker": ROOT / "configs" / "league" / "leduc_psro_exact.yaml",
}
THRESHOLDS = (1e-2, 1e-3, 1e-6)
PLOT_FLOOR = 1e-12  # exploitability exactly 0 is drawn here on the log axis


# --- OpenSpiel imports (with the cvxpy fallback) ----------------------------------------------------


def _scipy_zero_sum_matrix_game(game: Any) -> tuple[np.ndarray, np.ndarray, float, float]:
    """`lp_solver.solve_zero_sum_matrix_game`'s two LPs (max V s.t. x·col_c >= V, sum x = 1), HiGHS."""
    from scipy.optimize import linprog

    rows, cols = game.num_rows(), game.num_cols()
    u0 = np.array([[game.player_utility(0, r, c) for c in range(cols)] for r in range(rows)], dtype=np.float64)
    u1 = np.array([[game.player_utility(1, r, c) for c in range(cols)] for r in range(rows)], dtype=np.float64)

    def solve(payoff: np.ndarray) -> tuple[np.ndarray, float]:
        # variables: x (n >= 0), V (free); maximise V <=> minimise -V
        n, m = payoff.shape
        cost = np.zeros(n + 1)
        cost[-1] = -1.0
        a_ub = np.hstack([-payoff.T, np.ones((m, 1))])  # V - x·col <= 0
        a_eq = np.hstack([np.ones((1, n)), np.zeros((1, 1))])
        bounds = [(0.0, None)] * n + [(None, None)]
        res = linprog(cost, A_ub=a_ub, b_ub=np.zeros(m), A_eq=a_eq, b_eq=[1.0], bounds=bounds, method="highs")
        if not res.success:
            raise RuntimeError(f"meta-game LP failed: {res.message}")
        return res.x[:-1], float(res.x[-1])

    p0, v0 = solve(u0)
    p1, v1 = solve(u1.T)
    return p0, p1, v0, v1


def import_openspiel() -> dict[str, Any]:
    """The OpenSpiel modules PSRO needs, and which LP backend its Nash meta-solver uses."""
    try:
        import cvxpy  # noqa: F401

        backend = "cvxpy-ECOS (OpenSpiel's own lp_solver)"
        stubbed = False
    except ImportError:
        stub = types.ModuleType("cvxpy")
        stub.ECOS, stub.OSQP = "ECOS", "OSQP"
        stub.SolverError = type("SolverError", (Exception,), {})
        sys.modules["cvxpy"] = stub
        backend = "scipy-HiGHS (cvxpy not installed; same LPs as lp_solver.solve_zero_sum_matrix_game)"
        stubbed = True
    import pyspiel
    from open_spiel.python import policy as os_policy
    from open_spiel.python.algorithms import exploitability, lp_solver, policy_aggregator
    from open_spiel.python.algorithms.psro_v2 import best_response_oracle, psro_v2

    if stubbed:
        lp_solver.solve_zero_sum_matrix_game = _scipy_zero_sum_matrix_game
    return {
        "pyspiel": pyspiel,
        "policy": os_policy,
        "exploitability": exploitability,
        "policy_aggregator": policy_aggregator,
        "best_response_oracle": best_response_oracle,
        "psro_v2": psro_v2,
        "lp_backend": backend,
    }


# --- the two sides ------------------------------------------------------------------------------------


def run_marl(game: str, seconds: float, seed: int) -> dict[str, Any]:
    """marl's exact-oracle PSRO league from the game's config, until it ends or the budget is spent."""
    from league.config import load_config, with_overrides
    from league.loop import League

    with tempfile.TemporaryDirectory(prefix=f"psro_exact_{game}_") as tmp:
        config = with_overrides(
            load_config(GAMES[game]), {"league.out": str(Path(tmp) / "league"), "league.seed": seed}
        )
        league = League.create(config, config.league.out)
        while not league.finished and league.history[-1]["wall_time"] < seconds:
            league.step()
        curve = [
            {
                "generation": e["generation"],
                "wall_time": e["wall_time"],
                "exploitability": e["exploitability"],
                "nash_conv": e["nash_conv"],
                "population_sizes": e["population_sizes"],
            }
            for e in league.history
        ]
        return {
            "seed": seed,
            "config": str(GAMES[game].relative_to(ROOT)),
            "generations_config": config.league.generations,
            "target_exploitability": config.league.target_exploitability,
            "stop_reason": league.stop_reason if league.finished else "budget",
            "curve": curve,
        }


def run_openspiel(os_mods: dict[str, Any], game_name: str, seconds: float, seed: int, sims_per_entry: int) -> dict[str, Any]:
    """OpenSpiel's Python PSRO (exact BR oracle, Nash meta-solver), evaluated after every iteration."""
    pyspiel = os_mods["pyspiel"]
    exploitability = os_mods["exploitability"]
    policy_aggregator = os_mods["policy_aggregator"]
    random.seed(seed)
    np.random.seed(seed)
    curve: list[dict[str, Any]] = []
    eval_total = 0.0

    start = time.perf_counter()
    game = pyspiel.load_game(game_name)
    with contextlib.redirect_stdout(io.StringIO()):  # PSROSolver prints its settings
        oracle = os_mods["best_response_oracle"].BestResponseOracle(game=game, best_response_backend="cpp")
        initial = [os_mods["policy"].TabularPolicy(game) for _ in range(game.num_players())]  # uniform tabular
        solver = os_mods["psro_v2"].PSROSolver(
            game,
            oracle,
            sims_per_entry=sims_per_entry,
            initial_policies=initial,
            training_strategy_selector="probabilistic",
            rectifier="",
            meta_strategy_method="nash",
            sample_from_marginals=True,
            number_policies_selected=1,
            symmetric_game=False,
        )
    setup_seconds = time.perf_counter() - start

    def record(iteration: int) -> None:
        nonlocal eval_total
        t0 = time.perf_counter()
        policies = solver.get_policies()
        weights = solver.get_meta_strategies()
        aggregated = policy_aggregator.PolicyAggregator(game).aggregate(range(game.num_players()), policies, weights)
        value = float(exploitability.exploitability(game, aggregated))
        now = time.perf_counter()
        eval_total += now - t0
        curve.append(
            {
                "iteration": iteration,
                "wall_time": now - start,
                "exploitability": value,
                "eval_seconds": now - t0,
                "population_sizes": [len(p) for p in policies],
            }
        )

    record(0)
    iteration = 0
    while curve[-1]["wall_time"] < seconds:
        iteration += 1
        solver.iteration()
        record(iteration)
    return {
        "seed": seed,
        "sims_per_entry": sims_per_entry,
        "setup_seconds": setup_seconds,
        "eval_seconds_total": eval_total,
        "stop_reason": "budget",
        "curve": curve,
    }


# --- summaries ---------------------------------------------------------------------------------------


def value_at(curve: list[dict[str, Any]], t: float) -> float | None:
    """Exploitability of the last point recorded by wall time t (None before the first point)."""
    value = None
    for point in curve:
        if point["wall_time"] <= t:
            value = point["exploitability"]
        else:
            break
    return value


def first_time_at_most(curve: list[dict[str, Any]], threshold: float, step_key: str) -> dict[str, Any] | None:
    """Wall time and step of the first point with exploitability <= threshold (None if never)."""
    for point in curve:
        if point["exploitability"] <= threshold:
            return {"wall_time": point["wall_time"], step_key: point[step_key], "exploitability": point["exploitability"]}
    return None


def summarize(run: dict[str, Any], budget: float, checkpoints: list[float], step_key: str) -> dict[str, Any]:
    """A run's curve reduced to its figures within `budget` seconds: the value there, the best, checkpoints, thresholds."""
    curve = run["curve"]
    within = [p for p in curve if p["wall_time"] <= budget]
    last = within[-1] if within else None
    return {
        "at_budget": None
        if last is None
        else {"exploitability": last["exploitability"], "wall_time": last["wall_time"], step_key: last[step_key]},
        "best_within_budget": min((p["exploitability"] for p in within), default=None),
        "steps_within_budget": last[step_key] if last is not None else None,
        "checkpoints": {f"{t:g}s": (value_at(curve, t) if t <= budget else None) for t in checkpoints},
        "first_at_most": {f"{th:g}": first_time_at_most(within, th, step_key) for th in THRESHOLDS},
        "last_point": {k: curve[-1][k] for k in ("wall_time", "exploitability", step_key)},
    }


def fmt(value: float | None) -> str:
    """An exploitability in a fixed-width column (``-`` when absent)."""
    return "   -    " if value is None else f"{value:.2e}"


# --- plot ----------------------------------------------------------------------------------------------


def plot(results: dict[str, Any], path: Path) -> None:
    """Exploitability over wall time, one panel per game, one line per side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results["games"])
    fig, axes = plt.subplots(1, len(names), figsize=(6.2 * len(names), 4.4), squeeze=False)
    for ax, game in zip(axes[0], names):
        entry = results["games"][game]
        lowest = 1e-6
        for side, label, color in (("marl", "marl league (exact payoffs)", "C0"), ("openspiel", "OpenSpiel PSRO", "C3")):
            for i, run in enumerate(entry[side]["runs"]):
                t = [p["wall_time"] for p in run["curve"]]
                y = [max(p["exploitability"], PLOT_FLOOR) for p in run["curve"]]
                lowest = min(lowest, *y)
                ax.step(t, y, where="post", color=color, alpha=1.0 if i == 0 else 0.5,
                        label=label if i == 0 else None, marker=".", markersize=3)
                if run["stop_reason"] != "budget" and t[-1] < entry["budget_s"]:
                    # the league ended (its config's generations / target): its policy holds to the budget
                    ax.plot([t[-1], entry["budget_s"]], [y[-1], y[-1]], color=color, linestyle=":", alpha=0.7,
                            label=f"{side} finished ({run['stop_reason']}), held" if i == 0 else None)
        ax.axvline(entry["budget_s"], color="grey", linestyle=":", linewidth=1, label="budget")
        ax.axhline(1e-6, color="grey", linestyle="--", linewidth=0.8, label="1e-6")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(bottom=lowest / 3)
        ax.set_xlabel("wall time [s] (incl. exploitability evaluation)")
        ax.set_ylabel("exploitability (NashConv / 2)")
        sims = entry["openspiel"]["runs"][0]["sims_per_entry"]
        ax.set_title(f"{game}: exact-BR PSRO, Nash meta-solver\n(OpenSpiel: {sims} sims/entry; 0 drawn at {PLOT_FLOOR:g})")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --- main ------------------------------------------------------------------------------------------------


def main() -> None:
    """Run every side on every game, print the table, write the JSON and the figure."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--kuhn-seconds", type=float, default=30.0, help="wall-time budget per side on Kuhn poker")
    parser.add_argument("--leduc-seconds", type=float, default=300.0, help="wall-time budget per side on Leduc poker")
    parser.add_argument("--sims-per-entry", type=int, default=1000, help="OpenSpiel: episodes per meta-game entry")
    parser.add_argument("--seeds", type=str, default="0", help="comma-separated seeds (each runs both sides)")
    parser.add_argument("--checkpoints", type=str, default="2,10,30,60,150,300", help="wall times [s] to report")
    parser.add_argument("--games", type=str, default="kuhn_poker,leduc_poker")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    checkpoints = [float(c) for c in args.checkpoints.split(",") if c.strip()]
    budgets = {"kuhn_poker": args.kuhn_seconds, "leduc_poker": args.leduc_seconds}
    games = [g.strip() for g in args.games.split(",") if g.strip()]
    for game in games:
        if game not in GAMES:
            parser.error(f"--games: unknown game {game!r} (choose from {', '.join(GAMES)})")

    os_mods = import_openspiel()
    import league.loop  # noqa: F401  (imported before any clock starts, like OpenSpiel's modules)

    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)

    results: dict[str, Any] = {
        "wall_time_includes_evaluation": True,
        "wall_time_note": (
            "Both sides' wall times include computing the exploitability after every generation/iteration "
            "(marl's league history records it that way; OpenSpiel's evaluation time is also listed per point "
            "as eval_seconds). Clocks start before the game/oracle are built; point 0 is the uniform profile."
        ),
        "exploitability": "NashConv / 2 (OpenSpiel exploitability.exploitability; marl history 'exploitability')",
        "openspiel_setup": {
            "solver": "open_spiel.python.algorithms.psro_v2.psro_v2.PSROSolver",
            "oracle": "best_response_oracle.BestResponseOracle(best_response_backend='cpp')",
            "meta_strategy_method": "nash",
            "initial_policies": "policy.TabularPolicy (uniform) per player",
            "training_strategy_selector": "probabilistic",
            "number_policies_selected": 1,
            "sample_from_marginals": True,
            "sims_per_entry": args.sims_per_entry,
            "evaluation": "policy_aggregator.PolicyAggregator + exploitability.exploitability after each iteration",
        },
        "openspiel_lp_backend": os_mods["lp_backend"],
        "order": "per game and seed: marl first, then OpenSpiel, sequentially in one process",
        "thresholds": list(THRESHOLDS),
        "games": {},
    }
    if "torch" in sys.modules:
        results["torch_threads"] = 1

    for game in games:
        budget = budgets[game]
        entry: dict[str, Any] = {"budget_s": budget, "marl": {"runs": []}, "openspiel": {"runs": []}}
        for seed in seeds:
            ours = run_marl(game, budget, seed)
            ours["summary"] = summarize(ours, budget, checkpoints, "generation")
            entry["marl"]["runs"].append(ours)
            s = ours["summary"]
            print(
                f"{game:12s} seed {seed} marl      {s['steps_within_budget']:4d} generations  "
                f"at budget {fmt(s['at_budget']['exploitability'])}  stop {ours['stop_reason']}",
                flush=True,
            )
            theirs = run_openspiel(os_mods, game, budget, seed, args.sims_per_entry)
            theirs["summary"] = summarize(theirs, budget, checkpoints, "iteration")
            entry["openspiel"]["runs"].append(theirs)
            s = theirs["summary"]
            print(
                f"{game:12s} seed {seed} openspiel {s['steps_within_budget']:4d} iterations   "
                f"at budget {fmt(s['at_budget']['exploitability'] if s['at_budget'] else None)}  "
                f"(eval {theirs['eval_seconds_total']:.1f} s of {theirs['curve'][-1]['wall_time']:.1f} s)",
                flush=True,
            )
            for t in checkpoints:
                if t <= budget:
                    print(
                        f"{'':12s}   @{t:>6g} s  marl {fmt(value_at(ours['curve'], t))}  "
                        f"openspiel {fmt(value_at(theirs['curve'], t))}",
                        flush=True,
                    )
        marl_hit = [r["summary"]["first_at_most"]["1e-06"] for r in entry["marl"]["runs"]]
        entry["marl_first_at_most_1e-6_s"] = [h["wall_time"] if h else None for h in marl_hit]
        entry["openspiel_first_at_most_1e-6_s"] = [
            (h["wall_time"] if (h := r["summary"]["first_at_most"]["1e-06"]) else None) for r in entry["openspiel"]["runs"]
        ]
        entry["at_budget"] = {
            side: [
                (r["summary"]["at_budget"]["exploitability"] if r["summary"]["at_budget"] else None)
                for r in entry[side]["runs"]
            ]
            for side in ("marl", "openspiel")
        }
        entry["checkpoints"] = {
            side: [r["summary"]["checkpoints"] for r in entry[side]["runs"]] for side in ("marl", "openspiel")
        }
        results["games"][game] = entry
        print(f"{game:12s} marl first <= 1e-6 at {entry['marl_first_at_most_1e-6_s']} s", flush=True)

    png = RESULTS / "psro_exact.png"
    plot(results, png)
    results["plot"] = str(png.relative_to(ROOT))
    command = ("python bench/psro_exact.py " + " ".join(sys.argv[1:])).strip()
    print(write_results("psro_exact", command, seeds, results))


if __name__ == "__main__":
    main()
