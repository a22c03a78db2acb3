# RIAL (A13.264: the message bit is an action learned by Q-learning, no gradient across agents)
# on the 3-prisoner switch riddle with DIAL's settings: 32 parallel episodes per
# training step, GRU(128) x 2, RMSProp lr 5e-4, gamma 1, epsilon 0.05, target copy
# every 100 steps, gradient elements clipped to 10, shared parameters.
# Env steps: one training step = 32 episode slots x T = 6 days = 192 env steps (marl/ctde/dial.py),
# so num_env_steps 960000 = 5000 training steps; eval every 19200 = 100 steps, 1000 sampled
# test episodes plus the exact value over all 729 schedules (eval/exact_normalized_return).
# Measured (seeds 0/1/2, bench/results/dial_rial3.json): exact normalised test reward above no-communication
# (0.711) first at training step 400 / 300 / 100, >= 0.95 at 1800 / 500 / 1200, 1.0 at 5000 for all three
# (slower and noisier than DIAL early on). `python bench/dial_switch.py train --which rial3 --seed S`.
train:
  game: switch_riddle?n=3
  trainer: rial
  trainer_config:
    hidden_size: 128
    num_layers: 2
    batch_size: 32
    learning_rate: 5.0e-4
    gamma: 1.0
    epsilon: 0.05
    target_update_interval: 100
    grad_clip: 10.0
    parameter_sharing: true
  num_env_steps: 960000
  eval_every: 19200
  eval_episodes: 1000
  checkpoint_every: 192000
  log_every: 9600
  out: runs/train/rial_switch3
