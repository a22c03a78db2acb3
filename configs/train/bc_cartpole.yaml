# Behavioural cloning (A13.227) of a PPO expert on CartPole-v1 from 4 of its greedy episodes
# (configs/demos/cartpole_ppo_25.npz: `marl demos record` of configs/train/ppo_cartpole.yaml after 150k steps).
# The clone plays only to be evaluated; every update takes 50 minibatch steps on the demonstrations.
# Result (the same data and settings, fitted offline): docs/benchmarks.md, "Imitation beside the imitation
# package"; bench/results/imitation.json.
train:
  game: gym/CartPole-v1
  learner: bc
  learner_config:
    demonstrations: configs/demos/cartpole_ppo_25.npz
    episodes: 4
    gradient_steps: 50
  steps_per_update: 100
  num_env_steps: 6000
  eval_every: 1000
  eval_episodes: 10
  checkpoint_every: 2000
  out: runs/train/bc_cartpole
