# An AlphaStar-style league (Vinyals et al. 2019) on OpenSpiel connect four with PPO learners: one main
# agent (35% self-play, 50% PFSP over all past players, 15% against forgotten players and exploiters),
# one main exploiter (plays the main agent; reset on every snapshot) and one league exploiter (PFSP
# over the league; reset with probability 0.25). Each learner plays both seats, half of its steps in
# each. Snapshots join when a learner beats its opponents 70% of the time or after 60k of its moves;
# every new pair is sampled over 40 episodes. Each round reports every learner's greedy win rate
# against uniform random play (both seats, and each seat), and the member Elo from the payoff table.
# Measured: see bench/results/connect_four_alphastar.json. The main agent stays short of 95% against
# uniform play, mostly as player 1. Its policy collapses onto stacking the centre column: `marl league
# status` shows policy entropy 1.27 in round 1 and 0.08 by round 5 (2026-12-17: this preset with agent_id: true,
# 120k steps a round). Keeping the entropy high (entropy_coef 0.1) did not lift player 1 above 0.85.
selfplay:
  game: openspiel/connect_four
  learner: ppo
  learner_config:
    rollout_steps: 2048
    num_epochs: 4
    minibatch_size: 256
    learning_rate: 2.5e-4
    entropy_coef: 0.01
    hidden_sizes: [128, 128]
  learners:
    - {id: main, role: main_agent}
    - {id: main_exploiter, role: main_exploiter}
    - {id: league_exploiter, role: league_exploiter}
  rounds: 12
  steps_per_round: 30000
  num_envs: 8
  snapshot: {win_rate_threshold: 0.7, min_steps: 0, step_budget: 60000}
  eval_episodes: 40
  uniform_eval_episodes: 100
  seed: 0
  out: runs/league/connect_four_alphastar
