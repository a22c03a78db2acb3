# MADDPG (A13.263) on MPE simple_spread (3 agents, 3 landmarks, 25-step episodes ending by
# truncation): decentralised actors, centralised critics on all observations and actions, the
# original recipe's hyperparameters (MADDPGConfig defaults: lr 1e-2, gamma 0.95, batch 1024,
# tau 0.01, 2x64 MLPs, learning from 25,600 rows, one update per 100 env steps, clip 0.5).
# Target (issue 5): >= -12 mean return per agent within 2M env steps (random -28.2).
# Measured (bench/ctde_mpe.py run maddpg_spread --seed S --steps 2000000 --chunk 100000
# --final-episodes 500; greedy evals over 20 episodes, final policy over 500 fresh ones):
#   seed 0: -25.7 at 50k, -13.4 at 1M, >= -12 first at 2M (-11.53); final -11.70 +- 0.16 (1.4k CPU-s).
#   seeds 1 / 2 (--continue after a CPU-budget stop at 1.3M): >= -12 first at 1.8M / 1.1M, best
#   -11.4 / -10.4; final -12.31 / -10.97 (+-0.17). bench/results/ctde_mpe_maddpg_spread_s{0,1,2}.json.
#   Rerun 2026-12-18 with --checkpoint-episodes 500 (same curves and finals, checked): every 100k
#   checkpoint on the 500 held-out episodes reaches -12 on seed 0 from 1.8M (best -11.61 at 1.9M)
#   and seed 2 from 1.3M, never on seed 1 (best -12.22 at 1.8M): 2 of 3 seeds.
#   An earlier seed-0 run in 50k chunks (another trajectory: each chunk ends in a checkpoint, where the
#   collector restarts) never reached -12: best -12.3 at 1.85M, -13.0 at 2M (commit 6d60e67).
# With shared_parameters: true and 2x128 MLPs (maddpg_shared_simple_spread.yaml, the same protocol):
# finals -10.59 / -10.60 / -11.16, checkpoints >= -12 from 500k / 900k / 600k on; with shared
# parameters alone: finals -11.31 / -12.06 / -11.07, checkpoints >= -12 from 600k / 1.5M / 1.0M.
train:
  game: mpe/simple_spread?N=3
  game_options:
    max_cycles: 25
  trainer: maddpg
  trainer_config: {}
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/maddpg_simple_spread
