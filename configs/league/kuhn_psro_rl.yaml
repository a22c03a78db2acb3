# PSRO on Kuhn poker with an RL best-response oracle: tabular Q-learning (keyed by the
# information-state tensor) trained for 20k of its own decisions per response against the
# reach-weighted meta-strategy mixture; exact payoffs, exact exploitability, Nash meta-solver.
# Result: docs/benchmarks.md, "RL-oracle PSRO on Kuhn"; bench/results/psro_rl.json.
league:
  game: openspiel/kuhn_poker
  meta_solver: nash
  oracle: rl_br
  generations: 20
  seed: 0
  target_exploitability: 0.02
  out: runs/league/kuhn_psro_rl
rl:
  learner: tabular_q
  learner_config:
    alpha: 0.01
    epsilon: 0.2
    gamma: 1.0
  steps_per_generation: 20000
  greedy: true
