# MADDPG (A13.263) on MPE simple_spread (3 agents, 3 landmarks, 25-step episodes ending by
# truncation): decentralised actors, centralised critics on all observations and actions, the
# original recipe's hyperparameters (MADDPGConfig defaults: lr 1e-2, gamma 0.95, batch 1024,
# tau 0.01, 2x64 MLPs, learning from 25,600 rows, one update per 100 env steps, clip 0.5).
# Target (issue 5): >= -12 mean return per agent within 2M env steps (random -28.2).
# Measured (bench/ctde_mpe.py, seed 0, 366 CPU-s, stopped at 550k steps, not 2M): greedy eval
# -25.7 at 50k, -17.0 at 200k, -15.2 at 300k, -14.7 at 400k, -14.6 at 550k (random -26.5); -12 not reached.
train:
  game: mpe/simple_spread?N=3
  game_options:
    max_cycles: 25
  trainer: maddpg
  trainer_config: {}
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/maddpg_simple_spread
