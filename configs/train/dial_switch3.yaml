# DIAL (A13.264) on the 3-prisoner switch riddle with the paper's settings. One training step is
# 32 episode slots x 6 days = 192 env steps, so 960000 env steps are 5000 training steps; each
# evaluation adds the exact value over all 729 schedules (eval/exact_normalized_return).
# Result: docs/benchmarks.md, "DIAL and RIAL on the switch riddle"; bench/results/dial_dial3.json.
train:
  game: switch_riddle?n=3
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
  num_env_steps: 960000
  eval_every: 19200
  eval_episodes: 1000
  checkpoint_every: 192000
  log_every: 9600
  out: runs/train/dial_switch3
