# Independent tabular Q-learning on repeated biased rock-paper-scissors (10 rounds, each observing the
# previous joint action), evaluated against a uniform-random opponent. Independent learners chase
# each other's last best response instead of settling on the equilibrium (1/16, 5/8, 5/16); compare
# configs/league/biased_rps_psro.yaml. No benchmark file.
train:
  game: matrix/biased_rps?rounds=10
  learner: tabular_q
  learner_config:
    alpha: 0.1
    gamma: 0.9
    epsilon: 0.1
  num_env_steps: 50000
  eval_every: 10000
  eval_episodes: 100
  eval_opponent: uniform
  checkpoint_every: 10000
  out: runs/train/iql_biased_rps
