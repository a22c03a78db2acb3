# QMIX on MPE simple_spread (3 agents, 25-step episodes ending by truncation): one agent
# Q-network shared by the agents (id appended), a monotonic hypernetwork mixer on the global
# state (all observations), team reward = the mean of the agents' rewards, double Q, episode
# replay of 5000 episodes, 32 episodes per gradient step, one step per 25 env steps (one MPE
# episode, as PyMARL), gamma 0.95, Adam 5e-4, epsilon 1 -> 0.05 over 50k env steps, hard target
# copies every 200 steps. `--set train.trainer_config.mixer=vdn` gives VDN;
# `--set train.trainer_config.recurrent=true` QMIX's GRU agent network (rnn_hidden_dim 64; no
# learning run of it on this scenario yet). Target (issue 5): >= -11 per agent within 2M env
# steps (random -28.2). NOT reached. Measured (seed 0, 2M steps, bench/results/qmix_simple_spread.json,
# final policies on 1000 fresh episodes):
#   this preset (train_frequency 25, gamma 0.95): -18.3 at 200k, -26.2 at 400k, -19.3 at 1M,
#     -14.6 at 1.8M; final -14.56 +- 0.14 (still improving at 2M);
#   train_frequency 100, gamma 0.95: -17.0 at 1M, -16.2 at 2M; final -15.87 +- 0.14;
#   train_frequency 100, gamma 0.99 (bench/ctde_mpe.py, 500k): best -19.5 at 250k, -21.5 at 500k.
# VDN (this preset with trainer_config.mixer=vdn; bench/ctde_mpe.py run qmix_spread --tag vdn, 3 seeds,
# 2M steps, bench/results/ctde_mpe_qmix_spread-vdn_s{0,1,2}.json): final policies on 500 fresh episodes
# -11.25 / -11.41 / -10.90 (+-0.18); 20-episode evaluations >= -11 on seed 0 only (first at 1.75M).
# QMIX options tried on 2026-12-17 (bench/ctde_mpe.py, seed 0 unless said, 20-episode evaluations; stopped early,
# no results files kept): target_tau=0.01: -18.2 at 200k, -22.4 at 400k (seed 1 -23.9, seed 2 -28.8 at 200k);
# its Q_tot on replayed steps rose with the state's largest entry (correlation 0.84) to +30 on average, though
# every reward is negative. standardize_rewards (with or without target_tau): -23 to -24 at 300k.
# normalize_state (Q_tot then stays negative): -19.9 at 400k; with target_tau=0.01 -24.3 at 400k. VDN at the same
# points: -18.2 / -16.7. normalize_state run on to 2M (bench/results/ctde_mpe_qmix_spread-ns_s0.json): -19.1 at 1M,
# -14.3 at 2M, final policy on 500 fresh episodes -14.66 +- 0.19, no better than this preset. None is in this preset.
# td_lambda (TD(lambda) targets over each episode, PyMARL2's; 2026-12-17, seed 0, bench/ctde_mpe.py --set
# trainer_config.td_lambda=0.6 [--set trainer_config.normalize_state=true]): alone, Q_tot turned positive again
# (+13 at 250k) and the policy scored -18.7 at 400k (run stopped, no results file); with normalize_state
# -17.5 at 400k, -15.1 at 1.2M, final policy at 2M -14.76 +- 0.21 on 500 fresh episodes
# (bench/results/ctde_mpe_qmix_spread-l6ns_s0.json): earlier than normalize_state alone, no better at 2M.
train:
  game: mpe/simple_spread?N=3
  game_options:
    max_cycles: 25
  trainer: qmix
  trainer_config:
    train_frequency: 25
    gamma: 0.95
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/qmix_simple_spread
