# GAIL (A13.231-A13.232) with a PPO generator on CartPole-v1, imitating 4 greedy episodes of a PPO expert
# (configs/demos/cartpole_ppo_25.npz). The generator never sees the environment's reward: its reward is
# -log(1 - D(s, a)). Generator settings: configs/train/ppo_cartpole.yaml's, at a constant learning rate.
# Result: docs/benchmarks.md, "Imitation beside the imitation package"; bench/results/imitation.json.
train:
  game: gym/CartPole-v1
  learner: gail
  learner_config:
    demonstrations: configs/demos/cartpole_ppo_25.npz
    episodes: 4
    inner: ppo
    inner_config:
      rollout_steps: 512
      num_epochs: 4
      minibatch_size: 128
      learning_rate: 2.5e-4
      entropy_coef: 0.01
      clip_value_loss: false
  num_envs: 4
  num_env_steps: 60000
  eval_every: 10000
  eval_episodes: 10
  checkpoint_every: 20000
  out: runs/train/gail_cartpole
