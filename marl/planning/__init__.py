"""Planning with a model of the game: Monte-Carlo tree search (A13.211-A13.215, A13.217).

`marl.planning.mcts` imports pyspiel (it searches OpenSpiel states); import it from its module.
"""
