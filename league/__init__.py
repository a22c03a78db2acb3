"""league: populations of agents, payoff tables, matchmaking, and the two league engines (PSRO, self-play) behind one interface (`league.engine`)."""
