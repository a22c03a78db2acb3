# An AlphaStar-style league (Vinyals et al. 2019) on OpenSpiel connect four with PPO learners: one main
# agent (35% self-play, 50% PFSP over all past players, 15% against forgotten players and exploiters),
# one main exploiter (plays the main agent; reset on every snapshot) and one league exploiter (PFSP
# over the league; reset with probability 0.25). Each learner plays both seats, half of its steps in
# each, seeing the board from the mover's side (perspective_swap exchanges the piece planes for
# player 1), through a small conv network shared by policy and value, its learning rate annealed to 0
# over about the main agent's own moves in 20 rounds. Each round is split into 8 matches against fresh
# draws. Snapshots join when a learner beats its opponents 70% of the time or after 60k of its moves;
# every new pair is sampled over 40 episodes. Each round reports every learner's greedy win rate
# against uniform random play (both seats, and each seat), and the member Elo from the payoff table.
# The anchor is not part of AlphaStar's league. Half of the main agent's matches go to a fixed
# opponent that plays uniformly at random but takes an immediate win when it has one; the other half
# follow the AlphaStar mixture above. Without it the main agent stayed short of 95% against uniform
# play, mostly as player 1. Its policy collapsed onto stacking the centre column (policy entropy
# 1.27 in round 1, 0.08 by round 5), and it left horizontal and diagonal threats open: self-play
# opponents never made such threats, and uniform play punished them only sometimes. None of these
# lifted player 1 above 0.78-0.93: an entropy bonus of 0.1, a share of games against uniform play,
# a larger conv network, 40-round runs.
# Measured (bench/connect_four_alphastar.py --seed 0 / --seed 1, about 25 min each on 2 cores, two runs side by
# side; bench/results/connect_four_alphastar.json, connect_four_alphastar_seed1.json): the final main
# agent wins 0.966 / 0.985 of 1000 greedy games against uniform play (as player 0 0.972 / 0.994, as
# player 1 0.960 / 0.976). Its successive snapshots rise in Elo in 8 of 9 steps (-322 -> 360, -553 -> 646).
# With a 0.3 anchor share: 0.943 / 0.971.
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
