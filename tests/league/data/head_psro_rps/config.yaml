league:
  game: matrix/rps
  meta_solver: uniform
  oracle: exact_br
  generations: 3
  seed: 0
  out: psro_rps
  initial_policy: random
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
