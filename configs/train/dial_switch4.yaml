# DIAL (A13.264) on the 4-prisoner switch riddle, the paper's settings: 32 parallel episodes per
# training step, GRU(128) x 2, DRU sigma 2, RMSProp lr 5e-4, gamma 1, epsilon 0.05, target copy
# every 100 steps, gradient elements clipped to 10, shared parameters.
# Env steps: one training step = 32 episode slots x T = 10 days = 320 env steps (marl/ctde/dial.py),
# so num_env_steps 16000000 = 50000 training steps; eval every 320000 = 1000 steps, 1000 sampled
# test episodes (4^10 schedules are too many to enumerate at every evaluation).
# Measured (seed 0 only; bench/results/dial_dial4_50k_seed0.json): 15000 steps with
# `python bench/dial_switch.py train --which dial4 --train-steps 15000`, then `marl train --resume` to
# 50000: normalised test reward 0.87 at step 3000, 0.85-0.91 to 15000, >= 0.90 from 20000 on except
# two evaluations (mean 0.914 over 20000-50000, 1000 episodes each), 0.922 on 10000 episodes at
# 50000. Seeds 1 and 2, 25000 steps each (bench/results/dial_dial4_seeds12.json; 2000-episode
# evaluations every 5000 steps): seed 1 0.833, 0.909, 0.904, 0.917, then 0.879 on 10000 episodes at
# 25000; seed 2 0.908, 0.929, 0.927, 0.944, 0.926 (10000 episodes at 25000). Every seed reaches
# >= 0.90 within 50k steps; seed 1 dips below it again at 25k.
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
