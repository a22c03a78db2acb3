"""AlphaZero (preset alphazero_tic_tac_toe, run by `marl train`'s Trainer) against exact minimax play on tic-tac-toe.

Target: after < 20 min of training, no loss in 100 games against perfect play as the first
player and 100 as the second. The perfect player picks uniformly among its
minimax-optimal moves (so the 100 games differ); our player is the best network's greedy
search (``eval_simulations`` PUCT simulations, no noise, most visited move). The curve: at every
evaluation of the run, 20 + 20 games against minimax, with the training wall time (evaluation
time excluded).

The solver is written here, not taken from `open_spiel.python.algorithms.minimax`: that
`alpha_beta_search` returns one best move per call and re-searches the tree every call, while
the perfect player needs the value of every move (to pick among all optimal ones) hundreds of
times; a memo over tic-tac-toe's 5478 states does that in a few milliseconds.

Run: ``/tmp/marl_heavy .venv/bin/python bench/alphazero_tic_tac_toe.py [--num-env-steps N] [--seeds 0]``
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import pyspiel
import torch
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import RESULTS, pyplot, save_figure, write_results  # noqa: E402
from marl.config import train_config_from_dict  # noqa: E402
from marl.planning.alphazero import AlphaZeroPolicy  # noqa: E402
from marl.train import Trainer  # noqa: E402

PRESET = Path(__file__).resolve().parents[1] / "configs" / "train" / "alphazero_tic_tac_toe.yaml"


class Minimax:
    """A perfect tic-tac-toe player: player 0's minimax return of every state it meets, memoised on the state's string."""

    def __init__(self) -> None:
        """An empty memo."""
        self.memo: dict[str, float] = {}

    def value(self, state: pyspiel.State) -> float:
        """The return of player 0 under optimal play from `state`."""
        key = str(state)
        known = self.memo.get(key)
        if known is not None:
            return known
        if state.is_terminal():
            result = state.returns()[0]
        else:
            best = max if state.current_player() == 0 else min
            result = best(self.value(state.child(action)) for action in state.legal_actions())
        self.memo[key] = result
        return result

    def optimal_actions(self, state: pyspiel.State) -> list[int]:
        """Every legal action that keeps the mover's minimax value, in pyspiel's order of legal actions."""
        mover = state.current_player()
        outcome = {action: self.value(state.child(action)) for action in state.legal_actions()}
        target = max(outcome.values()) if mover == 0 else min(outcome.values())
        return [action for action, value in outcome.items() if value == target]


def play_vs_minimax(policy_for, solver: Minimax, game: pyspiel.Game, our_player: int, games: int, seed: int) -> dict[str, int]:
    """`games` games of our search policy (as `our_player`) against the perfect player; wins/draws/losses."""
    rng = np.random.default_rng(seed)
    policy = policy_for(our_player)
    tally = {"win": 0, "draw": 0, "loss": 0}
    for _ in range(games):
        state = game.new_initial_state()
        while not state.is_terminal():
            if state.current_player() == our_player:
                state.apply_action(policy.act_state(state, rng))
            else:
                options = solver.optimal_actions(state)
                state.apply_action(options[int(rng.integers(len(options)))])
        mine = state.returns()[our_player]
        tally["win" if mine > 0 else "draw" if mine == 0 else "loss"] += 1
    return tally


def run_seed(seed: int, num_env_steps: int | None, out: Path, games_curve: int, games_final: int,
             eval_every: int | None = None) -> dict:
    """Train the preset with `seed`, evaluating against minimax along the way; the seed's results."""
    data = yaml.safe_load(PRESET.read_text())
    data["train"]["seed"] = seed
    if num_env_steps is not None:
        data["train"]["num_env_steps"] = num_env_steps
    if eval_every is not None:
        data["train"]["eval_every"] = eval_every
    config = train_config_from_dict(data)
    shutil.rmtree(out / f"seed{seed}", ignore_errors=True)  # this bench's own run directory
    trainer = Trainer.create(config, out / f"seed{seed}")
    learner = trainer.learners
    game = learner.game
    solver = Minimax()
    solver.value(game.new_initial_state())
    curve: list[dict] = []
    eval_seconds = [0.0]
    start = time.perf_counter()

    def policy_for(player: int) -> AlphaZeroPolicy:
        return learner.policies(explore=False)[learner.trained_agents[player]]

    def on_eval(env_steps: int, result: dict) -> None:
        t0 = time.perf_counter()
        first = play_vs_minimax(policy_for, solver, game, 0, games_curve, seed + 1000 + env_steps)
        second = play_vs_minimax(policy_for, solver, game, 1, games_curve, seed + 2000 + env_steps)
        eval_seconds[0] += time.perf_counter() - t0
        point = {"env_steps": env_steps, "train_seconds": time.perf_counter() - start - eval_seconds[0],
                 "games_played": learner.games_played, "vs_minimax_first": first, "vs_minimax_second": second,
                 "win_rate_vs_random": result.get("eval/win_rate_vs_random"), "loss_rate_vs_random": result.get("eval/loss_rate_vs_random")}
        curve.append(point)
        print(json.dumps(point), flush=True)

    control = untrained_control(policy_for, solver, game, seed, games_final)
    curve.append({"env_steps": 0, "train_seconds": 0.0, "games_played": 0, **control})
    summary = trainer.run(progress=False, on_eval=on_eval)
    train_seconds = time.perf_counter() - start - eval_seconds[0]
    final_first = play_vs_minimax(policy_for, solver, game, 0, games_final, seed + 77)
    final_second = play_vs_minimax(policy_for, solver, game, 1, games_final, seed + 78)
    return {"seed": seed, "train_seconds": train_seconds, "env_steps": summary["env_steps"],
            "games_played": learner.games_played, "eval_simulations": learner.config.eval_simulations,
            "final_vs_minimax_first": final_first, "final_vs_minimax_second": final_second,
            "no_loss": final_first["loss"] == 0 and final_second["loss"] == 0, "untrained_control": control, "curve": curve}


