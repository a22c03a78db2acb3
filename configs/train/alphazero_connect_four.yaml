# AlphaZero (A13.217) on OpenSpiel connect four: one network plays both sides with PUCT search
# (marl.planning.mcts) and learns from (s, p_MCTS, z) replay; evaluation is greedy search against
# uniform play. bench/alphazero_connect_four.py plays its checkpoints against pyspiel's MCTSBot.
# Result: docs/benchmarks.md, "AlphaZero on connect four";
#   bench/results/alphazero_connect_four_checkpoints.json.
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
