# The MADDPG paper's DDPG baseline on simple_speaker_listener: maddpg_speaker_listener.yaml with each
# critic seeing only its own observation and action (centralized_critic: false), so the speaker's
# critic never sees where the listener is or what it does.
# Result: docs/benchmarks.md, "MADDPG and DDPG on simple_speaker_listener";
#   bench/results/ctde_mpe_ddpg_speaker_listener_s*.json.
train:
  game: mpe/simple_speaker_listener
  game_options:
    max_cycles: 25
  trainer: maddpg
  trainer_config:
    centralized_critic: false
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/ddpg_speaker_listener
