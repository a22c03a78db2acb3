# QMIX on MPE simple_spread (3 agents, 25-step episodes ending by truncation): one agent
# Q-network shared by the agents (id appended), a monotonic hypernetwork mixer on the global
# state (all observations), team reward = the mean of the agents' rewards, double Q, episode
# replay of 5000 episodes, 32 episodes per step, one step per 100 env steps (4 episodes), Adam 5e-4, epsilon
# 1 -> 0.05 over 50k env steps, hard target copies every 200 steps (QMIXConfig defaults).
# `--set train.trainer_config.mixer=vdn` gives VDN; `--set train.trainer_config.recurrent=true`
# QMIX's GRU agent network (rnn_hidden_dim 64; no learning run of it on this scenario yet). Target (issue 5): >= -11 per agent within
# 2M env steps (random -28.2). Measured: bench/results/ctde_mpe.json (bench/ctde_mpe.py).
# Measured (bench/ctde_mpe.py, seed 0, 244 CPU-s, stopped at 500k steps, not 2M): -26.7 at 50k,
# best -19.5 at 250k, -21.5 at 500k (random -26.5); -11 not reached. With gamma 0.95 (seed 0, 2M steps,
# bench/results/qmix_simple_spread.json): -20.6 at 200k, -17.0 at 1M, -16.2 at 2M; final policy
# -15.87 on 1000 episodes: -11 not reached either.
train:
  game: mpe/simple_spread?N=3
  game_options:
    max_cycles: 25
  trainer: qmix
  trainer_config:
    train_frequency: 100
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/qmix_simple_spread
