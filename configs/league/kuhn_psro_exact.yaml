# PSRO on Kuhn poker with exact payoffs, exact best responses (pyspiel C++) and a Nash meta-solver:
# the double oracle. Measured on the 2-core dev machine: exploitability exactly 0 at generation 6,
# 0.30-0.44 s of league wall time, 0.7-0.85 s for the whole `marl league run` process
# (OpenSpiel's Python PSRO with sampled payoffs: 0.0044 at 31 s).
league:
  game: openspiel/kuhn_poker
  meta_solver: nash
  oracle: exact_br
  generations: 20
  seed: 0
  out: runs/league/kuhn_psro_exact
