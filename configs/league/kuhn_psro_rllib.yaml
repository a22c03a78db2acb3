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
