# PPO (A13.179) on CartPole-v1 with CleanRL's ppo.py settings: 4 envs x 128 steps per rollout,
# 4 epochs of 4 minibatches, entropy bonus 0.01, learning rate annealed to 0. No benchmark file for
# this preset: bench/ppo_cartpole.py runs its own 8-env configuration (docs/benchmarks.md, "PPO on CartPole").
train:
  game: gym/CartPole-v1
  learner: ppo
  learner_config:
    rollout_steps: 512
    num_epochs: 4
    minibatch_size: 128
    learning_rate: 2.5e-4
    lr_anneal_steps: 200000
    entropy_coef: 0.01
  num_envs: 4
  num_env_steps: 200000
  eval_every: 20000
  eval_episodes: 10
  checkpoint_every: 50000
  out: runs/train/ppo_cartpole
