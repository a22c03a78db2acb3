# PSRO on Littman's soccer (a tabular two-player zero-sum Markov game, 763 states), A starting with
# the ball so that the game value is not 0 by symmetry: the Shapley value at the start is 0.1315
# (games.markov_solvers.shapley_value_iteration). Members are stationary policies; payoffs are
# exact policy evaluations; the oracle is the best stationary response to the meta-mixture (see
# league.markov_psro), so the exploitability printed is a lower bound. The meta-game value is in
# each generation's history entry (meta_game_values; compare bench/results/soccer_psro.json).
league:
  game: markov/soccer?start_ball=A
  meta_solver: nash
  oracle: exact_br
  generations: 30
  seed: 0
  initial_policy: uniform
  out: runs/league/soccer_psro
