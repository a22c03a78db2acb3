"""Joint trainers: centralised training with decentralised execution (seed A13.261) and trainers that own their loop.

Each trainer is one readable file (`maddpg.py`, `mappo.py`, `qmix.py`, `dial.py`) and is found by
name through `marl.ctde.registry`.
"""
