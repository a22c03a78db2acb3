# PSRO on Littman's soccer (a tabular two-player zero-sum Markov game, 763 states), A starting with
# the ball so that the game value is not 0 by symmetry (Shapley value 0.1315). Members are stationary
# policies, payoffs exact policy evaluations, the oracle the best stationary response to the
# meta-mixture (league.markov_psro), so the exploitability printed is a lower bound.
# Result: docs/benchmarks.md, "PSRO on soccer"; bench/results/soccer_psro.json.
league:
  game: markov/soccer?start_ball=A
  meta_solver: nash
  oracle: exact_br
  generations: 30
  seed: 0
  initial_policy: uniform
  out: runs/league/soccer_psro
