# MADDPG (A13.263) on MPE simple_spread with parameter sharing: maddpg_simple_spread.yaml (the original
# recipe) with shared_parameters: true and 2x128 MLPs. One actor and one centralised critic serve the
# three identical agents (one-hot id appended); each training round takes one step per agent.
# Result: docs/benchmarks.md, "MADDPG with shared parameters on simple_spread";
#   bench/results/ctde_mpe_maddpg_spread-shared-h128_s*.json.
train:
  game: mpe/simple_spread?N=3
  game_options:
    max_cycles: 25
  trainer: maddpg
  trainer_config:
    shared_parameters: true
    hidden_sizes: [128, 128]
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/maddpg_shared_simple_spread
