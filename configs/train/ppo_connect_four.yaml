# PPO (A13.179) as the first player of OpenSpiel connect four against a fixed uniform-random second
# player; illegal moves are masked out of the policy, evaluation is the greedy win rate against uniform.
# Result: docs/benchmarks.md, "Small learner checks"; bench/results/learners_small.json.
train:
  game: openspiel/connect_four
  learner: ppo
  opponents:
    player_1: uniform
  learner_config:
    rollout_steps: 2048          # player_0's moves, over 8 envs
    num_epochs: 4
    minibatch_size: 256
    learning_rate: 2.5e-4
    entropy_coef: 0.01
    hidden_sizes: [128, 128]
  num_envs: 8
  num_env_steps: 400000          # moves of both players
  eval_every: 40000
  eval_episodes: 100
  checkpoint_every: 100000
  out: runs/train/ppo_connect_four
