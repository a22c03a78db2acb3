# Flat DQN on markov/four_rooms?scale=2&max_steps=200, the baseline of hdqn_four_rooms.yaml: its
# controller's DQN settings (one 64-unit layer, gamma 0.95, epsilon 1 -> 0.1 over 30k steps) and steps.
# Result: docs/benchmarks.md, "Hierarchy on four rooms"; bench/results/hierarchy_four_rooms.json.
train:
  game: markov/four_rooms?scale=2&max_steps=200
  learner: dqn
  learner_config:
    hidden_sizes: [64]
    learning_starts: 500
    train_frequency: 2
    epsilon_decay_steps: 30000
    epsilon_end: 0.1
    target_update_interval: 500
    gamma: 0.95
  num_env_steps: 150000
  eval_every: 10000
  eval_episodes: 5
  checkpoint_every: 50000
  out: runs/train/dqn_four_rooms
