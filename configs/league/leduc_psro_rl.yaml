# PSRO on Leduc poker with an RL best-response oracle: tabular Q-learning (marl's tabular_q,
# keyed by the information-state tensor; 936 information states in all) trained for 200k of its
# own decisions per response against the reach-weighted meta-strategy mixture; exact payoffs,
# exact exploitability, Nash meta-solver. Target: exploitability <= 0.5 within 30 minutes.
# MEASURED (short run only): see the comment at the end of this file.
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
  warm_start: false
  greedy: true
#
# Measured on the 2-core dev machine (shared; other jobs were running), 4 generations only
# (`--generations 4`), seed 0, league wall time -> exact exploitability:
#   gen 0  0.4 s  2.374 (uniform)   gen 1  51.7 s  2.883   gen 2  95.9 s  2.241
#   gen 3  176 s  1.940             gen 4  215 s   1.635
# (exact-BR PSRO, leduc_psro_exact.yaml: 3.417, 2.541, 2.967, 1.763 at gens 1-4; it first reaches
# <= 0.5 at generation 39.) The RL responses fall 0.35-0.53 short of the exact best-response value
# at gens 1-2 (one response vs the uniform policy: gap 0.135 with these settings, 0.32 with
# alpha 0.01, 0.22 at 100k steps). At ~40-50 s per generation, 30 min allows ~40 generations, so
# the 0.5 target within 30 min is plausible but NOT verified.
