# QMIX on MPE simple_spread (3 agents, 25-step episodes ending by truncation): one agent
# Q-network shared by the agents (id appended), a monotonic hypernetwork mixer on the global
# state (all observations), team reward = the mean of the agents' rewards, double Q, episode
# replay of 5000 episodes, gamma 0.95, epsilon 1 -> 0.05 over 100k env steps.
# The update follows PyMARL2's fine-tuned QMIX (Hu et al. 2021, "Rethinking the implementation
# tricks and monotonicity constraint in cooperative MARL"): 128 episodes per gradient step,
# Adam 1e-3, TD(lambda) targets with lambda 0.6, a hard target copy every 200 episodes' worth of
# gradient steps (50 steps of one per 4 episodes, train_frequency 100 env steps). normalize_state
# standardises the mixer's state input by running statistics: MPE's raw positions are
# unbounded (SMAC, where PyMARL2 was tuned, gives a normalised state).
# `--set train.trainer_config.mixer=vdn` gives VDN; `--set train.trainer_config.recurrent=true`
# QMIX's GRU agent network (rnn_hidden_dim 64; not measured on this scenario).
# Target (issue 5): >= -11 per agent within 2M env steps (random -28.2).
# Measured (bench/ctde_mpe.py run qmix_spread --tag b128 with these settings as --set overrides,
# 2M env steps, final policy on 500 fresh episodes; bench/results/ctde_mpe_qmix_spread-b128_s*.json):
#   seeds 0 / 1 / 2: -11.65 / -11.81 / -10.42 (+-0.18); 20-episode evaluations >= -11 on seed 2 only
#   (first at 1.95M), best -11.16 / -12.33 / -10.41; 2.0-2.3k CPU-s a run. -11 is reached on 1 of 3 seeds.
# The earlier preset (32 episodes per step, one step per episode, Adam 5e-4, one-step targets,
# copies every 200 steps, epsilon over 50k, raw state; seed 0, bench/results/qmix_simple_spread.json):
#   final -14.56 +- 0.14 on 1000 episodes. Variants of it on seed 0 (bench/results/ctde_mpe_qmix_spread-*_s0.json):
#   normalize_state -14.66; normalize_state + td_lambda 0.6 -14.76; target_tau 0.01 or standardize_rewards
#   stopped at 200-400k, no better. VDN with it, 3 seeds: -11.25 / -11.41 / -10.90.
train:
  game: mpe/simple_spread?N=3
  game_options:
    max_cycles: 25
  trainer: qmix
  trainer_config:
    batch_size: 128
    train_frequency: 100
    learning_rate: 0.001
    td_lambda: 0.6
    normalize_state: true
    target_update_interval: 50
    epsilon_anneal_steps: 100000
    gamma: 0.95
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/qmix_simple_spread