def untrained_control(policy_for, solver: Minimax, game: pyspiel.Game, seed: int, games: int) -> dict:
    """The same search with the untrained network (step 0): what the search alone achieves against minimax."""
    return {"vs_minimax_first": play_vs_minimax(policy_for, solver, game, 0, games, seed + 77),
            "vs_minimax_second": play_vs_minimax(policy_for, solver, game, 1, games, seed + 78)}


def control_only(seeds: list[int], games: int) -> dict:
    """The untrained-network control of every seed, without training."""
    out = []
    for seed in seeds:
        data = yaml.safe_load(PRESET.read_text())
        data["train"]["seed"] = seed
        learner = Trainer(train_config_from_dict(data), Path(".")).learners  # builds the learner only, writes nothing
        solver = Minimax()

        def policy_for(player: int) -> AlphaZeroPolicy:
            return learner.policies(explore=False)[learner.trained_agents[player]]

        out.append({"seed": seed, "eval_simulations": learner.config.eval_simulations,
                    **untrained_control(policy_for, solver, learner.game, seed, games)})
    return {"preset": PRESET.name, "runs": out}


def plot(results: list[dict], path: Path) -> None:
    """Losses against minimax (of 2 x games_curve games) over training minutes, one line per seed."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for r in results:
        xs = [p["train_seconds"] / 60 for p in r["curve"]]
        losses = [(p["vs_minimax_first"]["loss"] + p["vs_minimax_second"]["loss"])
                  / (sum(p["vs_minimax_first"].values()) + sum(p["vs_minimax_second"].values())) for p in r["curve"]]
        ax.plot(xs, losses, marker="o", label=f"seed {r['seed']}")
    save_figure(fig, ax, path, "training minutes (1 core, evaluation excluded)",
                "fraction of games lost vs minimax (X and O)", "AlphaZero tic-tac-toe vs perfect play")


def main() -> None:
    """Parse arguments, train and evaluate every seed, write JSON and PNG."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--num-env-steps", type=int, default=None, help="override the preset's num_env_steps")
    parser.add_argument("--eval-every", type=int, default=None, help="override the preset's eval_every (curve points)")
    parser.add_argument("--curve-games", type=int, default=20)
    parser.add_argument("--final-games", type=int, default=100)
    parser.add_argument("--out", type=Path, default=Path("runs/bench/alphazero_tic_tac_toe"))
    parser.add_argument("--name", default="alphazero_tic_tac_toe", help="results file bench/results/NAME.json/.png")
    parser.add_argument("--control-only", action="store_true", help="only the untrained-network control (JSON ..._control)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    command = "/tmp/marl_heavy .venv/bin/python " + " ".join(["bench/alphazero_tic_tac_toe.py", *sys.argv[1:]])
    if args.control_only:
        print(write_results("alphazero_tic_tac_toe_control", command, args.seeds, control_only(args.seeds, args.final_games)))
        return
    results = [run_seed(s, args.num_env_steps, args.out, args.curve_games, args.final_games, args.eval_every) for s in args.seeds]
    path = write_results(args.name, command, args.seeds, {"preset": str(PRESET.name), "runs": results})
    plot(results, RESULTS / f"{args.name}.png")
    print(path)


if __name__ == "__main__":
    main()
