# MADDPG (A13.263) on MPE simple_speaker_listener: the speaker sees the goal colour and only speaks,
# the listener only moves; both receive the same reward. The original recipe (MADDPGConfig defaults);
# its DDPG baseline is ddpg_speaker_listener.yaml.
# Result: docs/benchmarks.md, "MADDPG and DDPG on simple_speaker_listener";
#   bench/results/ctde_mpe_maddpg_speaker_listener_s*.json.
train:
  game: mpe/simple_speaker_listener
  game_options:
    max_cycles: 25
  trainer: maddpg
  trainer_config: {}
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/maddpg_speaker_listener
