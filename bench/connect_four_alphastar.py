"""The connect four AlphaStar league (configs/league/connect_four_alphastar.yaml) run end to end, recorded.

Runs the preset's self-play league of PPO learners (main agent, main exploiter, league exploiter)
in a temporary directory and records, per round, every learner's greedy win rate against uniform
random play (both seats, the preset's episodes), and at the end the Elo of every member fitted to
the sampled payoff table, with the main agent's successive snapshots listed in order. The anchor
is the issue's bar (>= 95% against uniform; successive main snapshots rising in Elo); RLlib's
league example keeps no payoff table to compare with. ``--rounds`` / ``--steps-per-round`` shorten
the run (recorded in the JSON).

    python bench/connect_four_alphastar.py [--rounds 12] [--steps-per-round 30000] [--seed 0]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import write_results  # noqa: E402


def main() -> None:
    """Run the league and write bench/results/connect_four_alphastar.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=None)
    parser.add_argument("--steps-per-round", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    import torch

    torch.set_num_threads(1)
    from league.elo import member_elo
    from league.selfplay import SelfPlayLeague, config_from_dict
    from marl.config import load_yaml

    preset = Path(__file__).resolve().parent.parent / "configs/league/connect_four_alphastar.yaml"
    config = config_from_dict(load_yaml(preset))
    changes = {"seed": args.seed}
    if args.rounds is not None:
        changes["rounds"] = args.rounds
    if args.steps_per_round is not None:
        changes["steps_per_round"] = args.steps_per_round
    config = dataclasses.replace(config, **changes)

    def show(_, entry):
        rates = {k: round(v.get("win_rate_vs_uniform", float("nan")), 3) for k, v in entry["learners"].items()}
        print(f"round {entry['round']}: win rate vs uniform {rates}, members {entry['population_sizes']}, "
              f"{entry['wall_time']:.0f} s", flush=True)

    with tempfile.TemporaryDirectory() as directory:
        league = SelfPlayLeague.create(config, Path(directory) / "league").run(show)
        elo = member_elo(league.payoffs, league.populations, league.seat_population)
        rating = dict(zip(elo["names"], elo["ratings"])) if elo else {}
        members = [m for p in league.populations for m in p]
        snapshots = {
            learner: [{"member": m.id, "round": m.generation, "elo": rating.get(m.id), "steps": m.info.get("steps")}
                      for m in members if m.info.get("learner") == learner]
            for learner in league.learners
        }
        rounds = [{"round": e["round"], "wall_time": e["wall_time"],
                   "win_rate_vs_uniform": {k: v.get("win_rate_vs_uniform") for k, v in e["learners"].items()},
                   "opponents": {k: v["opponent"] for k, v in e["learners"].items()}} for e in league.history]
        main_elo = [s["elo"] for s in snapshots.get("main", [])]
        results = {
            "config": {"rounds": config.rounds, "steps_per_round": config.steps_per_round,
                       "eval_episodes": config.eval_episodes, "uniform_eval_episodes": config.uniform_eval_episodes},
            "rounds": rounds,
            "final_main_win_rate_vs_uniform": rounds[-1]["win_rate_vs_uniform"].get("main"),
            "main_snapshot_elo": main_elo,
            "main_snapshot_elo_increasing_steps": sum(b > a for a, b in zip(main_elo, main_elo[1:])),
            "main_snapshot_elo_pairs": max(0, len(main_elo) - 1),
            "snapshots": snapshots,
            "initial_member_elo": rating.get(members[0].id),
            "wall_time": league.wall_time,
        }
    path = write_results("connect_four_alphastar", "python " + " ".join(sys.argv), [args.seed], results)
    print(f"main win rate vs uniform {results['final_main_win_rate_vs_uniform']}; main snapshot Elo {main_elo}; wrote {path}")


if __name__ == "__main__":
    main()
