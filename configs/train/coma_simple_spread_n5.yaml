# COMA on MPE simple_spread with five agents and five landmarks: coma_simple_spread.yaml (read it for
# the method and every hyperparameter) with N=5 and nothing else changed. With five agents sharing
# one team reward, an agent's own action explains less of it than with three, the case the
# counterfactual baseline is built for.
# Its baseline is configs/train/iac_simple_spread_n5.yaml.
# Result: docs/benchmarks.md, "COMA and independent actor-critic on simple_spread"; bench/results/coma_n5.json (bench/coma.py --agents 5).
train:
  game: mpe/simple_spread?N=5
  game_options:
    max_cycles: 25
  trainer: coma
  trainer_config:
    rollout_steps: 200           # env steps: 8 envs x 25 steps, one episode per env; 1000 agent rows
    minibatch_size: 100          # agent rows per critic step: 10 critic steps per iteration
    actor_learning_rate: 2.0e-3
    critic_learning_rate: 1.0e-3
    gamma: 0.95
    td_lambda: 0.8
  num_envs: 8
  num_env_steps: 400000
  eval_every: 25000
  eval_episodes: 20
  checkpoint_every: 100000
  out: runs/train/coma_simple_spread_n5
