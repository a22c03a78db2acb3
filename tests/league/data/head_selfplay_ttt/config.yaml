selfplay:
  game: openspiel/tic_tac_toe
  learner: ppo
  learner_config:
    hidden_sizes:
    - 8
    minibatch_size: 16
    num_epochs: 1
    rollout_steps: 32
  learners:
  - id: main
    role: main_agent
    side: null
  sides: null
  matches_per_round: 1
  agent_id: false
  perspective_swap: null
  anchor:
    policy: uniform
    share: 0.5
  rounds: 1
  steps_per_round: 64
  num_envs: 2
  snapshot:
    win_rate_threshold: 0.7
    min_steps: 0
    step_budget: 64
  eval_episodes: 2
  uniform_eval_episodes: 2
  seed: 0
  out: selfplay_ttt
