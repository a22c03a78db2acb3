# MADDPG (A13.263) in predator-prey: MPE simple_tag (3 adversaries chase 1 faster good agent among
# 2 obstacles), every agent with its own centralised critic; the original recipe (MADDPGConfig
# defaults). bench/ctde_head_to_head.py trains it (1M env steps) and plays it against its DDPG baseline.
# Result: docs/benchmarks.md, "MADDPG and DDPG head to head"; bench/results/ctde_head_to_head.json.
train:
  game: mpe/simple_tag
  game_options:
    max_cycles: 25
  trainer: maddpg
  trainer_config: {}
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/maddpg_simple_tag
