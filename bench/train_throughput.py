"""End-to-end PPO training throughput on mpe/simple_spread: marl's IPPO beside RLlib 2.60 PPO and the raw env.

Every side in one run, interleaved over `--repeats` rounds, with one torch thread:

* raw: mpe2 ``simple_spread_v3.parallel_env(N=3, max_cycles=25)`` stepped with uniform random
  actions (no learning); and ``raw_marl_env``, the same scenario as marl's registry serves it
  (`games.mpe_parallel.MPEParallelEnv`: mpe2's raw env without PettingZoo's wrappers).
* marl: ``configs/train/ippo_simple_spread.yaml`` with 5 epochs and 64x64 set here (one shared PPO policy, agent id appended,
  8 env copies, 2400 agent transitions = 800 env steps per update, 5 epochs x 4 minibatches of 600,
  64x64 tanh MLPs), run by `marl.train.Trainer` with evaluation and checkpoints off.
* RLlib 2.60, new API stack: PPO with one shared module for the three agents
  (``ParallelPettingZooEnv``), ``train_batch_size_per_learner=800`` (RLlib counts it in env steps:
  2400 agent transitions, as marl's rollout), ``minibatch_size=600``,
  ``num_epochs=5``, 64x64 tanh, local env runner and learner (``num_env_runners=0``,
  ``num_learners=0``), on a local Ray with 2 CPUs; once on mpe2's env (what an RLlib user runs)
  and once (``rllib_marl_env``) on marl's wrapper-free env; and ``rllib_default_runners``: PPO's
  default two remote env runners instead of the local one, on mpe2's env.

Env steps are parallel steps of one env copy (each moves all three agents), for all three.
"First update" is the wall time from the start of building (marl: `Trainer.create`; RLlib:
`build_algo`) to the end of the first training update. RLlib reports both env and agent steps;
the JSON keeps both.

    python bench/train_throughput.py [--marl-steps 40000] [--rllib-iterations 6] [--raw-seconds 10] [--repeats 3]
    python bench/train_throughput.py --sides raw marl --marl-steps 1600 --raw-seconds 1 --repeats 1 --dry-run  # smoke

``--sides`` runs some of the sides only (the ratios between absent sides are left out);
``--dry-run`` prints the results instead of writing ``bench/results/train_throughput.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.common import write_results  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SIDES = ("raw", "marl", "rllib", "raw_marl_env", "rllib_marl_env", "rllib_default_runners")


def make_env(kind: str):
    """simple_spread as mpe2 serves it (``"mpe2"``) or as marl's game registry does (``"marl"``:
    the same raw scenario behind `games.mpe_parallel.MPEParallelEnv`, without PettingZoo's wrappers)."""
    if kind == "mpe2":
        from mpe2 import simple_spread_v3

        return simple_spread_v3.parallel_env(N=3, max_cycles=25)
    from games.mpe import make_mpe

    return make_mpe("simple_spread", {"N": 3, "max_cycles": 25})


def raw(seconds: float, seed: int, kind: str = "mpe2") -> dict:
    """Random-action env steps per second of the env without learning."""
    import numpy as np

    env = make_env(kind)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        actions = {a: int(rng.integers(5)) for a in env.agents}
        _, _, terminations, truncations, _ = env.step(actions)
        steps += 1
        if not env.agents:
            env.reset(seed=int(rng.integers(2**31)))
    return {"env_steps": steps, "seconds": time.perf_counter() - start,
            "env_steps_per_second": steps / (time.perf_counter() - start)}


def ours(steps: int, seed: int) -> dict:
    """marl's IPPO preset for `steps` env steps: throughput and time to the first update."""
    from marl.config import train_config_from_dict
    from marl.schema import apply_overrides, load_yaml, parse_overrides
    from marl.train import Trainer

    data = load_yaml(ROOT / "configs/train/ippo_simple_spread.yaml")
    # The batch and network RLlib gets below (the preset itself trains with 10 epochs, 128x128, gamma 0.95, annealing).
    overrides = [f"num_env_steps={steps}", "eval_every=0", "eval_episodes=0", "checkpoint_every=0",
                 "log_every=800", f"seed={seed}", "learner_config.num_epochs=5", "learner_config.hidden_sizes=[64, 64]",
                 # RLlib's gamma and a constant learning rate, as the RLlib side below runs.
                 "learner_config.gamma=0.99", "learner_config.lr_anneal_steps=null"]
    config = train_config_from_dict(apply_overrides(data, parse_overrides(overrides)))
    with tempfile.TemporaryDirectory() as directory:
        start = time.perf_counter()
        trainer = Trainer.create(config, Path(directory) / "run")
        built = time.perf_counter() - start
        trainer.run(progress=False)
        total = time.perf_counter() - start
        rows = [json.loads(line) for line in (Path(directory) / "run" / "metrics.jsonl").read_text().splitlines()]
    first = next(r for r in rows if any(k.startswith("losses/") for k in r))
    return {"env_steps": trainer.env_steps, "seconds": total, "build_seconds": built,
            "env_steps_per_second": trainer.env_steps / total,
            "first_update_seconds": built + first["wall_time"], "first_update_env_steps": first["env_steps"]}


