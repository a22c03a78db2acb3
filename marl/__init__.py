"""marl: how agents learn. Per-agent learners, CTDE trainers, sampling, checkpoints, executors."""

__version__ = "0.1.0"
