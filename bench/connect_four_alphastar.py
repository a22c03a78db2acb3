"""The connect four AlphaStar league (configs/league/connect_four_alphastar.yaml) run end to end, recorded.

Runs the preset's self-play league of PPO learners (main agent, main exploiter, league exploiter)
in a temporary directory and records, per round, every learner's greedy win rate against uniform
random play (both seats, the preset's episodes), and at the end the Elo of every member fitted to
the sampled payoff table, with the main agent's successive snapshots listed in order. The bar is
>= 95% against uniform, with successive main snapshots rising in Elo; RLlib's
league example keeps no payoff table to compare with. For scale, the same run measures a one-ply
tactical player against uniform play in each seat (``one_ply_reference``): it takes an immediate
win, else plays a uniformly drawn move that hands the opponent no immediate win (else any move),
optionally preferring the centre. It scores about the 95% bar, so a learner that meets the
bar plays at least one-ply tactics in both seats. ``--rounds`` / ``--steps-per-round`` shorten the
run (recorded in the JSON).

    python bench/connect_four_alphastar.py [--rounds 20] [--steps-per-round 30000] [--seed 0] [--final-games 500]

Seed 0 writes bench/results/connect_four_alphastar.json, seed S connect_four_alphastar_seedS.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import write_results  # noqa: E402


def one_ply_reference(games: int, seed: int) -> dict:
    """Win rates against uniform play of the one-ply tactical player (module docstring), per seat.

    Written here on pyspiel states because OpenSpiel ships no such bot (its bots are uniform
    random, MCTS and full-depth search); "centre" breaks ties towards column 3.
    """
    import numpy as np
    import pyspiel

    game = pyspiel.load_game("connect_four")
    rng = np.random.default_rng(seed)

    def winning(state, player):
        moves = []
        for action in state.legal_actions():
            child = state.clone()
            child.apply_action(action)
            if child.is_terminal() and child.returns()[player] > 0:
                moves.append(action)
        return moves

    def move(state, player, centre):
        wins = winning(state, player)
        if wins:
            return wins[0]
        safe = []
        for action in state.legal_actions():
            child = state.clone()
            child.apply_action(action)
            if not winning(child, 1 - player):
                safe.append(action)
        candidates = safe or state.legal_actions()
        if centre:
            best = min(abs(a - 3) for a in candidates)
            candidates = [a for a in candidates if abs(a - 3) == best]
        return int(rng.choice(candidates))

    result = {}
    for centre in (False, True):
        rates = []
        for seat in (0, 1):
            won = 0
            for _ in range(games):
                state = game.new_initial_state()
                while not state.is_terminal():
                    player = state.current_player()
                    state.apply_action(move(state, player, centre) if player == seat
                                       else int(rng.choice(state.legal_actions())))
                won += state.returns()[seat] > 0
            rates.append(won / games)
        result["one_ply_centre" if centre else "one_ply"] = {"by_seat": rates, "mean": sum(rates) / 2, "games_per_seat": games}
    return result


def final_vs_uniform(league, games: int, seed: int) -> dict:
    """The final main agent's greedy win rate against uniform play over `games` fresh games in each seat
    (the league's per-round figure uses the preset's uniform_eval_episodes, 50 a seat)."""
    import numpy as np

    from marl.play import UniformRandomPolicy

    greedy = league.greedy_policy("main")
    uniform = UniformRandomPolicy(league.action_spaces[league.agents[0]])
    rates, stderr = [], []
    for seat in (0, 1):
        table = (greedy, uniform) if seat == 0 else (uniform, greedy)
        played = league.play(*table, games, seed + 1000 + seat)
        won = played[:, seat] > played[:, 1 - seat]
        rates.append(float(np.mean(won)))
        stderr.append(float(np.std(won) / np.sqrt(len(won))))
    return {"by_seat": rates, "stderr_by_seat": stderr, "mean": sum(rates) / 2, "games_per_seat": games}


def main() -> None:
    """Run the league and write bench/results/connect_four_alphastar.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=None)
    parser.add_argument("--steps-per-round", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reference-games", type=int, default=1000, help="games per seat of the one-ply reference")
    parser.add_argument("--final-games", type=int, default=500,
                        help="games per seat of the final main agent against uniform play (greedy)")
    args = parser.parse_args()

    import torch

    torch.set_num_threads(1)
    from league.elo import member_elo
    from league.selfplay import SelfPlayLeague, config_from_dict
    from marl.schema import load_yaml

    preset = Path(__file__).resolve().parent.parent / "configs/league/connect_four_alphastar.yaml"
    config = config_from_dict(load_yaml(preset))
    changes = {"seed": args.seed}
    if args.rounds is not None:
        changes["rounds"] = args.rounds
    if args.steps_per_round is not None:
        changes["steps_per_round"] = args.steps_per_round
    config = dataclasses.replace(config, **changes)

    def show(_, entry):
        rates = {k: (round(v.get("win_rate_vs_uniform", float("nan")), 3), v.get("win_rate_vs_uniform_by_seat"))
                 for k, v in entry["learners"].items()}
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
                   "win_rate_vs_uniform_by_seat": {k: v.get("win_rate_vs_uniform_by_seat") for k, v in e["learners"].items()},
                   "opponents": {k: v["opponent"] for k, v in e["learners"].items()}} for e in league.history]
        main_elo = [s["elo"] for s in snapshots.get("main", [])]
        final = final_vs_uniform(league, args.final_games, args.seed)
        results = {
            "config": {"rounds": config.rounds, "steps_per_round": config.steps_per_round,
                       "eval_episodes": config.eval_episodes, "uniform_eval_episodes": config.uniform_eval_episodes},
            "rounds": rounds,
            "final_main_win_rate_vs_uniform": rounds[-1]["win_rate_vs_uniform"].get("main"),
            "final_main_win_rate_vs_uniform_by_seat": rounds[-1]["win_rate_vs_uniform_by_seat"].get("main"),
            "final_main_vs_uniform": final,
            "reference_vs_uniform": one_ply_reference(args.reference_games, args.seed),
            "main_snapshot_elo": main_elo,
            "main_snapshot_elo_increasing_steps": sum(b > a for a, b in zip(main_elo, main_elo[1:])),
            "main_snapshot_elo_pairs": max(0, len(main_elo) - 1),
            "snapshots": snapshots,
            "initial_member_elo": rating.get(members[0].id),
            "wall_time": league.wall_time,
        }
    name = "connect_four_alphastar" if args.seed == 0 else f"connect_four_alphastar_seed{args.seed}"
    path = write_results(name, "python " + " ".join(sys.argv), [args.seed], results)
    print(f"main win rate vs uniform {results['final_main_win_rate_vs_uniform']} (last round), {final['mean']:.3f} over "
          f"{2 * args.final_games} final games {final['by_seat']}; main snapshot Elo {main_elo}; wrote {path}")


if __name__ == "__main__":
    main()
