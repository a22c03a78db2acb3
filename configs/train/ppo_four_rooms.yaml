# Flat PPO on markov/four_rooms?scale=2&max_steps=200, the second baseline of hdqn_four_rooms.yaml
# (same steps): CleanRL's settings as in ppo_cartpole.yaml, gamma 0.95 as the DQNs, entropy bonus 0.01.
# Result: docs/benchmarks.md, "Hierarchy on four rooms"; bench/results/hierarchy_four_rooms.json.
train:
  game: markov/four_rooms?scale=2&max_steps=200
  learner: ppo
  learner_config:
    rollout_steps: 512
    num_epochs: 4
    minibatch_size: 128
    learning_rate: 2.5e-4
    entropy_coef: 0.01
    gamma: 0.95
  num_envs: 4
  num_env_steps: 150000
  eval_every: 10000
  eval_episodes: 5
  checkpoint_every: 50000
  out: runs/train/ppo_four_rooms
