# PSRO (double oracle) on biased rock-paper-scissors, one shared population (a symmetric game):
# Nash meta-solver, exact best responses, starting from "rock". Once the three pure strategies
# are members the meta-strategy is the equilibrium (1/16, 5/8, 5/16). Compare biased_rps_fsp.yaml.
# No benchmark file.
league:
  game: matrix/biased_rps
  meta_solver: nash
  oracle: exact_br
  generations: 10
  seed: 0
  initial_policy: first_action
  out: runs/league/biased_rps_psro
