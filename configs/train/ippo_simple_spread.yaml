# Independent PPO with parameter sharing on MPE simple_spread (3 agents, 3 landmarks, 25-step
# episodes, which end by truncation): one actor-critic for all agents, each agent's one-hot id
# appended to its observation; settings after MAPPO's (lr 7e-4, value normalisation, 8 envs).
# Measured (seed 0, 2-core dev machine, the first 150k steps only): greedy mean return per agent
# -53 at 25k env steps, -25 at 50k, -23 at 100k (the untrained greedy policy scores about -47); 554 s
# on a busy machine. A 1M-step run (--set num_env_steps=1000000 --set eval_every=200000, 20 eval
# episodes): -23.0 at 200k, -21.2 at 400k, -18.4 at 600k, -17.3 at 800k, -15.9 at 1M, still
# improving; 599 s (1,670 env-steps/s with evaluations). Target -12 within 2M: not yet shown.
train:
  game: mpe/simple_spread?N=3
  game_options:
    max_cycles: 25
  learner: ppo
  parameter_sharing: true
  append_agent_id: true
  learner_config:
    rollout_steps: 2400          # transitions: 8 envs x 3 agents x 100 steps (4 episodes per env)
    num_epochs: 5
    minibatch_size: 600
    learning_rate: 7.0e-4
    entropy_coef: 0.01
    normalize_values: true
  num_envs: 8
  num_env_steps: 1000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 100000
  out: runs/train/ippo_simple_spread
