# DQN without hindsight replay on HER's bit flipping (goals/bit_flipping?n=N), the baseline of
# dqn_her_bit_flipping.yaml: the same network, optimiser, targets, exploration and budget. With
# -1 on every step until the goal, it learns only from the rare episodes random flips solve.
# Result: docs/benchmarks.md, "HER on bit flipping"; bench/results/her_bit_flipping.json.
train:
  game: goals/bit_flipping?n=10
  learner: dqn
  learner_config:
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
  out: runs/train/dqn_bit_flipping
