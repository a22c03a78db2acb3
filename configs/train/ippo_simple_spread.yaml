# Independent PPO with parameter sharing on MPE simple_spread (3 agents, 25-step episodes ending by
# truncation): one actor-critic for all agents, each agent's one-hot id appended; MAPPO's settings
# (lr 7e-4, value normalisation, 8 envs), 10 epochs per 2400-transition rollout, 128x128 networks.
# Result: docs/benchmarks.md, "IPPO on simple_spread"; bench/results/ippo_simple_spread.json.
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
    lr_anneal_steps: 6000000     # agent transitions: linear decay to 0 over the 2M env steps (3 agents)
    gamma: 0.95                  # the 25-step episodes' horizon
    entropy_coef: 0.01
    normalize_values: true
    hidden_sizes: [128, 128]
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 200000
  eval_episodes: 100
  checkpoint_every: 100000
  out: runs/train/ippo_simple_spread
