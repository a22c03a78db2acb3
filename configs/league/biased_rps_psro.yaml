# PSRO (double oracle) on biased rock-paper-scissors, one shared population (a symmetric game).
# Starting from "rock", the Nash meta-solver finds the equilibrium (1/16, 5/8, 5/16) exactly
# once all three pure strategies are in the population (generation 2). Compare rps_fsp.yaml:
# fictitious play on this game converges like 18.6/sqrt(generations) in NashConv.
league:
  game: matrix/biased_rps
  meta_solver: nash
  oracle: exact_br
  generations: 10
  seed: 0
  initial_policy: first_action
  out: runs/league/biased_rps_psro
