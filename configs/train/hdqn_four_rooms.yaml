# h-DQN (marl.hierarchy.hdqn) on four rooms at twice the resolution (markov/four_rooms?scale=2: 26x26,
# hallways two cells wide, +1 at the far 2x2 corner, 40 steps at best, 200 steps an episode, in which
# a random walk arrives 0.04% of the time). The meta-controller picks one of five subgoals, a cell of
# each hallway (states 168 = (6, 12), 316 = (12, 4), 382 = (14, 18), 532 = (20, 12)) and the goal's
# 594 = (22, 22); the controller has 40 steps to reach it, its steps relabelled for every subgoal.
# The controller's DQN settings are dqn_four_rooms.yaml's (flat DQN); ppo_four_rooms.yaml is flat PPO.
# Result: docs/benchmarks.md, "Hierarchy on four rooms"; bench/results/hierarchy_four_rooms.json.
train:
  game: markov/four_rooms?scale=2&max_steps=200
  trainer: hdqn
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
  out: runs/train/hdqn_four_rooms
