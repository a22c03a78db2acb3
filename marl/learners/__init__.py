"""Per-agent learning algorithms, one readable file each (docs/design.md, "The learning layer").

The deep learners (`dqn`, `pg`, `ppo`, `ddpg`, `td3`, `sac`) import torch, so they are not
imported here: import them from their modules, or build any learner by name through
`marl.learners.registry.build_learner`.
"""

from marl.learners.tabular import ExpectedSARSA, SARSA, TabularConfig, TabularLearner, TabularPolicy, TabularQLearning

__all__ = ["ExpectedSARSA", "SARSA", "TabularConfig", "TabularLearner", "TabularPolicy", "TabularQLearning"]
