"""Learning from demonstrations (imitation learning, A13.226): inverse RL by maximum entropy so far (`marl.imitation.maxent_irl`)."""
