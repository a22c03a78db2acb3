# Prioritised fictitious self-play (f_hard, p = 2) on MPE simple_tag, a mixed game: three adversaries
# (one PPO learner, parameters shared, agent id appended) chase one good agent (another PPO learner).
# Each side draws its opponents from the other side's population by PFSP over the win rates of the
# sampled payoff table (a side wins an episode when its mean return beats the other's).
# No benchmark file.
selfplay:
  game: mpe/simple_tag
  learner: ppo
  learner_config:
    rollout_steps: 2400
    num_epochs: 5
    minibatch_size: 600
    learning_rate: 7.0e-4
    entropy_coef: 0.01
  sides:
    adversaries: [adversary_0, adversary_1, adversary_2]
    agents: [agent_0]
  learners:
    - {id: chasers, role: prioritized_fictitious_self_play, side: adversaries}
    - {id: runner, role: prioritized_fictitious_self_play, side: agents}
  rounds: 10
  steps_per_round: 50000
  num_envs: 8
  snapshot: {win_rate_threshold: 0.7, min_steps: 0, step_budget: 100000}
  eval_episodes: 20
  uniform_eval_episodes: 20
  seed: 0
  out: runs/league/simple_tag_pfsp
