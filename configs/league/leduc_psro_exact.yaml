# PSRO (double oracle) on Leduc poker: exact payoffs, exact best responses, Nash meta-solver.
# Measured on the 2-core dev machine (busy), `marl league run`: exploitability 0.047 at generation 159
# (40 s), 0.0096 at 257 (82 s), 2.0e-10 at 376 (145 s), where the target stops it.
league:
  game: openspiel/leduc_poker
  meta_solver: nash
  oracle: exact_br
  generations: 500
  seed: 0
  target_exploitability: 1.0e-9
  out: runs/league/leduc_psro_exact
