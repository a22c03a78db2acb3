"""An AlphaZero connect-four player cloned into a search-free network (issue 31, the league's clone step).

    python bench/alphazero_clone.py --run RUN [--episodes 300] [--steps 20000] [--eval-games 100] [--seed 0]

RUN is a `marl train` run of configs/train/alphazero_connect_four_compiled.yaml (the bench trains
none itself; docs/benchmarks.md says which run and how long it trained). The teacher is its
greedy player: PUCT with the run's ``eval_simulations`` (200) over the best network, argmax of the
visit counts. `marl.imitation.bc.clone` records the teacher playing itself — two uniform random
opening moves per game, so that the deterministic teacher shows more than one game — and fits one
256-256 ReLU network per seat by behavioural cloning on the teacher's moves. Then, in one run:

- the clone against the teacher with its search, and both against pyspiel's MCTSBot (UCT c = 2,
  200 simulations, random rollouts, solver on: the opponent of bench/alphazero_connect_four.py);
  each match is ``--eval-games`` games per seat, every game opened by two uniform random moves;
- moves per second of the clone (one network call) and of the teacher (a 200-simulation search),
  over the positions of those games.

Results: bench/results/NAME.json (default alphazero_clone).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import write_results  # noqa: E402

GAME = "openspiel/connect_four"
BOT_SIMULATIONS = 200
OPENING_MOVES = 2


class MCTSBotPolicy:
    """pyspiel's C++ MCTSBot as a policy that decides from the game state (``act_state``)."""

    def __init__(self, game: Any, seed: int) -> None:
        import pyspiel

        self.bot = pyspiel.MCTSBot(game, pyspiel.RandomRolloutEvaluator(1, seed), 2.0, BOT_SIMULATIONS, 10**9, True,
                                   seed, False)

    def act_state(self, state: Any, rng: np.random.Generator) -> int:
        return int(self.bot.step(state))


class Timed:
    """A policy whose decisions are timed (seconds per move)."""

    def __init__(self, policy: Any) -> None:
        self.policy, self.seconds, self.moves = policy, 0.0, 0
        if hasattr(policy, "act_state"):
            self.act_state = self._act_state

    def _act_state(self, state: Any, rng: np.random.Generator) -> int:
        start = time.perf_counter()
        action = self.policy.act_state(state, rng)
        self.seconds += time.perf_counter() - start
        self.moves += 1
        return action

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        start = time.perf_counter()
        action = self.policy.act(obs, legal_mask, rng=rng)
        self.seconds += time.perf_counter() - start
        self.moves += 1
        return action


def match(first: dict[str, Any], second: dict[str, Any], games: int, seed: int) -> dict[str, Any]:
    """`games` games with `first`'s policy in seat 0 and `second`'s in seat 1 (policies by agent), random openings."""
    import games as registry
    from marl.play import play_episodes

    env = registry.make(GAME)
    agents = list(env.possible_agents)
    stats = play_episodes(env, {agents[0]: first[agents[0]], agents[1]: second[agents[1]]}, episodes=games, seed=seed,
                          opening_moves=OPENING_MOVES)
    env.close()
    mine = np.asarray(stats.returns[agents[0]])
    tally = {"win": int((mine > 0).sum()), "draw": int((mine == 0).sum()), "loss": int((mine < 0).sum())}
    return {**tally, "score": (tally["win"] + 0.5 * tally["draw"]) / games}


def both_seats(ours: dict[str, Any], theirs: dict[str, Any], games: int, seed: int) -> dict[str, Any]:
    """`ours` against `theirs` in each seat; the score (wins + draws / 2) over both."""
    first = match(ours, theirs, games, seed)
    second = match(theirs, ours, games, seed + 10_000)
    second = {"win": second["loss"], "draw": second["draw"], "loss": second["win"], "score": 1.0 - second["score"]}
    return {"as_first": first, "as_second": second, "score": (first["score"] + second["score"]) / 2}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True, help="a marl train run of alphazero_connect_four_compiled")
    parser.add_argument("--episodes", type=int, default=300, help="teacher games recorded")
    parser.add_argument("--steps", type=int, default=20_000, help="BC minibatch steps per seat")
    parser.add_argument("--eval-games", type=int, default=100, help="games per seat in each match")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--name", default="alphazero_clone")
    args = parser.parse_args()

    import pyspiel
    import torch

    from marl.imitation.bc import BCConfig, clone
    from marl.train import load_policies

    torch.set_num_threads(1)
    run = load_policies(args.run)
    teacher = run.policies
    start = time.perf_counter()
    learners, demos = clone(GAME, None, teacher, episodes=args.episodes, seed=args.seed, steps=args.steps,
                            opening_moves=OPENING_MOVES,
                            config=BCConfig(hidden_sizes=(256, 256), activation="relu", batch_size=256))
    clone_seconds = time.perf_counter() - start
    clones = {agent: Timed(learner.policy(explore=False)) for agent, learner in learners.items()}
    timed_teacher = {agent: Timed(policy) for agent, policy in teacher.items()}
    game = pyspiel.load_game("connect_four")
    bot = {agent: MCTSBotPolicy(game, args.seed + i) for i, agent in enumerate(teacher)}
    results: dict[str, Any] = {
        "run": str(args.run), "teacher_env_steps": run.env_steps, "recorded_games": args.episodes,
        "recorded_positions": len(demos), "bc_steps_per_seat": args.steps, "record_and_fit_seconds": clone_seconds,
        "bc_accuracy": {agent: float(learner.loss(torch.arange(len(learner.demonstrations)))[1]["charts/bc_accuracy"])
                        for agent, learner in learners.items()},
        "opening_moves": OPENING_MOVES, "opponent": f"pyspiel.MCTSBot(uct_c=2, {BOT_SIMULATIONS} simulations, "
                                                   "random rollouts, solve)"}
    command = "python bench/alphazero_clone.py " + " ".join(sys.argv[1:])
    for name, ours, theirs in (("clone_vs_teacher", clones, timed_teacher), ("clone_vs_mcts200", clones, bot),
                               ("teacher_vs_mcts200", timed_teacher, bot)):
        results[name] = both_seats(ours, theirs, args.eval_games, args.seed)
        print(name, results[name], flush=True)
        write_results(args.name, command, [args.seed], results)
    moves = {"clone": clones, "teacher": timed_teacher}
    results["moves_per_second"] = {
        name: sum(p.moves for p in table.values()) / sum(p.seconds for p in table.values()) for name, table in moves.items()}
    results["speedup"] = results["moves_per_second"]["clone"] / results["moves_per_second"]["teacher"]
    print(results["moves_per_second"], results["speedup"], flush=True)
    write_results(args.name, command, [args.seed], results)


if __name__ == "__main__":
    main()
