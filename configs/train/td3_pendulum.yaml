# TD3 (A13.185) on Pendulum-v1: clipped double-Q, delayed actor updates, target smoothing; after
# CleanRL's td3_continuous_action with a 100k replay and learning rates of 1e-3.
# Related result (128x128 networks): docs/benchmarks.md, "SAC, TD3 and DDPG on Pendulum";
#   bench/results/continuous_pendulum.json.
train:
  game: gym/Pendulum-v1
  learner: td3
  learner_config:
    buffer_size: 100000
    learning_starts: 1000
    actor_learning_rate: 1.0e-3
    critic_learning_rate: 1.0e-3
  num_env_steps: 20000
  eval_every: 2000
  eval_episodes: 5
  checkpoint_every: 5000
  out: runs/train/td3_pendulum
