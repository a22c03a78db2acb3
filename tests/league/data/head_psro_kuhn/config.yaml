league:
  game: openspiel/kuhn_poker
  meta_solver: nash
  oracle: exact_br
  generations: 2
  seed: 0
  out: psro_kuhn
  initial_policy: uniform
  populations: auto
  deduplicate: true
  target_exploitability: null
  generations_per_step: 1
nash:
  method: auto
prd:
  iterations: 5000
  step: 0.1
  gamma: 1.0e-06
alpharank:
  alpha: 100.0
  population_size: 50
