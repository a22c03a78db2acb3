"""Exploration (seed A13.194–A13.202, A13.234–A13.244): bandits, optimism in finite MDPs, intrinsic rewards.

- `marl.exploration.bandits`: K-armed bandits and ε-greedy, UCB1, Thompson sampling, EXP3,
  vectorised over many runs, with regret tracking and the Lai–Robbins and UCB1 bounds.
- `marl.exploration.optimism`: UCRL2 and R-max on the finite MDPs of the tabular layer, beside
  ε-greedy Q-learning, with regret against the optimal average reward.
- `marl.exploration.intrinsic`: intrinsic rewards as a wrapper of any registered learner
  (``learner: intrinsic``): count and SimHash bonuses, RND, ICM.
"""
