# DIAL (A13.264) on the 3-prisoner switch riddle, the paper's settings: 32 parallel episodes per
# training step, GRU(128) x 2, DRU sigma 2, RMSProp lr 5e-4, gamma 1, epsilon 0.05, target copy
# every 100 steps, gradient elements clipped to 10, shared parameters.
# Env steps: one training step = 32 episode slots x T = 6 days = 192 env steps (marl/ctde/dial.py),
# so num_env_steps 960000 = 5000 training steps; eval every 19200 = 100 steps, 1000 sampled
# test episodes plus the exact value over all 729 schedules (eval/exact_normalized_return).
# Measured (2-core dev machine, seeds 0/1/2, bench/results/dial_dial3.json): exact normalised test reward
# >= 0.95 first at training step 400 / 600 / 700, above no-communication (0.711) at 300 / 500 / 600,
# 1.0 (optimal) at 5000 for all three; 150-240 s per run. `python bench/dial_switch.py train --which dial3 --seed S`.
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
