# Independent tabular Q-learning on repeated biased rock-paper-scissors (10 rounds, each round
# observing the previous joint action): each player treats the other as part of its environment.
# The game is zero-sum, so evaluation plays each greedy policy against a uniform-random opponent;
# independent learners chase each other's last best response instead of settling on the
# equilibrium (1/16, 5/8, 5/16) (compare configs/league/biased_rps_psro.yaml).
# Measured (seed 0): the greedy policies' returns against uniform play swing between evaluations
# (player_0: -13.7, 4.4, 70.1, -13.7, 70.1 at 10k..50k steps; 70 is near the best response's 83).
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
