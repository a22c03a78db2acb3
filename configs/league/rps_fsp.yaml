# Fictitious self-play on rock-paper-scissors: the uniform meta-solver over one shared population
# (every past best response weighted by how often the oracle produced it) with exact best
# responses, starting from "rock". Fictitious play converges slowly: the meta-strategy's NashConv is
# 0.14 at generation 100, 0.028 at 1000 and first reaches 0.01 (exploitability 0.005) at generation
# 5600, where the run stops (about 2 s in memory, 5 s with the state saved every generation).
league:
  game: matrix/rps
  meta_solver: uniform
  oracle: exact_br
  generations: 6000
  seed: 0
  initial_policy: first_action
  target_exploitability: 0.005
  out: runs/league/rps_fsp
