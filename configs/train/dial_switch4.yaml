# DIAL (A13.264) on the 4-prisoner switch riddle with the paper's settings. One training step is
# 32 episode slots x 10 days = 320 env steps, so 16000000 env steps are 50000 training steps;
# evaluations sample 1000 episodes (4^10 schedules are too many to enumerate).
# Result: docs/benchmarks.md, "DIAL and RIAL on the switch riddle";
#   bench/results/dial_dial4_50k_seed0.json, dial_dial4_seeds12.json.
train:
  game: switch_riddle?n=4
  trainer: dial
  trainer_config:
    hidden_size: 128
    num_layers: 2
    batch_size: 32
    learning_rate: 5.0e-4
    gamma: 1.0
    epsilon: 0.05
    target_update_interval: 100
    grad_clip: 10.0
    sigma: 2.0
    parameter_sharing: true
  num_env_steps: 16000000
  eval_every: 320000
  eval_episodes: 1000
  checkpoint_every: 1600000
  log_every: 32000
  out: runs/train/dial_switch4
