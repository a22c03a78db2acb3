# SARSA (A13.131) on CliffWalking: on-policy, so with epsilon-greedy exploration it learns the safe
# path along the top row (greedy return -17) rather than Q-learning's cliff-edge path (-13); alpha 0.3
# keeps the greedy policy of the noisier table out of loops. No benchmark file.
train:
  game: gym/CliffWalking-v1
  learner: sarsa
  learner_config:
    alpha: 0.3
    gamma: 1.0
    epsilon: 0.1
  num_envs: 4
  num_env_steps: 30000
  eval_every: 5000
  eval_episodes: 1
  checkpoint_every: 10000
  out: runs/train/sarsa_cliffwalking
