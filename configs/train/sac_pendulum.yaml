# SAC (A13.193) on Pendulum-v1 with an auto-tuned temperature, after CleanRL's sac_continuous_action
# (critic learning rate 1e-3), with a 100k replay and 1000 uniform-random steps first.
# Related result (128x128 networks): docs/benchmarks.md, "SAC, TD3 and DDPG on Pendulum";
#   bench/results/continuous_pendulum.json.
train:
  game: gym/Pendulum-v1
  learner: sac
  learner_config:
    buffer_size: 100000
    learning_starts: 1000
    critic_learning_rate: 1.0e-3
  num_env_steps: 20000
  eval_every: 2000
  eval_episodes: 5
  checkpoint_every: 5000
  out: runs/train/sac_pendulum
