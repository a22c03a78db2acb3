# Independent PPO with parameter sharing on MPE simple_spread (3 agents, 3 landmarks, 25-step
# episodes, which end by truncation): one actor-critic for all agents, each agent's one-hot id
# appended to its observation; settings after MAPPO's (lr 7e-4, value normalisation, 8 envs), with
# 10 epochs over each 2400-transition rollout and 128x128 networks.
# Measured (seed 0, 2-core dev machine, 20 greedy evaluation episodes every 200k steps; the run was
# resumed once from its 200k checkpoint; bench/results/ippo_simple_spread.json): -18.2 at 200k,
# -16.0 at 400k, -14.8 at 600k, -13.4 at 1M, -13.5 at 1.4M, -13.2 at 1.8M, -13.1 at 2M.
# Target -12 within 2M: NOT reached (random -28.2, scripted assignment -7.7). The earlier preset
# (5 epochs, 64x64) was at -21.2 at 400k and -15.9 at 1M.
train:
  game: mpe/simple_spread?N=3
  game_options:
    max_cycles: 25
  learner: ppo
  parameter_sharing: true
  append_agent_id: true
  learner_config:
    rollout_steps: 2400          # transitions: 8 envs x 3 agents x 100 steps (4 episodes per env)
    num_epochs: 10
    minibatch_size: 600
    learning_rate: 7.0e-4
    entropy_coef: 0.01
    normalize_values: true
    hidden_sizes: [128, 128]
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 200000
  eval_episodes: 20
  checkpoint_every: 100000
  out: runs/train/ippo_simple_spread
