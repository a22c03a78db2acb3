# Minimax-Q (Littman 1994) for both players of Littman's soccer (4x5 grid, a draw with probability
# 0.1 after each step, gamma 0.9): each player learns Q(s, a, o) over joint actions and plays the
# maximin strategy of its stage game, one matrix-game LP per update; epsilon 0.2 uniform exploration,
# alpha 1 decaying to 0.01 over the run (Littman: over 10^6 steps; here 0.01 ** (1 / 300000) per step).
# Result: bench/results/markov_q.json, "soccer" / "minimax_q" (Littman's challenger protocol, the same
# settings): the start-state values come within 0.015 of the Shapley values (+-0.1315), a learned
# challenger wins 73% of decided games against the frozen A (independent Q: 100%); docs/benchmarks.md.
train:
  game: markov/soccer
  trainer: minimax_q
  trainer_config:
    gamma: 0.9
    epsilon: 0.2
    step_size: decay
    alpha: 1.0
    alpha_decay: 0.9999846496
  num_env_steps: 300000
  steps_per_update: 100
  eval_every: 50000
  eval_episodes: 100
  checkpoint_every: 50000
  out: runs/train/minimax_q_soccer
