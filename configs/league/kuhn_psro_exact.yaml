# PSRO on Kuhn poker with exact payoffs, exact best responses (pyspiel C++) and a Nash meta-solver:
# the double oracle.
# Result: docs/benchmarks.md, "Exact PSRO on Kuhn and Leduc"; bench/results/psro_exact.json.
league:
  game: openspiel/kuhn_poker
  meta_solver: nash
  oracle: exact_br
  generations: 20
  seed: 0
  out: runs/league/kuhn_psro_exact
