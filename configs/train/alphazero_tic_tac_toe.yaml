# AlphaZero (A13.217) on OpenSpiel tic-tac-toe: one network plays both sides with PUCT search
# (marl.planning.mcts) and learns from (s, p_MCTS, z) replay; evaluation is greedy search against
# uniform play. bench/alphazero_tic_tac_toe.py plays the result against an exact minimax player.
# Result: docs/benchmarks.md, "AlphaZero on tic-tac-toe"; bench/results/alphazero_tic_tac_toe.json.
train:
  game: openspiel/tic_tac_toe
  trainer: alphazero
  trainer_config:
    hidden_sizes: [64, 64]
    num_simulations: 50
    c_puct: 1.5
    search_batch_size: 1
    dirichlet_alpha: 1.0
    dirichlet_epsilon: 0.25
    temperature: 1.0
    temperature_moves: 3
    games_per_step: 16
    buffer_size: 20000
    batch_size: 128
    train_steps: 16
    min_buffer: 256
    learning_rate: 1.0e-3
    l2: 1.0e-4
    gate_every: 0
    eval_simulations: 100
  num_env_steps: 60000           # self-play moves
  eval_every: 10000
  eval_episodes: 50
  checkpoint_every: 20000
  log_every: 2000
  out: runs/train/alphazero_tic_tac_toe
