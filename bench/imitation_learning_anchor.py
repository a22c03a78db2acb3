"""The `imitation` package's BC and GAIL on a marl demonstrations file: the anchor side of bench/imitation_learning.py.

    IMITATION_PYTHON bench/imitation_learning_anchor.py SPEC_JSON

It runs in a venv of its own (imitation 1.0.1 pins gymnasium 0.29 and stable-baselines3 2.2,
which marl's venv does not hold; `python3.11 -m venv DIR && DIR/bin/pip install imitation==1.0.1`)
and imports no marl: the demonstrations file is read with numpy (``allow_pickle=False``).
SPEC holds the task, the file, the number of episodes, the seed, the method and its settings
(bench/imitation_learning.py's `anchor_spec`); the last line printed is a JSON object with the greedy
returns on the evaluation seeds and the wall time.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def demonstrations(path: str, episodes: int):
    """The first `episodes` recorded episodes as imitation's flat Transitions."""
    from imitation.data.types import Transitions

    with np.load(path, allow_pickle=False) as archive:
        columns = {name: archive[name] for name in ("obs", "actions", "next_obs", "terminated", "truncated", "episode")}
    keep = np.isin(columns["episode"], np.unique(columns["episode"])[:episodes])
    dones = (columns["terminated"] | columns["truncated"])[keep]
    return Transitions(obs=columns["obs"][keep].astype(np.float32), acts=columns["actions"][keep],
                       infos=np.array([{}] * int(keep.sum())), next_obs=columns["next_obs"][keep].astype(np.float32),
                       dones=dones.astype(bool))


def greedy_returns(policy, env_id: str, seeds: list[int]) -> list[float]:
    """Undiscounted returns of the deterministic policy, one episode per seed."""
    import gymnasium as gym

    env = gym.make(env_id)
    returns = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns


def run(spec: dict) -> dict:
    """BC or GAIL as SPEC says, then its greedy returns."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.set_num_threads(1)
    rng = np.random.default_rng(spec["seed"])
    data = demonstrations(spec["demonstrations"], spec["episodes"])
    env = gym.make(spec["env"])
    net = dict(net_arch=list(spec["hidden_sizes"]), activation_fn=torch.nn.Tanh)
    start = time.perf_counter()
    if spec["method"] == "bc":
        from imitation.algorithms import bc

        policy = ActorCriticPolicy(env.observation_space, env.action_space, lambda _: spec["bc"]["learning_rate"], **net)
        trainer = bc.BC(observation_space=env.observation_space, action_space=env.action_space, demonstrations=data,
                        rng=rng, policy=policy, batch_size=spec["bc"]["batch_size"], ent_weight=spec["bc"]["ent_weight"],
                        l2_weight=0.0)
        torch.manual_seed(spec["seed"])
        trainer.train(n_batches=spec["bc"]["steps"], progress_bar=False, log_interval=10**9)
        policy = trainer.policy
    elif spec["method"] == "gail":
        from imitation.algorithms.adversarial.gail import GAIL
        from imitation.data.wrappers import RolloutInfoWrapper
        from imitation.rewards.reward_nets import BasicRewardNet
        from imitation.util.networks import RunningNorm

        g = spec["gail"]
        venv = DummyVecEnv([lambda: RolloutInfoWrapper(gym.make(spec["env"])) for _ in range(g["num_envs"])])
        venv.seed(spec["seed"])
        if g["algorithm"] == "ppo":
            learner = PPO("MlpPolicy", venv, seed=spec["seed"], policy_kwargs=net, verbose=0, **g["generator"])
            round_rows = None  # one PPO rollout (n_steps × envs)
        else:
            learner = SAC("MlpPolicy", venv, seed=spec["seed"], verbose=0, **g["generator"])
            round_rows = g["round_rows"]
        reward_net = BasicRewardNet(venv.observation_space, venv.action_space, normalize_input_layer=RunningNorm,
                                    hid_sizes=tuple(g["disc_hidden_sizes"]))
        trainer = GAIL(demonstrations=data, demo_batch_size=g["batch_size"], gen_train_timesteps=round_rows,
                       gen_replay_buffer_capacity=g["buffer_rows"], n_disc_updates_per_round=g["disc_updates"],
                       venv=venv, gen_algo=learner, reward_net=reward_net, allow_variable_horizon=True,
                       disc_opt_kwargs={"lr": g["disc_learning_rate"]})
        trainer.train(g["steps"])
        policy = learner.policy
    else:
        raise ValueError(f"unknown method {spec['method']!r}")
    seconds = time.perf_counter() - start
    import imitation

    return {"returns": greedy_returns(policy, spec["env"], spec["eval_seeds"]), "train_seconds": seconds,
            "versions": {"imitation": imitation.__version__, "gymnasium": gym.__version__}}


if __name__ == "__main__":
    print(json.dumps(run(json.loads(sys.argv[1]))))
