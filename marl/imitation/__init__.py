"""Learning from demonstrations (A13.226–A13.233): inverse RL so far (`marl.imitation.maxent_irl`)."""
