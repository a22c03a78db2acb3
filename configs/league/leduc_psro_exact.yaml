# PSRO (double oracle) on Leduc poker: exact payoffs, exact best responses, Nash meta-solver,
# run until exploitability 1e-9.
# Result: docs/benchmarks.md, "Exact PSRO on Kuhn and Leduc"; bench/results/psro_exact.json.
league:
  game: openspiel/leduc_poker
  meta_solver: nash
  oracle: exact_br
  generations: 500
  seed: 0
  target_exploitability: 1.0e-9
  out: runs/league/leduc_psro_exact
