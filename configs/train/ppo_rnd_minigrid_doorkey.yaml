# PPO + RND on MiniGrid DoorKey-6x6 (the minigrid extra): configs/train/ppo_minigrid_doorkey.yaml's
# PPO, env copies and env-step budget, wrapped by `learner: intrinsic` with random network
# distillation (A13.240, Burda et al. 2018): a fixed random target and a trained predictor (64-64
# ReLU MLPs to 32 outputs) on the standardised next view; the squared prediction error, divided by
# the running std of its discounted return (gamma_I 0.99), is added to the reward PPO sees with
# weight coef 1; the predictor trains on every 1024 rows collected (one rollout), 4 epochs of
# minibatches of 256. Evaluation and the logged episode returns are the environment's reward only.
# Result: docs/benchmarks.md, "PPO and PPO + RND on MiniGrid DoorKey"; bench/results/minigrid_rnd.json (bench/minigrid_rnd.py).
train:
  game: gym/MiniGrid-DoorKey-6x6-v0
  learner: intrinsic
  learner_config:
    inner: ppo
    inner_config:                # the same PPO as ppo_minigrid_doorkey.yaml
      rollout_steps: 1024
      num_epochs: 4
      minibatch_size: 256
      learning_rate: 5.0e-4
      entropy_coef: 0.01
      gamma: 0.99
      gae_lambda: 0.95
    kind: rnd
    coef: 1.0
    rnd:
      train_rows: 1024
      epochs: 4
      minibatch_size: 256
  num_envs: 8
  num_env_steps: 250000
  eval_every: 25000
  eval_episodes: 20
  checkpoint_every: 50000
  out: runs/train/ppo_rnd_minigrid_doorkey
