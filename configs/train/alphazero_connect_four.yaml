# AlphaZero (A13.217) on OpenSpiel connect four: one network plays both sides with PUCT search
# (marl.planning.mcts) and learns from (s, p_MCTS, z) replay; evaluation is greedy search against
# uniform random play (eval/win_rate_vs_random). bench/alphazero_connect_four.py trains it and plays
# the result against pyspiel's MCTSBot (200 simulations, random rollouts).
# Measured (seed 0, 1 core of the 2-core dev machine): 197k self-play moves in 15 min (886 CPU-s);
# win rate vs MCTSBot(200) 0.50 / 0.30 / 0.65 / 0.65 (20 games) at 3 / 6 / 9 / 12 min, 0.55 (40 games)
# at 15 min: below the 0.8 target, which allows 2 hours of training. A second run meant for 2 hours
# (`bench/alphazero_connect_four.py --minutes 120 --eval-minutes 15 --eval-games 40`, seed 0; it shared
# the machine, 1,845 CPU-s in its first 45 min) was stopped at 45 min because its curve was flat:
# 0.60 / 0.45 / 0.575 at 15 / 30 / 45 min (40 games each; bench/results/alphazero_connect_four_partial.json).
# A third run, `marl train` of this preset with checkpoints (seed 0, 1 core, machine shared), its
# checkpoints evaluated with `bench/alphazero_connect_four.py --checkpoints ... --eval-simulations 100 400`
# (40 games each; bench/results/alphazero_connect_four_checkpoints.json, .png): at 12 / 27 / 41 / 57 /
# 72 min, our search with 100 simulations 0.525 / 0.525 / 0.55 / 0.65 / 0.70, with 400 simulations
# 0.65 / 0.675 / 0.60 / 0.70 / 0.85. The 72-min network on 100 more games (other seeds;
# alphazero_connect_four_checkpoint_final.json): 0.80 with 400 simulations, 0.74 with 200 (the bot's).
train:
  game: openspiel/connect_four
  trainer: alphazero
  trainer_config:
    hidden_sizes: [256, 256]
    num_simulations: 64
    c_puct: 1.5
    search_batch_size: 4
    dirichlet_alpha: 1.0
    dirichlet_epsilon: 0.25
    temperature: 1.0
    temperature_moves: 8
    games_per_step: 8
    buffer_size: 50000
    batch_size: 256
    train_steps: 16
    min_buffer: 1000
    learning_rate: 1.0e-3
    l2: 1.0e-4
    gate_every: 0
    eval_simulations: 100
  num_env_steps: 200000          # self-play moves
  eval_every: 20000
  eval_episodes: 20
  checkpoint_every: 20000
  log_every: 2000
  out: runs/train/alphazero_connect_four
