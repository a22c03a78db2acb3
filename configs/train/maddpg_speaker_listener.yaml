# MADDPG (A13.263) on MPE simple_speaker_listener: the speaker sees the goal colour and only
# speaks, the listener only moves; both receive the same reward. Original recipe (MADDPGConfig
# defaults). Target (issue 5): >= -13 per agent (random -42.5; no communication -16.9), and the
# DDPG baseline (ddpg_speaker_listener.yaml) lower. Measured: bench/results/ctde_mpe.json.
# Measured (bench/ctde_mpe.py run maddpg_speaker_listener --seed S --steps 2000000, 3 seeds):
# final policies on 500 episodes -9.99 / -9.69 / -12.76 (random -34.7 / -37.9 / -38.6): >= -13 on
# every seed. The DDPG baseline, same runs: -16.51 / -16.45 / -16.23.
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
