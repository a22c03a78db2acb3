# PSRO on Kuhn poker with RLlib's PPO (new API stack) as the oracle: each response is an
# action-masking PPO module trained against the reach-weighted meta-strategy mixture, wrapped as a
# marl policy and tabularised into a member; exact payoffs and exploitability, Nash meta-solver.
# Runs on Ray: the two seats' responses train in parallel (`--executor ray --num-workers 2`).
# No benchmark file.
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
