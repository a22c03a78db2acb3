# PPO (A13.179) as the SECOND player of OpenSpiel connect four against a fixed uniform-random
# first player (same recipe as ppo_connect_four.yaml).
# Measured (seed 0, 2-core dev machine, 100 greedy eval games each): win rate against uniform
# 0.85 at 40k moves, 0.91 at 80k, 0.86-0.95 from then on, 0.93 at 400k; 191 s for the 400k moves.
# (First player, ppo_connect_four.yaml, same run: 0.92 at 40k, 0.94-0.98 from 120k, 0.96 at 400k.)
train:
  game: openspiel/connect_four
  learner: ppo
  opponents:
    player_0: uniform
  learner_config:
    rollout_steps: 2048          # player_1's moves, over 8 envs
    num_epochs: 4
    minibatch_size: 256
    learning_rate: 2.5e-4
    entropy_coef: 0.01
    hidden_sizes: [128, 128]
  num_envs: 8
  num_env_steps: 400000          # moves of both players
  eval_every: 40000
  eval_episodes: 100
  checkpoint_every: 100000
  out: runs/train/ppo_connect_four_second
