"""Fictitious self-play on rock-paper-scissors and biased RPS, beside OpenSpiel's XFP, in one run.

* marl: the presets `configs/league/rps_fsp.yaml` and `biased_rps_fsp.yaml` — a league with the
  uniform meta-solver (fictitious play over one shared population), exact best responses and
  `league.generations_per_step` blocks (league.fictitious), run in memory until the target
  (meta-strategy NashConv 0.01) or the budget. Also the same league one generation per step
  (`generations_per_step: 1`, the generic loop) for the same budget, to show what the blocks buy.
* OpenSpiel 2.0.2: `open_spiel.python.algorithms.fictitious_play.XFPSolver` (full-width
  extensive-form fictitious play, Heinrich et al. 2015) on `convert_to_turn_based(matrix_rps /
  matrix_brps)`, iterated for the same wall time, its average policy's NashConv measured by
  `exploitability.nash_conv` every `--xfp-eval-every` iterations (evaluation time included).

Both sides start from the same place in spirit (marl from "rock", XFP from uniform) and break ties
their own way. NashConv is the sum over both players of the best-response gain.

    python bench/fsp_matrix.py [--seconds 60] [--xfp-eval-every 1000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import write_results  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
GAMES = (("rps", "rps_fsp.yaml", "matrix_rps"), ("biased_rps", "biased_rps_fsp.yaml", "matrix_brps"))


def run_marl(preset: str, seconds: float, per_step: int | None) -> dict:
    """The preset's league (optionally with another generations_per_step) until done or `seconds`."""
    from league.config import load_config, with_overrides
    from league.loop import League

    overrides = {"league.out": None}
    if per_step is not None:
        overrides["league.generations_per_step"] = per_step
    league = League.create(with_overrides(load_config(ROOT / "configs/league" / preset), overrides))
    while not league.finished and league.history[-1]["wall_time"] < seconds:
        league.step()
    curve = [{"generation": e["generation"], "wall_time": e["wall_time"], "nash_conv": e["nash_conv"]}
             for e in league.history]
    return {"curve": _thin(curve), "final": curve[-1], "stop_reason": league.stop_reason,
            "steps": len(league.history)}


def run_xfp(name: str, seconds: float, eval_every: int) -> dict:
    """OpenSpiel's XFP on the turn-based matrix game for `seconds` (NashConv every `eval_every`)."""
    import pyspiel
    from open_spiel.python.algorithms import exploitability, fictitious_play

    game = pyspiel.convert_to_turn_based(pyspiel.load_game(name))
    solver = fictitious_play.XFPSolver(game)
    start = time.perf_counter()
    curve = []
    iterations = 0
    while time.perf_counter() - start < seconds:
        solver.iteration()
        iterations += 1
        if iterations % eval_every == 0:
            value = float(exploitability.nash_conv(game, solver.average_policy()))
            curve.append({"iterations": iterations, "wall_time": time.perf_counter() - start, "nash_conv": value})
            if value <= 0.01:
                break
    return {"curve": curve, "final": curve[-1] if curve else None}


def _thin(curve: list[dict], keep: int = 400) -> list[dict]:
    """At most `keep` points (evenly spaced, last kept) so the JSON stays small."""
    if len(curve) <= keep:
        return curve
    step = len(curve) / keep
    return [curve[int(i * step)] for i in range(keep)] + [curve[-1]]


def plot(results: dict, path: Path) -> None:
    """One panel per game: the curves of every run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, len(results), figsize=(6 * len(results), 4))
    for axis, (game, result) in zip(axes, results.items()):
        for label, key in (("marl FSP (blocks)", "marl"), ("marl FSP (one generation per step)", "marl_single")):
            curve = result[key]["curve"]
            axis.plot([c["wall_time"] for c in curve], [c["nash_conv"] for c in curve], label=label)
        xfp = result["xfp"]["curve"]
        axis.plot([c["wall_time"] for c in xfp], [c["nash_conv"] for c in xfp], label="OpenSpiel XFP")
        axis.axhline(0.01, color="grey", linestyle=":", label="NashConv 0.01")
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xlabel("wall time (s)")
        axis.set_ylabel("NashConv of the average / meta-strategy")
        axis.set_title(game)
        axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)


def main() -> None:
    """Run every side per game; write bench/results/fsp_matrix.json and .png."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--xfp-eval-every", type=int, default=1000)
    args = parser.parse_args()
    results = {}
    for game, preset, openspiel_name in GAMES:
        marl = run_marl(preset, args.seconds, None)
        print(f"marl {game}: {marl['final']} ({marl['stop_reason']})", flush=True)
        single = run_marl(preset, min(args.seconds, marl["final"]["wall_time"]), 1)
        print(f"marl one generation per step {game}: {single['final']}", flush=True)
        xfp = run_xfp(openspiel_name, args.seconds, args.xfp_eval_every)
        print(f"OpenSpiel XFP {game}: {xfp['final']}", flush=True)
        results[game] = {"marl": marl, "marl_single": single, "xfp": xfp, "budget_seconds": args.seconds}
    path = write_results("fsp_matrix", "python " + " ".join(sys.argv), [0], results)
    plot(results, path.with_suffix(".png"))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
