# MADDPG (A13.263) on MPE simple_speaker_listener: the speaker sees the goal colour and only
# speaks, the listener only moves; both receive the same reward. Original recipe (MADDPGConfig
# defaults). Target (issue 5): >= -13 per agent (random -42.5; no communication -16.9), and the
# DDPG baseline (ddpg_speaker_listener.yaml) lower. Measured: bench/results/ctde_mpe.json.
# Measured (bench/ctde_mpe.py, seed 0, 204 CPU-s, 550k steps): -12.0 at 50k, best -10.3 at 250k,
# -12.0 at 550k (random -34.7): >= -13 reached. DDPG baseline: best -12.5, -13.2 at 650k.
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
