league:
  game: openspiel/kuhn_poker
  meta_solver: nash
  oracle: rl_br
  generations: 1
  seed: 0
  out: psro_kuhn_rl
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
rl:
  learner: tabular_q
  learner_config:
    alpha: 0.01
    epsilon: 0.2
    gamma: 1.0
  steps_per_generation: 300
  warm_start: false
  greedy: true
