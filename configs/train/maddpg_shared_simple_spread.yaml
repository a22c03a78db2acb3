# MADDPG (A13.263) on MPE simple_spread with parameter sharing and wider networks:
# maddpg_simple_spread.yaml (the original recipe: lr 1e-2, gamma 0.95, batch 1024, tau 0.01,
# learning from 25,600 rows, one training round per 100 env steps, clip 0.5) with
# shared_parameters: true and 2x128 MLPs instead of 2x64. The three agents are identical, so one
# actor and one centralised critic serve all of them, the agent's one-hot id appended to both
# inputs; each training round still takes one gradient step per agent, so the shared networks take
# three steps a round, on three agents' data and rewards.
# Target (issue 5): >= -12 mean return per agent within 2M env steps (random -28.2).
# Measured (bench/ctde_mpe.py run maddpg_spread --seed S --steps 2000000 --chunk 100000
# --final-episodes 500 --checkpoint-episodes 500 --set trainer_config.shared_parameters=true
# --set "trainer_config.hidden_sizes=[128, 128]" --tag shared-h128, 2026-12-18;
# bench/results/ctde_mpe_maddpg_spread-shared-h128_s{0,1,2}.json; tests/cli/test_train_cli.py
# checks that this file is the recipe preset with those overrides):
#   the 2M policy on 500 held-out episodes, seeds 0 / 1 / 2: -10.59 / -10.60 / -11.16 (+-0.16-0.17);
#   every 100k checkpoint on those episodes: >= -12 first at 500k / 900k / 600k, and at every
#   checkpoint after that. About 2.3k CPU-s a run (three runs sharing the 2 cores).
# Variants, the same protocol:
#   shared parameters with the recipe's 2x64 networks (--tag shared): finals -11.31 / -12.06 / -11.07,
#   checkpoints >= -12 first at 600k / 1.5M / 1.0M (seed 1 at -11.75 to -12.10 from 1.5M), 1.95k CPU-s;
#   at 1M its checkpoints are -11.64 / -12.59 / -11.91, the 2x128 runs' -11.03 / -11.66 / -11.62.
#   The original recipe (maddpg_simple_spread.yaml): finals -11.70 / -12.31 / -10.97, checkpoints
#   >= -12 on seeds 0 and 2 only (from 1.8M / 1.3M); at 1M -12.87 / -13.56 / -12.17.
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
