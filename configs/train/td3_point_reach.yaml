# TD3 alone on goals/point_reach (the baseline of td3_her_point_reach.yaml, the same TD3 without
# hindsight relabelling). Result: docs/benchmarks.md, "HER on bit flipping"; bench/results/her_point_reach.json.
train:
  game: goals/point_reach
  learner: td3
  learner_config:
    gamma: 0.98
    buffer_size: 200000
    learning_starts: 1000
    actor_learning_rate: 1.0e-3
    critic_learning_rate: 1.0e-3
  num_env_steps: 30000
  eval_every: 5000
  eval_episodes: 50
  checkpoint_every: 10000
  out: runs/train/td3_point_reach
