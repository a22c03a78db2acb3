"""Per-agent learning algorithms, one readable file each (DESIGN.md, "The learning layer")."""

from marl.learners.tabular import ExpectedSARSA, SARSA, TabularConfig, TabularLearner, TabularPolicy, TabularQLearning

__all__ = ["ExpectedSARSA", "SARSA", "TabularConfig", "TabularLearner", "TabularPolicy", "TabularQLearning"]
