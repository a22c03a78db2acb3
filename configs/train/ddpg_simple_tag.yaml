# The MADDPG paper's DDPG baseline on simple_tag (predator-prey; 3 adversaries chase 1 faster good
# agent among 2 obstacles): maddpg_simple_tag.yaml with each critic seeing only its own observation
# and action (centralized_critic: false). bench/ctde_head_to_head.py trains it (1M env steps) and plays
# it against the MADDPG run.
# Result: docs/benchmarks.md, "MADDPG and DDPG head to head"; bench/results/ctde_head_to_head.json.
train:
  game: mpe/simple_tag
  game_options:
    max_cycles: 25
  trainer: maddpg
  trainer_config:
    centralized_critic: false
  num_envs: 8
  num_env_steps: 2000000
  eval_every: 50000
  eval_episodes: 20
  checkpoint_every: 200000
  out: runs/train/ddpg_simple_tag
