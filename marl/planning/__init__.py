"""Planning with a model of the game: Monte-Carlo tree search (A13.211-A13.215) and AlphaZero (A13.217).

`marl.planning.mcts` (UCT and PUCT search) and `marl.planning.alphazero` (self-play with PUCT
search distilled into a policy-value network) import pyspiel, since they search OpenSpiel
states; import them from their modules.
"""
