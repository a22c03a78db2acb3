"""MiniGrid tasks (the ``minigrid`` package, Farama) as one-agent PettingZoo ParallelEnvs with a flat observation.

A MiniGrid task is a gymnasium env (`games.gym_env.GymParallelEnv` serves it, agent ``"agent_0"``)
whose observation is a dict: the agent's partial view ``image`` (7×7 cells in front of it, 3
integers a cell: object, colour, state), its ``direction`` and a ``mission`` string. For MLP
learners marl serves the view alone, flattened and scaled (`FlatView`):

- ``Box(0, 1, (147,), float32)``: the 7×7×3 view ordered (channel, row, column) — so a
  convolutional torso reads it as a ``[3, 7, 7]`` image (``conv_input_shape: [3, 7, 7]``) —
  each channel divided by its largest index (object 10, colour 5, state 2: minigrid's
  ``OBJECT_TO_IDX``, ``COLOR_TO_IDX``, ``STATE_TO_IDX``). Row 6 is the agent's own row, the
  agent in column 3 facing row 0; the agent's cell shows what it carries (a picked-up key).
- The mission string is left out (each registered task has one mission), and so is the
  direction: the view is already egocentric.

Actions are minigrid's ``Discrete(7)`` (left, right, forward, pickup, drop, toggle, done).
Rewards, termination and seeding are minigrid's: reaching the goal pays 1 − 0.9 × steps /
max_steps and terminates; ``max_steps`` (the registry option, minigrid's own keyword; the
defaults are minigrid's) ends the episode as a truncation; ``reset(seed=s)`` reseeds the layout
generator (DoorKey draws the wall, door, key and start at every reset).

minigrid is an optional extra: building an env without it raises a one-line `GameError` naming
it. `games.catalog` registers a few tasks as ``gym/<id>`` (``gym/MiniGrid-DoorKey-5x5-v0``, ...) and
imports this module only when an env is built, so listing games does not need minigrid.
"""

from __future__ import annotations

import importlib.util
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from games.errors import GameError, GameOptionError
from games.gym_env import GymParallelEnv

__all__ = ["MINIGRID_VERSION", "FlatView", "make_minigrid"]

MINIGRID_VERSION = "3.2.0"
_EXTRA = "pip install 'marl[minigrid]'"


def _require_minigrid() -> None:
    """Import minigrid (it registers its ids with gymnasium), or a one-line GameError naming the extra."""
    if importlib.util.find_spec("minigrid") is None:
        raise GameError(f"MiniGrid games need minigrid {MINIGRID_VERSION}, an optional extra: {_EXTRA}")
    import minigrid  # noqa: F401  (registers the MiniGrid-* ids)


def make_minigrid(name: str, options: dict[str, Any]) -> GymParallelEnv:
    """The MiniGrid task `name` with the registry's resolved `options` (``max_steps``), its view flattened (`FlatView`)."""
    _require_minigrid()
    max_steps = options.get("max_steps")
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps <= 0:
        raise GameOptionError(f"max_steps must be a positive int, got {max_steps!r}")
    unknown = sorted(set(options) - {"max_steps"})
    if unknown:
        raise GameOptionError(f"{name} takes only the option max_steps, got {unknown}")
    env = GymParallelEnv(FlatView(gymnasium.make(name, max_steps=max_steps)))
    env.metadata = dict(env.metadata, name=f"gym_{name}")
    return env


class FlatView(gymnasium.ObservationWrapper):
    """A MiniGrid env whose observation is its 7×7×3 view as 147 float32 in [0, 1] (module docstring)."""

    def __init__(self, env: gymnasium.Env) -> None:
        """Wrap `env`, a MiniGrid env with a ``Dict`` observation holding an ``image`` of shape (W, H, 3)."""
        super().__init__(env)
        from minigrid.core.constants import COLOR_TO_IDX, OBJECT_TO_IDX, STATE_TO_IDX

        image = env.observation_space["image"]  # type: ignore[index]
        width, height, channels = image.shape
        if channels != 3:
            raise GameError(f"expected a MiniGrid view of 3 channels, got shape {image.shape}")
        self.view_shape = (channels, height, width)
        scale = [max(OBJECT_TO_IDX.values()), max(COLOR_TO_IDX.values()), max(STATE_TO_IDX.values())]
        self._scale = 1.0 / np.asarray(scale, dtype=np.float32).reshape(3, 1, 1)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(channels * height * width,), dtype=np.float32)

    def observation(self, observation: Any) -> np.ndarray:
        """minigrid's ``image[column, row, channel]`` as the flat (channel, row, column) vector, scaled."""
        image = np.asarray(observation["image"], dtype=np.float32).transpose(2, 1, 0)
        return np.ascontiguousarray((image * self._scale).reshape(-1), dtype=np.float32)
