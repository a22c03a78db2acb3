"""league: populations of agents, payoff tables, matchmaking, PSRO and the resumable league loop."""
