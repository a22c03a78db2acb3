# Tabular Q-learning (A13.124) on CliffWalking: learns the optimal path along the cliff edge (return
# -13, 13 steps) with epsilon-greedy exploration (epsilon 0.1, alpha 0.5).
# Result: docs/benchmarks.md, "Small learner checks"; bench/results/learners_small.json.
train:
  game: gym/CliffWalking-v1
  learner: tabular_q
  learner_config:
    alpha: 0.5
    gamma: 1.0
  num_envs: 4
  num_env_steps: 20000
  eval_every: 5000
  eval_episodes: 1
  checkpoint_every: 5000
  out: runs/train/tabular_q_cliffwalking
