# PPO (A13.179) on MiniGrid DoorKey-6x6 (the minigrid extra): find the key, unlock the door, reach
# the goal; the only reward is at the goal (1 - 0.9 x steps / 360) and the layout is drawn at every
# reset. The observation is the agent's 7x7x3 view flattened to 147 floats in [0, 1]
# (games/minigrid_env.py), into two 64-unit tanh MLPs. 8 envs x 128 steps per rollout, 4 epochs of
# 4 minibatches, Adam 5e-4, entropy bonus 0.01, gamma 0.99, GAE lambda 0.95; 250k env steps, 20
# greedy evaluation episodes every 25k.
# Its intrinsic-reward counterpart is configs/train/ppo_rnd_minigrid_doorkey.yaml: this PPO wrapped by RND.
# Result: docs/benchmarks.md, "PPO and PPO + RND on MiniGrid DoorKey"; bench/results/minigrid_rnd.json (bench/minigrid_rnd.py).
train:
  game: gym/MiniGrid-DoorKey-6x6-v0
  learner: ppo
  learner_config:
    rollout_steps: 1024          # env steps: 8 envs x 128
    num_epochs: 4
    minibatch_size: 256
    learning_rate: 5.0e-4
    entropy_coef: 0.01
    gamma: 0.99
    gae_lambda: 0.95
  num_envs: 8
  num_env_steps: 250000
  eval_every: 25000
  eval_episodes: 20
  checkpoint_every: 50000
  out: runs/train/ppo_minigrid_doorkey
