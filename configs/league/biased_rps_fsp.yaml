# Fictitious self-play on biased rock-paper-scissors (unique equilibrium (1/16, 5/8, 5/16)): the
# uniform meta-solver over one shared population, exact best responses, starting from "rock";
# up to 200,000 generations run as one step (league.fictitious) until exploitability 0.005.
# Result: docs/benchmarks.md, "Fictitious play on matrix games"; bench/results/fsp_matrix.json.
league:
  game: matrix/biased_rps
  meta_solver: uniform
  oracle: exact_br
  generations: 4000000
  generations_per_step: 200000
  seed: 0
  initial_policy: first_action
  target_exploitability: 0.005
  out: runs/league/biased_rps_fsp
