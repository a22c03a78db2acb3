"""Learning from demonstrations (imitation learning, A13.226).

- `marl.imitation.demonstrations`: the demonstrations file format, and recording one from any policies;
- `marl.imitation.bc`: behavioural cloning (learner ``bc``);
- `marl.imitation.gail`: GAIL and GAIfO around any generator learner (learners ``gail``, ``gaifo``);
- `marl.imitation.maxent_irl`: maximum-entropy inverse RL on exact tabular models.
"""
