# Recurrent PPO (marl.learners.recurrent_ppo: an LSTM actor and an LSTM critic) on masked-velocity
# CartPole (gym/CartPole-v1?mask_velocity=true: cart position and pole angle only), with the
# settings of rl-baselines3-zoo's RecurrentPPO on CartPoleNoVel-v1: 8 envs x 32 steps per rollout,
# sequences of 32 steps, 20 epochs of one minibatch, gamma 0.98, lambda 0.8, learning rate 1e-3 and
# clip 0.2 both annealed to 0 (the zoo also standardises observations, which marl does not).
# ppo_masked_cartpole.yaml is the feed-forward PPO with the same budget.
# Result: docs/benchmarks.md, "Recurrent PPO on masked-velocity CartPole and the switch riddle";
# bench/results/recurrent_ppo_masked_cartpole.json.
train:
  game: gym/CartPole-v1?mask_velocity=true
  learner: recurrent_ppo
  learner_config:
    core: lstm
    recurrent_size: 64
    hidden_sizes: [64]
    activation: relu
    rollout_steps: 256
    sequence_length: 32
    minibatch_size: 8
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
  out: runs/train/recurrent_ppo_masked_cartpole
