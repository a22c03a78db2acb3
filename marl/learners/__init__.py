"""Per-agent learning algorithms, one readable file each (docs/design.md, "The learning layer").

Each algorithm file is short: its config, then its steps, on two kits — `actor_critic` (PPO,
A2C, REINFORCE; MAPPO too) and `off_policy` (DDPG, TD3, SAC). The deep learners and the kits
(`dqn`, `pg`, `ppo`, `ddpg`, `td3`, `sac`, `actor_critic`, `off_policy`) import torch, so they are
not imported here: import them from their modules, or build any learner by name through
`marl.learners.registry.build_learner`.
"""

from marl.learners.tabular import ExpectedSARSA, SARSA, TabularConfig, TabularLearner, TabularPolicy, TabularQLearning

__all__ = ["ExpectedSARSA", "SARSA", "TabularConfig", "TabularLearner", "TabularPolicy", "TabularQLearning"]
