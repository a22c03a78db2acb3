# Independent PPO with parameter sharing on MPE simple_spread (3 agents, 3 landmarks, 25-step
# episodes, which end by truncation): one actor-critic for all agents, each agent's one-hot id
# appended to its observation; settings after MAPPO's (lr 7e-4, value normalisation, 8 envs), with
# 10 epochs over each 2400-transition rollout, 128x128 networks, the learning rate annealed to 0
# over the run and gamma 0.95. Target (issue 4): >= -12 per agent within 2M env steps (random
# -28.2, scripted assignment -7.7). Measured: bench/results/ippo_simple_spread.json
# (bench/ippo_simple_spread.py; curves of 100 greedy episodes every 200k steps, and each final
# policy on 1000 fresh episodes): >= -12 from 600k steps on seeds 0, 1, 2; final policies -8.58 /
# -8.66 / -8.66 (+-0.12). With gamma 0.99 (seed 0) the run plateaued: -13.6 at 1.4M, -12.2 at 2M,
# final policy -12.15 on 1000 episodes.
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
    gamma: 0.95                  # the 25-step episodes' horizon (0.99 plateaued near -12.5)
    entropy_coef: 0.01
    normalize_values: true
    hidden_sizes: [128, 128]
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 200000
  eval_episodes: 100
  checkpoint_every: 100000
  out: runs/train/ippo_simple_spread
