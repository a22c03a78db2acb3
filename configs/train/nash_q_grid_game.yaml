# Nash-Q (Hu & Wellman 2003) on their grid game 1 (3x3, general-sum, gamma 0.99): both players' Q
# tables over joint actions, each update backing up the payoffs of a Nash equilibrium of the next
# state's stage game (the pure equilibrium with the largest payoff sum; support enumeration when there
# is none); alpha = 1 / visits of (s, a_1, a_2); uniformly random play while learning (epsilon 1), as
# in the paper. The greedy policies play each state's selected equilibrium.
# Result: bench/results/markov_q.json, "grid_game" (10 seeds, which end on a Nash equilibrium path);
# docs/benchmarks.md, "Minimax-Q and Nash-Q on the Markov games".
train:
  game: markov/grid_game
  trainer: nash_q
  trainer_config:
    gamma: 0.99
    step_size: visits
    epsilon: 1.0
  num_env_steps: 30000
  steps_per_update: 100
  eval_every: 10000
  eval_episodes: 1
  eval_opponent: learned
  checkpoint_every: 10000
  out: runs/train/nash_q_grid_game
