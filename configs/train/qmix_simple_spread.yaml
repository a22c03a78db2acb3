# QMIX on MPE simple_spread (3 agents, 25-step episodes ending by truncation): one agent
# Q-network shared by the agents (id appended, 2x256 ReLU MLP), a monotonic hypernetwork mixer on
# the global state (all observations), team reward = the mean of the agents' rewards, double Q,
# episode replay of 5000 episodes, gamma 0.95, epsilon 1 -> 0.05 over 100k env steps.
# The update follows PyMARL2's fine-tuned QMIX (Hu et al. 2021, "Rethinking the implementation
# tricks and monotonicity constraint in cooperative MARL"): 128 episodes per gradient step, one
# gradient step per 8 episodes (train_frequency 200 env steps, PyMARL2's 8 parallel episodes per
# step), Adam 1e-3, TD(lambda) targets with lambda 0.6, a hard target copy every 200 episodes
# (25 gradient steps). normalize_state standardises the mixer's state input by running statistics:
# MPE's raw positions are unbounded (SMAC, where PyMARL2 was tuned, gives a normalised state).
# `--set train.trainer_config.mixer=vdn` gives VDN; `--set train.trainer_config.recurrent=true`
# QMIX's GRU agent network (rnn_hidden_dim 64; not measured on this scenario).
# Target (issue 5): >= -11 per agent within 2M env steps (random -28.2).
# Measured (bench/ctde_mpe.py run qmix_spread --seed S --steps 2000000 --chunk 100000
# --final-episodes 500 --set "trainer_config.hidden_sizes=[256, 256]" --tag h256, the override
# being this preset's network on top of the previous 2x128 one; final policy on 500 fresh episodes;
# bench/results/ctde_mpe_qmix_spread-h256_s*.json, 2026-12-18):
#   seeds 0 / 1 / 2: -9.65 / -9.79 / -10.30 (+-0.15-0.16), and an extra seed 3: -9.80, so >= -11 on
#   4 of 4 seeds. The 20-episode evaluations during training reach -11 first at 1.4M / 1.7M / 1.8M /
#   1.35M. 2.3-2.6k CPU-s a run (two runs sharing the 2 cores).
#   The same recipe with a 2x128 agent network (--tag f200h128; the previous preset), seeds 0-4:
#   -10.11 / -10.67 / -12.22 / -10.66 / -11.34 (3 of 5, mean -10.99), 1.4-1.7k CPU-s. From 1.2M
#   to 2M the 2x256 runs' 20-episode evaluations lead the 2x128 runs' of the same seed at
#   64 of 68 evaluations (by 0.88 on average).
# Earlier settings, all 2M env steps, final policy on 500 fresh episodes:
#   2x64 agent network, one step per 8 episodes (--tag f200), seeds 0 / 1 / 2: -11.27 / -11.49 / -11.58,
#   1.2k CPU-s.
#   2x64, one step per 4 episodes (train_frequency 100, copies every 50 steps; --tag b128), seeds
#   0 / 1 / 2: -11.65 / -11.81 / -10.42, 2.0-2.3k CPU-s.
#   2x64, one step per 2 episodes (train_frequency 50; seeds 0 / 1 stopped at 900k): -17.0 / -20.2 on
#   the 20-episode evaluations where b128 had -14.2 / -17.7; Q_tot rose to -2.4 on seed 1 (over-
#   estimation). One step per 16 episodes (train_frequency 400, seed 1, stopped at 1.2M): -16.6
#   where f200 had -14.2. Neither run was kept.
# The first preset (32 episodes per step, one step per episode, Adam 5e-4, one-step targets,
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
    hidden_sizes: [256, 256]
    batch_size: 128
    train_frequency: 200
    learning_rate: 0.001
    td_lambda: 0.6
    normalize_state: true
    target_update_interval: 25
    epsilon_anneal_steps: 100000
    gamma: 0.95
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/qmix_simple_spread
