"""Small classic checks of the per-agent learners, through `marl train`'s presets, recorded with their curves.

* ``cliff``: tabular Q-learning (A13.124) on gym/CliffWalking-v1, preset
  ``tabular_q_cliffwalking.yaml``. The greedy policy is optimal when its episode returns −13 (up,
  eleven steps right along the cliff edge, down: the shortest safe path); the JSON also keeps the
  greedy action of every cell on that path.
* ``connect_four``: PPO (A13.179) against a fixed uniform-random player, once as the first player
  (``ppo_connect_four.yaml``) and once as the second (``ppo_connect_four_second.yaml``); the
  greedy win rate against uniform play at every evaluation (target ≥ 0.9 in both seats).
* ``biased_rps``: DQN (A13.144) against a fixed biased opponent (rock 1/2, paper 1/4, scissors 1/4)
  in repeated matrix/biased_rps (5 rounds): the greedy action on every observation the game can
  show must be the best response (paper), which the exact model gives.

Every preset is run as `marl.train.Trainer` runs it (metrics JSONL, evaluation every ``eval_every``).

    python bench/learners_small.py [--only cliff connect_four biased_rps] [--seeds 0]
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import RESULTS, write_results  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def _train_preset(preset: str, seed: int, directory: Path, overrides: list[str] | None = None) -> tuple[object, list[dict]]:
    from marl.config import train_config_from_dict
    from marl.schema import apply_overrides, load_yaml, parse_overrides
    from marl.train import Trainer

    data = load_yaml(ROOT / "configs" / "train" / preset)
    config = train_config_from_dict(apply_overrides(data, parse_overrides([f"seed={seed}", *(overrides or [])])))
    trainer = Trainer.create(config, directory)
    trainer.run(progress=False)
    rows = [json.loads(line) for line in (directory / "metrics.jsonl").read_text().splitlines()]
    return trainer, [r for r in rows if any(k.startswith("eval/") for k in r)]


def cliff(seed: int, root: Path) -> dict:
    """Tabular Q on CliffWalking: greedy return per evaluation and the greedy actions along the optimal path."""
    start = time.perf_counter()
    trainer, evals = _train_preset("tabular_q_cliffwalking.yaml", seed, root / f"cliff_{seed}")
    policy = trainer.learners.policies(explore=False)["agent_0"]
    # Cells are row * 12 + column; the start is (3, 0), the goal (3, 11). Actions: 0 up, 1 right, 2 down, 3 left.
    path = [36] + [24 + c for c in range(12)]
    greedy = policy.action_probabilities(np.asarray(path)).argmax(axis=1).tolist()
    optimal = [0] + [1] * 11 + [2]
    curve = [{"env_steps": r["env_steps"], "greedy_return": r["eval/mean_return"]} for r in evals]
    return {"seed": seed, "curve": curve, "final_greedy_return": curve[-1]["greedy_return"],
            "greedy_actions_on_optimal_path": greedy, "optimal_actions": optimal,
            "optimal": curve[-1]["greedy_return"] == -13.0 and greedy == optimal,
            "wall_seconds": time.perf_counter() - start}


def connect_four(seed: int, root: Path) -> dict:
    """PPO vs uniform as first and as second player: greedy win rate per evaluation."""
    out = {}
    for seat, preset in (("first", "ppo_connect_four.yaml"), ("second", "ppo_connect_four_second.yaml")):
        start = time.perf_counter()
        _, evals = _train_preset(preset, seed, root / f"c4_{seat}_{seed}")
        key = next(k for k in evals[-1] if k.endswith("/win_rate"))
        curve = [{"env_steps": r["env_steps"], "win_rate": r[key]} for r in evals]
        out[seat] = {"preset": preset, "curve": curve, "final_win_rate": curve[-1]["win_rate"],
                     "best_win_rate": max(p["win_rate"] for p in curve), "wall_seconds": time.perf_counter() - start}
    return {"seed": seed, **out}


def biased_rps(seed: int) -> dict:
    """DQN against a fixed biased opponent in repeated biased RPS: greedy action per observation vs the best response."""
    import games
    from marl.collector import VectorCollector
    from marl.learners.dqn import DQN, DQNConfig

    class Fixed:
        def __init__(self, p):
            self.p = np.asarray(p)

        def action_probabilities(self, obs, legal_mask=None):
            return np.tile(self.p, (len(obs), 1))

        def act(self, obs, legal_mask=None, *, rng):
            return rng.choice(len(self.p), size=len(obs), p=self.p)

    start = time.perf_counter()
    opponent_strategy = [0.5, 0.25, 0.25]
    model = games.model("matrix/biased_rps")
    payoffs = model.deviation_payoffs([[1 / 3] * 3, opponent_strategy], 0)
    best_response = int(np.argmax(payoffs))
    make_env = lambda: games.make("matrix/biased_rps", rounds=5)  # noqa: E731
    env = make_env()
    config = DQNConfig(hidden_sizes=(32,), learning_rate=2e-3, gamma=0.5, batch_size=64, learning_starts=200,
                       train_frequency=4, target_update_interval=50, epsilon_decay_steps=1_000, buffer_size=10_000, loss="mse")
    learner = DQN(config, env.observation_space("player_0"), env.action_space("player_0"), seed=seed)
    collector = VectorCollector(make_env, 8, seed=seed)
    # Every observation the game can show: zeros in the first round, then the previous joint
    # action (our one-hot in entries 0-2, the opponent's in 3-5), ours varying slowest.
    observations = np.zeros((10, 6), np.float32)
    for row, (mine, theirs) in enumerate(itertools.product(range(3), range(3)), start=1):
        observations[row, [mine, 3 + theirs]] = 1.0
    curve = []
    for step in range(1, 1201):
        data = collector.collect({"player_0": learner.policy(True), "player_1": Fixed(opponent_strategy)}, 1)
        learner.observe(data["player_0"])
        learner.update()
        if step % 100 == 0:
            greedy = learner.policy(False).act(observations, rng=np.random.default_rng(0))
            # Expected payoff per round of the greedy actions against the fixed mixture (exact, from the model).
            expected = float(np.mean([payoffs[a] for a in greedy]))
            curve.append({"env_steps": collector.num_env_steps, "share_best_response": float(np.mean(greedy == best_response)),
                          "expected_payoff_per_round": expected})
    greedy = learner.policy(False).act(observations, rng=np.random.default_rng(0)).tolist()
    return {"seed": seed, "opponent": opponent_strategy, "payoffs_vs_opponent": [float(v) for v in payoffs],
            "best_response": best_response, "greedy_actions": greedy, "learned_best_response": greedy == [best_response] * len(greedy),
            "curve": curve, "wall_seconds": time.perf_counter() - start}


def plot(results: dict, path: Path) -> None:
    """One panel per check."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [k for k in ("cliff", "connect_four", "biased_rps") if k in results]
    figure, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.6), squeeze=False)
    for axis, name in zip(axes[0], panels):
        for run in results[name]:
            if name == "cliff":
                axis.plot([p["env_steps"] for p in run["curve"]], [p["greedy_return"] for p in run["curve"]], marker="o",
                          label=f"seed {run['seed']}")
                axis.axhline(-13, color="grey", linestyle="--", label="optimal −13")
                axis.set_ylabel("greedy return")
                axis.set_title("tabular Q, CliffWalking")
            elif name == "connect_four":
                for seat in ("first", "second"):
                    axis.plot([p["env_steps"] for p in run[seat]["curve"]], [p["win_rate"] for p in run[seat]["curve"]],
                              marker=".", label=f"{seat} player, seed {run['seed']}")
                axis.axhline(0.9, color="grey", linestyle="--", label="target 0.9")
                axis.set_ylabel("greedy win rate vs uniform")
                axis.set_title("PPO, connect four")
            else:
                axis.plot([p["env_steps"] for p in run["curve"]], [p["share_best_response"] for p in run["curve"]],
                          marker=".", label=f"seed {run['seed']}")
                axis.set_ylabel("share of observations answered with the best response")
                axis.set_title("DQN vs a fixed biased RPS player")
        axis.set_xlabel("env steps")
        axis.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=100)


def main() -> None:
    """Run the chosen checks; write bench/results/learners_small.json and .png."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", default=["cliff", "connect_four", "biased_rps"],
                        choices=["cliff", "connect_four", "biased_rps"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    args = parser.parse_args()
    torch.set_num_threads(1)
    command = "python " + " ".join(["bench/learners_small.py", *sys.argv[1:]])
    # Checks not run this time keep their earlier results (each with the command that made it).
    previous = RESULTS / "learners_small.json"
    results: dict = json.loads(previous.read_text())["results"] if previous.exists() else {}
    commands = results.setdefault("commands", {})
    with tempfile.TemporaryDirectory() as directory:
        root = Path(directory)
        for name in args.only:
            runs = []
            for seed in args.seeds:
                run = cliff(seed, root) if name == "cliff" else connect_four(seed, root) if name == "connect_four" else biased_rps(seed)
                print(name, json.dumps({k: v for k, v in run.items() if k != "curve"}), flush=True)
                runs.append(run)
            results[name] = runs
            commands[name] = command
    path = write_results("learners_small", command, args.seeds, results)
    plot(results, RESULTS / "learners_small.png")
    print(path)


if __name__ == "__main__":
    main()
