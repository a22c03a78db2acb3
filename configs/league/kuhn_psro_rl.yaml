# PSRO on Kuhn poker with an RL best-response oracle: tabular Q-learning (marl's tabular_q, keyed
# by the information-state tensor) trained for 20k of its own decisions per response against the
# reach-weighted meta-strategy mixture; exact payoffs, exact exploitability, Nash meta-solver.
# MEASURED CURVE: see the comment at the end of this file.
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
  warm_start: false
  greedy: true
#
# Measured on the 2-core dev machine (shared), `marl league run configs/league/kuhn_psro_rl.yaml`,
# seed 0 (league wall time from history.jsonl; exact exploitability):
#   gen 0  0.425 s  0.4583 (uniform)    gen 4  17.9 s  0.2708
#   gen 1  7.1 s    0.3333              gen 5  21.3 s  0.1000
#   gen 2  10.6 s   0.1833              gen 6  24.6 s  0.0556
#   gen 3  14.2 s   0.1528              gen 7  28.3 s  1.7e-16 (target 0.02 reached; 29.3 s process)
# Seeds 1 and 2: 0.125 at 20 s, 0.032 / 0.038 at 23.5 s, exactly 0 (<1e-16) at gen 7, 27.0 s.
# Each response: ~1.7 s (20k steps of tabular Q-learning). OpenSpiel's PyTorch NFSP: 0.197 at 94 s.
# For comparison, learner: dqn (hidden [64], lr 1e-3, gamma 1, learning_starts 500, target every
# 250, eps 1 -> 0.05 over 5k) at 10k steps per response, seed 0: 0.25 at 9 s, 0.083 at 31 s,
# 0.0625 at 60 s, 0.0417 at 78 s, then stalled at 0.0417 to gen 20 (192 s): its responses repeat.
