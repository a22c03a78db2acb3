# MAPPO on MPE simple_spread (3 agents, 25-step episodes ending by truncation): one actor shared by
# the agents (one-hot id appended), a centralised critic on all three observations, value
# normalisation; MAPPOConfig defaults (lr 7e-4, 10 epochs, entropy 0.01) with 8 envs and gamma 0.95.
# Result: docs/benchmarks.md, "MAPPO on simple_spread"; bench/results/mappo_simple_spread.json.
train:
  game: mpe/simple_spread?N=3
  game_options:
    max_cycles: 25
  trainer: mappo
  trainer_config:
    rollout_steps: 1600          # env steps: 8 envs x 200 steps (8 episodes per env), 4800 agent rows
    minibatch_size: 1600         # agent rows: 3 minibatches per epoch
    gamma: 0.95
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/mappo_simple_spread
