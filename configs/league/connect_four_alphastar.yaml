# An AlphaStar-style league (Vinyals et al. 2019) of PPO learners on OpenSpiel connect four: a main
# agent (35% self-play, 50% PFSP over past players, 15% against forgotten players and exploiters), a
# main exploiter and a league exploiter, each playing both seats (perspective_swap shows the board from
# the mover's side). Half of the main agent's matches go to an anchor outside AlphaStar's league: a
# uniform-random player that takes an immediate win when it has one (winning_random).
# Result: docs/benchmarks.md, "Connect four AlphaStar league";
#   bench/results/connect_four_alphastar.json, connect_four_alphastar_seed1.json.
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
    conv_channels: [32, 32]
    conv_input_shape: [3, 6, 7]
    shared_network: true
    lr_anneal_steps: 320000  # the learning rate decays to 0 over about the main agent's own moves in 20 rounds
  learners:
    - {id: main, role: main_agent}
    - {id: main_exploiter, role: main_exploiter}
    - {id: league_exploiter, role: league_exploiter}
  perspective_swap: [0, 42, 42]
  anchor: {policy: winning_random, share: 0.5}
  matches_per_round: 8  # a fresh opponent every 3750 steps, so every round holds about the role's mixture
  rounds: 20
  steps_per_round: 30000
  num_envs: 8
  snapshot: {win_rate_threshold: 0.7, min_steps: 0, step_budget: 60000}
  eval_episodes: 40
  uniform_eval_episodes: 100
  seed: 0
  out: runs/league/connect_four_alphastar
