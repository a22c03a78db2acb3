# MADDPG (A13.263) in a mixed game: MPE simple_adversary (1 adversary, 2 good agents; the good
# agents share a reward, the adversary has its own), every agent with its own centralised critic.
# Original recipe (MADDPGConfig defaults). Not benchmarked yet.
train:
  game: mpe/simple_adversary
  game_options:
    max_cycles: 25
  trainer: maddpg
  trainer_config: {}
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/maddpg_simple_adversary
