# HIRO's recipe (marl.hierarchy.hdqn, trainer hiro) on the task of hdqn_four_rooms.yaml
# (markov/four_rooms?scale=2&max_steps=200) with its five subgoals and DQN settings: each subgoal is
# held for 40 steps whether reached or not, and the meta-controller's replayed options get the
# subgoal the current controller was likeliest to pursue (the off-policy correction).
# Result: docs/benchmarks.md, "Hierarchy on four rooms"; bench/results/hierarchy_four_rooms_hiro.json.
train:
  game: markov/four_rooms?scale=2&max_steps=200
  trainer: hiro
  trainer_config:
    subgoals: [168, 316, 382, 532, 594]
    option_steps: 40
    controller:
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
  out: runs/train/hiro_four_rooms
