# Feed-forward PPO (A13.179: MLP actor and critic, 64 x 64 ReLU) shared by the 3 prisoners of DIAL's
# switch riddle (each agent's one-hot id appended), the baseline of recurrent_ppo_switch3.yaml with
# the same budget and settings: it sees only today's observation (in the room, the switch when in
# it, the day), so it cannot remember its own earlier visits.
# Result: docs/benchmarks.md, "Recurrent PPO on masked-velocity CartPole and the switch riddle";
# bench/results/recurrent_ppo_switch3.json.
train:
  game: switch_riddle?n=3
  learner: ppo
  learner_config:
    hidden_sizes: [64, 64]
    activation: relu
    rollout_steps: 1536
    minibatch_size: 384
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
  out: runs/train/ppo_switch3
