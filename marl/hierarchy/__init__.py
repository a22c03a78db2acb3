"""Hierarchical reinforcement learning (A13.247): a meta-controller over subgoals and a goal-conditioned controller (h-DQN)."""
