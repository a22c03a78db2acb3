# The MADDPG paper's DDPG baseline on simple_speaker_listener: the same trainer and data with
# each critic seeing only its own observation and action (centralized_critic: false), so the
# speaker's critic never sees where the listener is or what it does. Compare with
# maddpg_speaker_listener.yaml; measured in bench/results/ctde_mpe.json.
# Measured (bench/ctde_mpe.py, seed 0, 210 CPU-s, 650k steps): -14.3 at 100k, best -12.5 at 400k,
# -13.2 at 650k, median of its 13 evaluations -14.3; MADDPG (seed 0): best -10.3, median -11.6.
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
