# Fictitious self-play on rock-paper-scissors: the uniform meta-solver over one shared population
# (every past best response weighted by how often the oracle produced it), exact best responses,
# starting from "rock"; up to 1000 generations run as one step (league.fictitious) until
# exploitability 0.005.
# Result: docs/benchmarks.md, "Fictitious play on matrix games"; bench/results/fsp_matrix.json.
league:
  game: matrix/rps
  meta_solver: uniform
  oracle: exact_br
  generations: 20000
  generations_per_step: 1000
  seed: 0
  initial_policy: first_action
  target_exploitability: 0.005
  out: runs/league/rps_fsp
