# QMIX on MPE simple_spread (3 agents, 25-step episodes ending by truncation): a shared agent
# Q-network (id appended, 2x256), a monotonic hypernetwork mixer on the standardised global state,
# team reward = the agents' mean, double Q; PyMARL2's fine-tuned update (Hu et al. 2021): 128
# episodes per gradient step, one step per 8 episodes, Adam 1e-3, TD(lambda) 0.6. VDN: --set
# train.trainer_config.mixer=vdn.
# Result: docs/benchmarks.md, "QMIX on simple_spread";
#   bench/results/ctde_mpe_qmix_spread-h256_s*.json.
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
