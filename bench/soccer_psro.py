"""PSRO on Littman's soccer (markov/soccer, A starting with the ball): the meta-game value against the Shapley value.

The league is `configs/league/soccer_psro.yaml` (exact payoffs by policy evaluation, best
stationary responses to the meta-mixture, Nash meta-solver), run in-process in a temporary
directory. The anchor is exact: `games.markov_solvers.shapley_value_iteration` gives the game's
value at the start state (0.1315 at gamma 0.9). OpenSpiel has no PSRO for tabular Markov games,
so there is no library run beside it here. Per generation the JSON records the meta-game value
(player A's expected return under both meta-strategies), its distance to the Shapley value, and
the exploitability lower bound (`league.markov_psro`).

    python bench/soccer_psro.py [--generations 30] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import write_results  # noqa: E402


def main() -> None:
    """Run the soccer league and write bench/results/soccer_psro.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    import games
    from games.markov_solvers import shapley_value_iteration
    from league.config import load_config, with_overrides
    from league.loop import League

    config_path = Path(__file__).resolve().parent.parent / "configs/league/soccer_psro.yaml"
    config = with_overrides(load_config(config_path), {"league.generations": args.generations, "league.seed": args.seed})
    model = games.model(config.league.game)
    start = time.perf_counter()
    shapley = float(shapley_value_iteration(model).value(model.initial))
    shapley_seconds = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as directory:
        league = League.create(config, Path(directory) / "league").run(
            lambda _, e: print(f"generation {e['generation']}: meta-game value {e['meta_game_values'][0]:.4f} "
                               f"(Shapley {shapley:.4f}), exploitability >= {e['exploitability']:.4f}", flush=True)
        )
        history = [
            {
                "generation": e["generation"],
                "wall_time": e["wall_time"],
                "meta_game_value": e["meta_game_values"][0],
                "distance_to_shapley": abs(e["meta_game_values"][0] - shapley),
                "exploitability_lower_bound": e["exploitability"],
                "population_sizes": e["population_sizes"],
            }
            for e in league.history
        ]
    last = history[-1]
    within = [h["generation"] for h in history if h["distance_to_shapley"] <= 0.05]
    results = {
        "game": config.league.game,
        "shapley_value": shapley,
        "shapley_seconds": shapley_seconds,
        "final_meta_game_value": last["meta_game_value"],
        "final_distance_to_shapley": last["distance_to_shapley"],
        "first_generation_within_0.05": within[0] if within else None,
        "all_generations_from_there_within_0.05": bool(within) and all(
            h["distance_to_shapley"] <= 0.05 for h in history if h["generation"] >= within[0]),
        "history": history,
    }
    path = write_results("soccer_psro", "python " + " ".join(sys.argv), [args.seed], results)
    print(f"Shapley {shapley:.4f}; final meta-game value {last['meta_game_value']:.4f} "
          f"(distance {last['distance_to_shapley']:.4f}); wrote {path}")


if __name__ == "__main__":
    main()
