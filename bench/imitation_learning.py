"""BC, GAIL and GAIfO beside the `imitation` package on CartPole and Pendulum (issue 31).

    python bench/imitation_learning.py [--tasks cartpole pendulum] [--demos 1 4 11 25] [--gail-demos N ...]
                              [--seeds 0 1 2] [--methods bc gail gaifo] [--sides marl imitation]
                              [--imitation-python PY] [--name imitation]

Protocol (Ho & Ermon 2016, Figure 1): an expert that marl trained itself — PPO on CartPole
(configs/train/ppo_cartpole.yaml, 150k env steps), SAC on Pendulum (configs/train/sac_pendulum.yaml)
— records 25 greedy episodes (`marl demos record`'s `record_from_run`); each learner imitates the
first 1, 4, 11 and 25 of them, and its greedy policy is scored on the same 50 evaluation seeds as
the expert and a uniform-random policy. The score is (R − R_random) / (R_expert − R_random): 1 is
the expert, 0 random play.

Both sides learn from the same file with the same settings:

- BC: a 64-64 tanh policy, Adam 10⁻³, minibatches of 32, entropy weight 10⁻³, the same number
  of minibatch steps (marl `BehaviourCloning.fit(steps=...)`, imitation `BC.train(n_batches=...)`).
- GAIL: the same generator on the same env steps — PPO (CartPole; sb3's defaults where marl's
  differ: no value clipping, constant learning rate) or SAC (Pendulum: an off-policy generator,
  since in exploratory runs here PPO and TRPO generators stayed near random play (−1471 at 90k, −946 at 110k env steps); sb3's SAC has one
  learning rate, 10⁻³, where marl's uses 10⁻³ for the critics and 3·10⁻⁴ for actor and
  temperature) — and a 32-32
  ReLU discriminator with Adam 10⁻³, rounds of one rollout, 4 discriminator steps per round on
  256 expert and 256 generated rows. imitation standardises the discriminator's inputs by running
  statistics, marl by the expert data's.
- GAIfO (marl only: imitation has no GAIfO trainer, though its GAIL with a reward net on (s, s′)
  would be one; not run here): GAIL with D(s, s′).

The anchor runs in its own venv (bench/imitation_learning_anchor.py says why and how to make it), in a
subprocess per run. Results: bench/results/NAME.json, rewritten after every run.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import write_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "runs" / "bench" / "imitation"
IMITATION_PYTHON = "/work/venv-imitation/bin/python"
EVAL_SEEDS = list(range(10_000, 10_050))
DEMO_EPISODES, DEMO_SEED = 25, 1000


@dataclass(frozen=True)
class Task:
    """One imitation task: the game, the expert's preset and budget, and the GAIL generator on both sides."""

    game: str
    env: str
    expert_preset: str
    expert_steps: int
    gail_steps: int
    num_envs: int
    marl_generator: tuple[str, dict[str, Any]]  # (learner, config) inside gail
    anchor_generator: dict[str, Any] = field(default_factory=dict)  # sb3 PPO or SAC keyword arguments
    anchor_algorithm: str = "ppo"
    round_rows: int = 512  # generated rows per discriminator round
    buffer_rows: int = 512  # generated rows the discriminator samples from


TASKS = {
    "cartpole": Task(
        "gym/CartPole-v1", "CartPole-v1", "ppo_cartpole", 150_000, gail_steps=60_000, num_envs=4,
        marl_generator=("ppo", {"rollout_steps": 512, "num_epochs": 4, "minibatch_size": 128, "learning_rate": 2.5e-4,
                                "entropy_coef": 0.01, "clip_value_loss": False}),
        anchor_generator={"n_steps": 128, "batch_size": 128, "n_epochs": 4, "learning_rate": 2.5e-4, "ent_coef": 0.01},
        round_rows=512),
    "pendulum": Task(
        "gym/Pendulum-v1", "Pendulum-v1", "sac_pendulum", 20_000, gail_steps=15_000, num_envs=1,
        marl_generator=("sac", {"buffer_size": 100_000, "learning_starts": 1000, "critic_learning_rate": 1e-3}),
        anchor_generator={"buffer_size": 100_000, "learning_starts": 1000, "learning_rate": 1e-3},
        anchor_algorithm="sac", round_rows=1000, buffer_rows=10_000),
}
BC = {"steps": 3000, "batch_size": 32, "learning_rate": 1e-3, "ent_weight": 1e-3}
GAIL = {"batch_size": 256, "disc_updates": 4, "disc_hidden_sizes": [32, 32], "disc_learning_rate": 1e-3}


