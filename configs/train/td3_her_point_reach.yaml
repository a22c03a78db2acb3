# TD3 with hindsight experience replay (marl.learners.her, strategy "future", k = 4) on goals/point_reach:
# steer a point in [-1, 1]^2 to a goal within 0.05, -1 a step until then, 50 steps. The TD3 settings are
# td3_pendulum.yaml's with gamma 0.98 (HER's); td3_point_reach.yaml is the same TD3 without HER.
# Result: docs/benchmarks.md, "HER on bit flipping" (its point-reach part); bench/results/her_point_reach.json.
train:
  game: goals/point_reach
  learner: her
  learner_config:
    inner: td3
    strategy: future
    k: 4
    tolerance: 0.05
    inner_config:
      gamma: 0.98
      buffer_size: 200000
      learning_starts: 1000
      actor_learning_rate: 1.0e-3
      critic_learning_rate: 1.0e-3
  num_env_steps: 30000
  eval_every: 5000
  eval_episodes: 50
  checkpoint_every: 10000
  out: runs/train/td3_her_point_reach
