"""Recurrent PPO on partially observed games, beside feed-forward PPO with the same budget and sb3-contrib's RecurrentPPO.

    python bench/recurrent_ppo.py cartpole [--seeds 0 1 2]
    python bench/recurrent_ppo.py switch [--seeds 0 1 2]

``cartpole``: masked-velocity CartPole (cart position and pole angle only). Per seed, in one run:
marl's ``recurrent_ppo_masked_cartpole`` and ``ppo_masked_cartpole`` presets through ``marl train``
(`presets.run`: the trainer's greedy evaluation of 20 episodes every 10k env steps), and
sb3-contrib's RecurrentPPO with rl-baselines3-zoo's CartPoleNoVel-v1 settings (the anchor; its
observations normalised by VecNormalize as the zoo does, the clip range annealed) on the same
environment (gymnasium's CartPole-v1 through marl's `KeepObservation`), evaluated greedily with its
LSTM state on 20 episodes every 10k env steps. ``switch``: DIAL's switch riddle with 3 prisoners,
``recurrent_ppo_switch3`` against ``ppo_switch3`` (one learner shared by the prisoners; returns are
the trainer's greedy evaluation of 500 episodes; the omniscient teller's value is 0.7407).

Per run: the evaluation curve, the first evaluation at or above the target, the final and best
evaluation, the wall time (one torch thread); per method, medians and full ranges over the seeds.
Writes bench/results/recurrent_ppo_masked_cartpole.json or recurrent_ppo_switch3.json, rewritten
after every run.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import write_results  # noqa: E402
from presets import run as run_preset  # noqa: E402

torch.set_num_threads(1)

NUM_ENV_STEPS = 100_000
EVAL_EVERY = 10_000
EVAL_EPISODES = 20
CARTPOLE_TARGET = 475.0
SWITCH_TARGET = 0.7  # of the oracle's 0.7407


def masked_cartpole() -> Any:
    """gymnasium's CartPole-v1 with the velocities dropped, exactly as marl's ``?mask_velocity=true``."""
    import gymnasium

    from games.gym_env import VELOCITY_FREE, KeepObservation

    return KeepObservation(gymnasium.make("CartPole-v1"), VELOCITY_FREE["CartPole-v1"])


def sb3_recurrent_returns(model: Any, normalizer: Any, episodes: int, seed: int) -> list[float]:
    """Greedy returns of `episodes` masked-CartPole episodes (seeds ``seed + i``) played by a RecurrentPPO with its LSTM state."""
    env = masked_cartpole()
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        state, start, total, done = None, np.ones(1, dtype=bool), 0.0, False
        while not done:
            action, state = model.predict(normalizer.normalize_obs(obs[None]), state=state, episode_start=start,
                                          deterministic=True)
            start = np.zeros(1, dtype=bool)
            obs, reward, terminated, truncated, _ = env.step(int(action[0]))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns


def sb3_run(seed: int) -> dict[str, Any]:
    """sb3-contrib RecurrentPPO with the zoo's CartPoleNoVel-v1 hyperparameters; its greedy curve every EVAL_EVERY steps."""
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    venv = VecNormalize(make_vec_env(masked_cartpole, n_envs=8, seed=seed), norm_obs=True, norm_reward=False)
    model = RecurrentPPO(
        "MlpLstmPolicy", venv, n_steps=32, batch_size=256, n_epochs=20, gamma=0.98, gae_lambda=0.8, ent_coef=0.0,
        learning_rate=lambda progress: 1e-3 * progress, clip_range=lambda progress: 0.2 * progress, seed=seed,
        policy_kwargs=dict(ortho_init=False, activation_fn=torch.nn.ReLU, lstm_hidden_size=64, enable_critic_lstm=True,
                           net_arch=dict(pi=[64], vf=[64])),
    )
    curve: list[dict[str, Any]] = []
    eval_seconds = [0.0]

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= EVAL_EVERY * (len(curve) + 1):
                start = time.perf_counter()
                returns = sb3_recurrent_returns(self.model, venv, EVAL_EPISODES, 10_000 * (seed + 1) + len(curve) * 100)
                eval_seconds[0] += time.perf_counter() - start
                curve.append({"env_steps": int(self.num_timesteps), "mean_return": float(np.mean(returns))})
            return True

    start = time.perf_counter()
    model.learn(NUM_ENV_STEPS, callback=Evaluate())
    wall = time.perf_counter() - start
    return summarise_curve(curve, CARTPOLE_TARGET, wall, eval_seconds[0])


def summarise_curve(curve: list[dict[str, Any]], target: float, wall: float, eval_s: float) -> dict[str, Any]:
    """The fields `presets.run` reports, for a curve measured here."""
    means = [p["mean_return"] for p in curve]
    reached = [p["env_steps"] for p in curve if p["mean_return"] >= target]
    return {"curve": curve, "final_mean_return": means[-1] if means else None,
            "best_mean_return": max(means) if means else None, "wall_s": round(wall, 1), "eval_s": round(eval_s, 1),
            "env_steps_to_target": reached[0] if reached else None,
            "reached_target": bool(means and means[-1] >= target)}


def summary(per_method: dict[str, dict[str, dict[str, Any]]]) -> dict[str, Any]:
    """Per method: final median and range, seeds whose final evaluation reached the target, steps to the target."""
    out = {}
    for name, runs in per_method.items():
        finals = [r["final_mean_return"] for r in runs.values() if r["final_mean_return"] is not None]
        if not finals:
            continue
        bests = [r["best_mean_return"] for r in runs.values()]
        out[name] = {"final_median": float(np.median(finals)), "final_range": [min(finals), max(finals)],
                     "best_median": float(np.median(bests)), "best_range": [min(bests), max(bests)],
                     "seeds_final_at_target": sum(r["reached_target"] for r in runs.values()),
                     "env_steps_to_target": [r["env_steps_to_target"] for r in runs.values()],
                     "wall_s": [r["wall_s"] for r in runs.values()], "seeds_run": len(runs)}
    return out


def main(argv: list[str] | None = None) -> int:
    """Every method on every seed, one seed at a time; the JSON after each run."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", choices=("cartpole", "switch"))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args(argv)
    command = "python bench/recurrent_ppo.py " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    if args.task == "cartpole":
        name, target = "recurrent_ppo_masked_cartpole", CARTPOLE_TARGET
        methods = {"marl_recurrent_ppo": "recurrent_ppo_masked_cartpole", "marl_ppo": "ppo_masked_cartpole",
                   "sb3_contrib_recurrent_ppo": None}
    else:
        name, target = "recurrent_ppo_switch3", SWITCH_TARGET
        methods = {"marl_recurrent_ppo": "recurrent_ppo_switch3", "marl_ppo": "ppo_switch3"}
    per_method: dict[str, dict[str, dict[str, Any]]] = {m: {} for m in methods}
    for seed in args.seeds:
        for method, preset in methods.items():
            result = sb3_run(seed) if preset is None else run_preset(preset, seed, None, target)
            per_method[method][str(seed)] = result
            print(f"{method} seed {seed}: final {result['final_mean_return']}, best {result['best_mean_return']}, "
                  f"target at {result['env_steps_to_target']}, {result['wall_s']} s", flush=True)
            write_results(name, command.strip(), list(args.seeds),
                          {"target": target, "presets": methods, "per_method": per_method, "summary": summary(per_method)})
    print(json.dumps(summary(per_method), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
