# PSRO on Kuhn poker with RLlib's PPO (new API stack) as the oracle: each response is an RLlib
# action-masking PPO module trained against the reach-weighted meta-strategy mixture (played
# inside the env), wrapped as a marl DiscretePolicy and tabularised into a member. Exact payoffs,
# exact exploitability, Nash meta-solver. Run it on Ray: the two seats' responses train in
# parallel (`--executor ray --num-workers 2`), or locally (each job then starts a 1-CPU Ray).
# MEASURED CURVE: see the comment at the end of this file.
league:
  game: openspiel/kuhn_poker
  meta_solver: nash
  oracle: rllib_ppo
  generations: 3
  seed: 0
  out: runs/league/kuhn_psro_rllib
rllib:
  iterations: 8
  train_batch_size: 1000
  minibatch_size: 250
  num_epochs: 6
  num_envs: 16
  lr: 0.001
  entropy_coeff: 0.01
  hidden: [64, 64]
  greedy: true
executor:
  kind: ray
  num_workers: 2
#
# Measured on the 2-core dev machine (shared), seed 0, one CPU lane:
#   /tmp/marl_heavy .venv/bin/marl league run configs/league/kuhn_psro_rllib.yaml --num-workers 1
# (league wall time from history.jsonl; exact exploitability; 88.5 s for the whole process):
#   gen 0  0.8 s   0.4583 (uniform)        gen 2  58.1 s  0.2222
#   gen 1  33.9 s  0.2500                  gen 3  82.3 s  0.1667
# Exact oracle gaps of the responses: 0 for all of seat 0's, 0.083 then 0 for seat 1's (its
# generation-2 response duplicated generation 1's and was added as a copy). ~12 s per response
# (8 iterations x 1000 env steps); with --num-workers 2 the two seats train at once.
