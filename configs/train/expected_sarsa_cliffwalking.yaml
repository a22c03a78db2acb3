# Expected SARSA (A13.134) on CliffWalking: bootstrapping from the epsilon-greedy expectation removes
# SARSA's sampling noise in the target, so a large step size (alpha 0.9) is stable; it settles on
# the path one row above the cliff edge (greedy return -15). No benchmark file.
train:
  game: gym/CliffWalking-v1
  learner: expected_sarsa
  learner_config:
    alpha: 0.9
    gamma: 1.0
    epsilon: 0.1
  num_envs: 4
  num_env_steps: 30000
  eval_every: 5000
  eval_episodes: 1
  checkpoint_every: 10000
  out: runs/train/expected_sarsa_cliffwalking
