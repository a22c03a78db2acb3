# Recurrent PPO (marl.learners.recurrent_ppo: LSTM actor and critic) shared by the 3 prisoners of
# DIAL's switch riddle (each agent's one-hot id appended); a prisoner sees only whether it is in the
# room, the switch when it is, and the day, so remembering its own visits needs memory. Rewards are
# undiscounted (gamma 1) as in DIAL. ppo_switch3.yaml is the feed-forward PPO with the same budget.
# Result: docs/benchmarks.md, "Recurrent PPO on masked-velocity CartPole and the switch riddle";
# bench/results/recurrent_ppo_switch3.json.
train:
  game: switch_riddle?n=3
  learner: recurrent_ppo
  learner_config:
    core: lstm
    recurrent_size: 64
    hidden_sizes: [64]
    activation: relu
    rollout_steps: 1536
    sequence_length: 6
    minibatch_size: 64
    num_epochs: 4
    gamma: 1.0
    gae_lambda: 0.95
    learning_rate: 1.0e-3
    entropy_coef: 0.01
  parameter_sharing: true
  num_envs: 32
  num_env_steps: 300000
  eval_every: 30000
  eval_episodes: 500
  checkpoint_every: 100000
  out: runs/train/recurrent_ppo_switch3
