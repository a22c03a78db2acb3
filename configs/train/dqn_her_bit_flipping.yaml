# DQN with hindsight experience replay (marl.learners.her, strategy "future", k = 4) on HER's bit
# flipping (goals/bit_flipping?n=N: flip N bits into a goal pattern, -1 a step until then), with
# settings near the paper's (Andrychowicz et al. 2017): a 256-unit network, Adam 1e-3, gamma 0.98,
# Polyak target updates (tau 0.05), minibatches of 128, a gradient step every env step. dqn_bit_flipping.yaml
# is the same DQN without HER. Result: docs/benchmarks.md, "HER on bit flipping"; bench/results/her_bit_flipping.json.
train:
  game: goals/bit_flipping?n=10
  learner: her
  learner_config:
    inner: dqn
    strategy: future
    k: 4
    inner_config:
      hidden_sizes: [256]
      learning_rate: 1.0e-3
      gamma: 0.98
      buffer_size: 200000
      batch_size: 128
      learning_starts: 1000
      train_frequency: 1
      target_update_interval: 1
      tau: 0.05
      epsilon_start: 0.5
      epsilon_end: 0.05
      epsilon_decay_steps: 20000
      double: true
  num_envs: 4
  num_env_steps: 100000
  eval_every: 10000
  eval_episodes: 100
  checkpoint_every: 50000
  out: runs/train/dqn_her_bit_flipping
