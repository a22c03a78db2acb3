# RIAL (A13.264: the message bit is an action learned by Q-learning, no gradient across agents) on
# the 3-prisoner switch riddle with DIAL's settings; 960000 env steps are 5000 training steps of 32
# episodes x 6 days.
# Result: docs/benchmarks.md, "DIAL and RIAL on the switch riddle"; bench/results/dial_rial3.json.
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
