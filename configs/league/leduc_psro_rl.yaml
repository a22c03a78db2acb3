# PSRO on Leduc poker with an RL best-response oracle: tabular Q-learning (keyed by the
# information-state tensor; 936 information states) trained for 200k of its own decisions per
# response against the reach-weighted meta-strategy mixture; exact payoffs and exploitability,
# Nash meta-solver, stopping at exploitability 0.5.
# Result: docs/benchmarks.md, "RL-oracle PSRO on Leduc"; bench/results/psro_rl_leduc.json.
league:
  game: openspiel/leduc_poker
  meta_solver: nash
  oracle: rl_br
  generations: 60
  seed: 0
  target_exploitability: 0.5
  out: runs/league/leduc_psro_rl
rl:
  learner: tabular_q
  learner_config:
    alpha: 0.03
    epsilon: 0.2
    gamma: 1.0
  steps_per_generation: 200000
  greedy: true
