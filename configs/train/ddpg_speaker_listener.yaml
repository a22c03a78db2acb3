# The MADDPG paper's DDPG baseline on simple_speaker_listener: the same trainer and data with
# each critic seeing only its own observation and action (centralized_critic: false), so the
# speaker's critic never sees where the listener is or what it does. Compare with
# maddpg_speaker_listener.yaml; measured in bench/results/ctde_mpe.json.
# Measured (bench/ctde_mpe.py run ddpg_speaker_listener --seed S --steps 2000000, 3 seeds): final
# policies on 500 episodes -16.51 / -16.45 / -16.23, below MADDPG's -9.99 / -9.69 / -12.76.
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
