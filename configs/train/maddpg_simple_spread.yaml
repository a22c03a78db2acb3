# MADDPG (A13.263) on MPE simple_spread (3 agents, 25-step episodes ending by truncation):
# decentralised actors, centralised critics on all observations and actions, the original recipe
# (MADDPGConfig defaults: lr 1e-2, gamma 0.95, batch 1024, tau 0.01, 2x64 MLPs, one update per
# 100 env steps).
# Result: docs/benchmarks.md, "MADDPG on simple_spread";
#   bench/results/ctde_mpe_maddpg_spread_s*.json.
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