def expert_demonstrations(name: str, task: Task) -> tuple[Path, str]:
    """The task's expert run (trained here once) and its demonstrations file."""
    from marl.config import load_train_config
    from marl.imitation.demonstrations import record_from_run, save_demonstrations
    from marl.train import train

    run = WORK / f"expert_{name}"
    if not (run / "summary.json").exists():
        config = load_train_config(ROOT / "configs" / "train" / f"{task.expert_preset}.yaml",
                                   [f"num_env_steps={task.expert_steps}", "seed=0"])
        train(config, run, progress=False)
    path = WORK / f"{name}_demos.npz"
    if not path.exists():
        save_demonstrations(path, record_from_run(run, episodes=DEMO_EPISODES, seed=DEMO_SEED))
    return path, str(run)


def scores(returns: list[float], expert: float, random: float) -> float:
    """The mean return on the 50 evaluation seeds, scaled so that random play is 0 and the expert 1."""
    return (float(np.mean(returns)) - random) / (expert - random)


def marl_bc(task: Task, demos: Any, episodes: int, seed: int) -> dict[str, Any]:
    """marl's BC on the first `episodes` episodes: greedy returns on the evaluation seeds."""
    import games
    from marl.imitation.bc import BCConfig, BehaviourCloning

    env = games.make(task.game)
    start = time.perf_counter()
    bc = BehaviourCloning(BCConfig(episodes=episodes, batch_size=BC["batch_size"], learning_rate=BC["learning_rate"],
                                   entropy_coef=BC["ent_weight"]), env.observation_space("agent_0"),
                          env.action_space("agent_0"), seed, demonstrations=demos)
    bc.fit(steps=BC["steps"])
    seconds = time.perf_counter() - start
    return {"returns": evaluate(bc.policy(explore=False), task), "train_seconds": seconds}


def marl_adversarial(task: Task, path: Path, episodes: int, seed: int, learner: str) -> dict[str, Any]:
    """marl's GAIL or GAIfO through `marl train`: greedy returns of the final policy on the evaluation seeds."""
    from marl.config import train_config_from_dict
    from marl.train import load_policies, train

    inner, inner_config = task.marl_generator
    config = train_config_from_dict({"train": {
        "game": task.game, "learner": learner, "num_envs": task.num_envs, "num_env_steps": task.gail_steps,
        "eval_every": 0, "seed": seed, "learner_config": {
            "demonstrations": str(path), "episodes": episodes, "inner": inner, "inner_config": inner_config,
            "batch_size": GAIL["batch_size"], "disc_updates": GAIL["disc_updates"],
            "hidden_sizes": GAIL["disc_hidden_sizes"], "learning_rate": GAIL["disc_learning_rate"],
            "round_rows": task.round_rows, "buffer_rows": task.buffer_rows}}})
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        train(config, Path(out) / "run", progress=False)
        seconds = time.perf_counter() - start
        policy = load_policies(Path(out) / "run").policies["agent_0"]
    return {"returns": evaluate(policy, task), "train_seconds": seconds}


def evaluate(policy: Any, task: Task) -> list[float]:
    """Greedy returns, one episode per evaluation seed (episode k resets with EVAL_SEEDS[k], as the anchor's do)."""
    import games
    from marl.play import play_episodes

    stats = play_episodes(games.make(task.game), {"agent_0": policy}, episodes=len(EVAL_SEEDS), seed=EVAL_SEEDS[0])
    return [float(r) for r in stats.returns["agent_0"]]


