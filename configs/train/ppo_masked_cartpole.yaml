# Feed-forward PPO (A13.179: MLP actor and critic, 64 x 64 ReLU) on masked-velocity CartPole
# (gym/CartPole-v1?mask_velocity=true), the baseline of recurrent_ppo_masked_cartpole.yaml with the
# same budget and settings: 8 envs x 32 steps per rollout, 20 epochs of one 256-row minibatch,
# gamma 0.98, lambda 0.8, learning rate 1e-3 and clip 0.2 annealed to 0 over 100k env steps. Seeing
# one observation at a time it cannot tell the velocities.
# Result: docs/benchmarks.md, "Recurrent PPO on masked-velocity CartPole and the switch riddle";
# bench/results/recurrent_ppo_masked_cartpole.json.
train:
  game: gym/CartPole-v1?mask_velocity=true
  learner: ppo
  learner_config:
    hidden_sizes: [64, 64]
    activation: relu
    rollout_steps: 256
    minibatch_size: 256
    num_epochs: 20
    gamma: 0.98
    gae_lambda: 0.8
    learning_rate: 1.0e-3
    lr_anneal_steps: 100000
    anneal_clip: true
    entropy_coef: 0.0
  num_envs: 8
  num_env_steps: 100000
  eval_every: 10000
  eval_episodes: 20
  checkpoint_every: 50000
  out: runs/train/ppo_masked_cartpole
