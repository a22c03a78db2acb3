# A mixed league on OpenSpiel connect four: an AlphaZero main agent (A13.217, PUCT search on its own
# self-play games) and two PPO exploiters in AlphaStar roles as in connect_four_alphastar.yaml. Payoff
# entries and evaluations against uniform play use greedy search (eval_simulations) for AlphaZero
# members. Sized to run a few rounds in minutes. No benchmark file.
selfplay:
  game: openspiel/connect_four
  learner: ppo
  learner_config:
    rollout_steps: 512
    num_epochs: 4
    minibatch_size: 128
    learning_rate: 2.5e-4
    entropy_coef: 0.01
    hidden_sizes: [128, 128]
  learners:
    - id: main
      role: main_agent
      learner: alphazero
      learner_config:
        hidden_sizes: [128, 128]
        num_simulations: 32
        c_puct: 1.5
        search_batch_size: 4
        dirichlet_alpha: 1.0
        dirichlet_epsilon: 0.25
        temperature: 1.0
        temperature_moves: 8
        games_per_step: 8
        buffer_size: 20000
        batch_size: 128
        train_steps: 16
        min_buffer: 256
        learning_rate: 1.0e-3
        l2: 1.0e-4
        gate_every: 0
        eval_simulations: 32
    - {id: main_exploiter, role: main_exploiter}
    - {id: league_exploiter, role: league_exploiter}
  rounds: 3
  steps_per_round: 6000
  num_envs: 8
  snapshot: {win_rate_threshold: 0.7, min_steps: 0, step_budget: 12000}
  eval_episodes: 20
  uniform_eval_episodes: 40
  seed: 0
  out: runs/league/connect_four_az_ppo