def rllib(iterations: int, seed: int, kind: str = "mpe2", env_runners: int = 0) -> dict:
    """RLlib PPO, shared module, same batch sizes and network: throughput per iteration and time to the first.

    `kind` picks the env RLlib wraps (see `make_env`); `env_runners` 0 samples in the driver
    (the fastest set-up on 2 cores), 2 is PPO's default (two remote env-runner actors)."""
    import ray
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
    from ray.tune.registry import register_env

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    try:
        register_env("marl_bench_spread", lambda _: ParallelPettingZooEnv(make_env(kind)))
        config = (
            PPOConfig()
            .environment("marl_bench_spread")
            .framework("torch")
            .env_runners(num_env_runners=env_runners, num_envs_per_env_runner=1)
            .learners(num_learners=0)
            .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, *args, **kwargs: "shared")
            # RLlib counts the train batch in env steps (800 x 3 agents = marl's 2400 agent transitions)
            # and minibatches in agent steps.
            .training(train_batch_size_per_learner=800, minibatch_size=600, num_epochs=5, lr=7e-4,
                      entropy_coeff=0.01, gamma=0.99, lambda_=0.95)
            .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[64, 64], fcnet_activation="tanh"))
            .debugging(seed=seed)
        )
        start = time.perf_counter()
        algo = config.build_algo()
        built = time.perf_counter() - start
        marks = []
        for _ in range(iterations):
            result = algo.train()
            runners = result.get("env_runners", {})
            marks.append({"time": time.perf_counter() - start,
                          "env_steps": int(runners.get("num_env_steps_sampled_lifetime", 0)),
                          "agent_steps": int(sum(runners.get("num_agent_steps_sampled_lifetime", {}).values())
                                             if isinstance(runners.get("num_agent_steps_sampled_lifetime"), dict)
                                             else runners.get("num_agent_steps_sampled_lifetime", 0))})
        algo.stop()
    finally:
        ray.shutdown()
    total = marks[-1]["time"]
    # Steady state: iterations after the first (which includes warm-up) per second.
    steady = [(b["env_steps"] - a["env_steps"]) / (b["time"] - a["time"]) for a, b in zip(marks, marks[1:])]
    return {"iterations": marks, "build_seconds": built, "first_update_seconds": marks[0]["time"],
            "env_steps": marks[-1]["env_steps"], "seconds": total,
            "env_steps_per_second": marks[-1]["env_steps"] / total,
            "steady_env_steps_per_second_median": statistics.median(steady) if steady else None}


def main() -> None:
    """Run every side `--repeats` times and write bench/results/train_throughput.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--marl-steps", type=int, default=40_000)
    parser.add_argument("--rllib-iterations", type=int, default=6)
    parser.add_argument("--raw-seconds", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sides", nargs="+", choices=SIDES, default=list(SIDES), help="which sides to run (default: all)")
    parser.add_argument("--dry-run", action="store_true", help="print the results; write no results file")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    # Every side runs `--repeats` times, interleaved (raw, marl, RLlib, raw, marl, ...), so that a
    # slow patch of the shared machine hits all of them; the ratios are of the medians.
    sides = {
        "raw": lambda: raw(args.raw_seconds, args.seed),
        "marl": lambda: ours(args.marl_steps, args.seed),
        "rllib": lambda: rllib(args.rllib_iterations, args.seed),
        # The same measurements with marl's wrapper-free env under RLlib too, so that the ratio
        # is not read as the env adapter's doing alone.
        "raw_marl_env": lambda: raw(args.raw_seconds, args.seed, "marl"),
        "rllib_marl_env": lambda: rllib(args.rllib_iterations, args.seed, "marl"),
        # PPO's default sampling set-up: two remote env runners (the set-up behind the quoted
        # 170-200 env-steps/s for RLlib PPO, there with RLlib's default batch and network as well).
        "rllib_default_runners": lambda: rllib(args.rllib_iterations, args.seed, "mpe2", env_runners=2),
    }
    sides = {name: side for name, side in sides.items() if name in args.sides}
    runs: dict[str, list[dict]] = {name: [] for name in sides}
    for repeat in range(args.repeats):
        for name, side in sides.items():
            runs[name].append(side())
            print(repeat, name, {k: v for k, v in runs[name][-1].items() if k != "iterations"}, flush=True)
    results = summarize(runs)
    results = {"repeats": args.repeats, "runs": runs, **results}
    if args.dry_run:
        print(json.dumps({k: v for k, v in results.items() if k != "runs"}, indent=2))
        return
    path = write_results("train_throughput", "python " + " ".join(sys.argv), [args.seed], results)
    print(json.dumps(results["ratios"], indent=2), f"\nwrote {path}")


def summarize(runs: dict[str, list[dict]]) -> dict:
    """Medians per side and the ratios between the sides that ran."""
    median = {name: statistics.median(r["env_steps_per_second"] for r in rs) for name, rs in runs.items()}
    out: dict = {"median_env_steps_per_second": median}
    out["median_first_update_seconds"] = {
        name: statistics.median(r["first_update_seconds"] for r in runs[name])
        for name in ("marl", "rllib", "rllib_marl_env", "rllib_default_runners") if name in runs}
    steady = (statistics.median(r["steady_env_steps_per_second_median"] for r in runs["rllib"])
              if "rllib" in runs else None)
    ratios: dict = {}
    for key, (a, b) in (("marl_over_rllib", ("marl", "rllib")), ("marl_over_rllib_steady", ("marl", "steady")),
                        ("marl_over_raw", ("marl", "raw")), ("rllib_over_raw", ("rllib", "raw")),
                        ("marl_over_rllib_marl_env", ("marl", "rllib_marl_env")),
                        ("marl_over_raw_marl_env", ("marl", "raw_marl_env")),
                        ("marl_over_rllib_default_runners", ("marl", "rllib_default_runners"))):
        denominator = steady if b == "steady" else median.get(b)
        if a in median and denominator is not None:
            ratios[key] = median[a] / denominator
    if "marl" in runs and "rllib" in runs:
        ratios["per_repeat_marl_over_rllib"] = [m["env_steps_per_second"] / r["env_steps_per_second"]
                                                for m, r in zip(runs["marl"], runs["rllib"])]
    out["ratios"] = ratios
    return out


if __name__ == "__main__":
    main()