def anchor(task: Task, path: Path, episodes: int, seed: int, method: str, python: str) -> dict[str, Any]:
    """The imitation package's BC or GAIL in its venv (bench/imitation_learning_anchor.py)."""
    gail = {**GAIL, "steps": task.gail_steps, "num_envs": task.num_envs, "round_rows": task.round_rows,
            "buffer_rows": task.buffer_rows,
            "algorithm": task.anchor_algorithm, "generator": task.anchor_generator}
    spec = {"env": task.env, "demonstrations": str(path), "episodes": episodes, "seed": seed, "method": method,
            "hidden_sizes": [64, 64], "bc": BC, "gail": gail, "eval_seeds": EVAL_SEEDS}
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    done = subprocess.run([python, str(ROOT / "bench" / "imitation_learning_anchor.py"), json.dumps(spec)], capture_output=True,
                          text=True, env=env, cwd=tempfile.gettempdir())
    if done.returncode != 0:
        raise RuntimeError(f"imitation worker failed ({done.returncode}):\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Median, range and the 95% t-interval of the mean of the seeds' scores."""
    values = [r["score"] for r in runs]
    mean = statistics.fmean(values)
    half = 0.0
    if len(values) > 1:
        from scipy import stats

        half = float(stats.t.ppf(0.975, len(values) - 1) * statistics.stdev(values) / np.sqrt(len(values)))
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "mean": mean,
            "ci95": [mean - half, mean + half], "per_seed": {str(r["seed"]): r["score"] for r in runs}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", choices=sorted(TASKS), default=["cartpole", "pendulum"])
    parser.add_argument("--demos", nargs="+", type=int, default=[1, 4, 11, 25])
    parser.add_argument("--gail-demos", nargs="+", type=int, help="demonstration counts for gail / gaifo (default --demos)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--methods", nargs="+", choices=("bc", "gail", "gaifo"), default=["bc", "gail", "gaifo"])
    parser.add_argument("--sides", nargs="+", choices=("marl", "imitation"), default=["marl", "imitation"])
    parser.add_argument("--imitation-python", default=IMITATION_PYTHON)
    parser.add_argument("--name", default="imitation")
    args = parser.parse_args()

    import torch

    from marl.imitation.demonstrations import load_demonstrations
    from marl.play import UniformRandomPolicy

    torch.set_num_threads(1)
    WORK.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"protocol": {"eval_seeds": [EVAL_SEEDS[0], EVAL_SEEDS[-1]], "bc": BC, "gail": GAIL,
                                            "demo_episodes": DEMO_EPISODES, "demo_seed": DEMO_SEED}, "tasks": {}}
    command = "python bench/imitation_learning.py " + " ".join(sys.argv[1:])
    for name in args.tasks:
        task = TASKS[name]
        path, expert_run = expert_demonstrations(name, task)
        demos = load_demonstrations(path)
        from marl.train import load_policies

        import games

        expert = float(np.mean(evaluate(load_policies(expert_run).policies["agent_0"], task)))
        random = float(np.mean(evaluate(UniformRandomPolicy(games.make(task.game).action_space("agent_0")), task)))
        entry = results["tasks"][name] = {
            "game": task.game, "expert_run": expert_run, "expert_return": expert, "random_return": random,
            "demonstration_returns": demos.episode_returns().tolist(), "gail_env_steps": task.gail_steps,
            "generator": {"marl": task.marl_generator, "imitation": [task.anchor_algorithm, task.anchor_generator]},
            "runs": {}, "summary": {}}
        print(f"{name}: expert {expert:.1f}, random {random:.1f}", flush=True)
        for method in args.methods:
            for side in args.sides:
                if side == "imitation" and method == "gaifo":
                    continue
                key = f"{side}_{method}"
                for episodes in (args.demos if method == "bc" or not args.gail_demos else args.gail_demos):
                    runs = []
                    for seed in args.seeds:
                        if side == "marl":
                            run = (marl_bc(task, demos, episodes, seed) if method == "bc"
                                   else marl_adversarial(task, path, episodes, seed, method))
                        else:
                            run = anchor(task, path, episodes, seed, method, args.imitation_python)
                        run.update(seed=seed, score=scores(run["returns"], expert, random),
                                   mean_return=float(np.mean(run["returns"])))
                        runs.append(run)
                        print(f"{name} {key} {episodes} episodes seed {seed}: return {run['mean_return']:.1f}, "
                              f"score {run['score']:.3f} ({run['train_seconds']:.0f} s)", flush=True)
                        entry["runs"].setdefault(key, {})[str(episodes)] = runs
                        write_results(args.name, command, args.seeds, results)
                    entry["summary"].setdefault(key, {})[str(episodes)] = summary(runs)
                    write_results(args.name, command, args.seeds, results)


if __name__ == "__main__":
    main()
