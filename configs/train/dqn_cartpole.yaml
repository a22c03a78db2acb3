# Double DQN (A13.144, A13.151) on CartPole-v1, after CleanRL's dqn.py scaled to 100k env steps: a
# 10k replay, a gradient step every 10 env steps, hard target copies every 50 gradient steps,
# epsilon decaying to 0.05 over the first 25k steps. bench/dqn_cartpole.py runs a dueling 3-step
# variant instead (docs/benchmarks.md, "DQN on CartPole"); no benchmark file for this preset.
train:
  game: gym/CartPole-v1
  learner: dqn
  learner_config:
    learning_rate: 2.5e-4
    buffer_size: 10000
    batch_size: 128
    learning_starts: 1000
    train_frequency: 10
    target_update_interval: 50
    epsilon_decay_steps: 25000
    epsilon_end: 0.05
    double: true
  num_env_steps: 100000
  eval_every: 10000
  eval_episodes: 10
  checkpoint_every: 20000
  out: runs/train/dqn_cartpole
