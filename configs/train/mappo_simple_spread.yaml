# MAPPO on MPE simple_spread (3 agents, 25-step episodes ending by truncation): one actor shared
# by the agents (one-hot id appended), a centralised critic on all three observations, value
# normalisation; lr 7e-4, 10 epochs, entropy 0.01 (MAPPOConfig defaults) with 8 envs.
# Target (issue 5): >= -11 per agent within 2M env steps (random -28.2; IPPO preset -15.9 at 1M).
# Measured (bench/ctde_mpe.py, seed 0, 246 CPU-s, stopped at 500k steps, not 2M): -22.1 at 50k,
# -20.2 at 250k, -18.1 at 500k, still improving (random -26.5); -11 not reached.
train:
  game: mpe/simple_spread?N=3
  game_options:
    max_cycles: 25
  trainer: mappo
  trainer_config:
    rollout_steps: 1600          # env steps: 8 envs x 200 steps (8 episodes per env), 4800 agent rows
    minibatch_size: 1600         # agent rows: 3 minibatches per epoch
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/mappo_simple_spread
