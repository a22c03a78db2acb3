"""The switch riddle of DIAL (Foerster et al. 2016, "Learning to Communicate with Deep Multi-Agent
Reinforcement Learning"; seed A13.264, Communication Systems (DIAL)) as a PettingZoo ParallelEnv.

n prisoners are held apart. Every day the warden brings one of them, chosen uniformly at random,
into an interrogation room with a light switch. The prisoner in the room may tell the warden that
every prisoner has now been in the room. If that is true, all go free; if not, all are punished.
The switch is the only channel between prisoners: a 1-bit message from each day's visitor to the
next day's visitor. The warden gives up after 4n - 6 days.

Dynamics (exact; a batched re-implementation must match them in distribution)
------------------------------------------------------------------------------
Agents ``prisoner_0 .. prisoner_{n-1}``; horizon ``T = 4n - 6`` days, numbered ``t = 0 .. T-1``;
``2 <= n <= MAX_PRISONERS``.

- ``reset(seed)``: the schedule of visitors ``X_0 .. X_{T-1}`` is drawn at once, i.i.d. uniform
  on {0, .., n-1}, as ``rng.integers(0, n, size=T)`` from the env's ``np.random.Generator``
  (re-created from ``seed`` when a seed is given; otherwise the stream continues). The switch
  starts off: ``b_0 = 0``. ``reset(options={"visits": [...]})`` fixes the schedule instead (for
  tests and for comparing implementations); other option keys are ignored.
- Observation of prisoner i on day t: float32 ``[in_room, bit, day]`` with
  ``in_room = 1[X_t = i]``, ``bit = in_room * b_t`` (only the visitor sees the switch) and
  ``day = t / T``. The day stands in for what DIAL's agents learn from their recurrent state
  (their networks step once per day); it lies in [0, (T-1)/T] while the episode runs.
- Action of prisoner i: Discrete(4), ``a = 2 * tell + message`` (`encode_action` /
  `decode_action`): ``tell`` in {0: none, 1: tell} is the environment action, ``message`` the bit
  left on the switch for tomorrow's visitor. Only the visitor's action has any effect; the
  others' actions are ignored (they are not illegal, so there is no action mask — the in_room
  bit of the observation says whose action counts). A DIAL trainer routes its real-valued
  messages itself (yesterday's visitor to today's) and can send ``message = 0``; RIAL and
  scripted agents use the bit.
- Step on day t with the visitor's ``(tell, message)``:
  if ``tell = 1`` the episode *terminates* with the shared reward +1 when every prisoner is in
  ``{X_0, .., X_t}``, else -1; otherwise ``b_{t+1} = message`` and, when ``t = T - 1``, the
  episode *terminates* with reward 0 (the warden's deadline), else the reward is 0 and day
  t + 1 begins. Every agent receives the same reward and the same termination / truncation.
- The observation returned with the end of an episode (day t) is ``[0, 0, (t + 1) / T]`` for
  everyone; after the deadline that is ``[0, 0, 1]``, a value no live day shows.

The deadline is a *termination*, not a truncation: it is a rule of the riddle (the day is
observed and the reward depends on it), so the value after it is exactly 0 and nothing may be
bootstrapped there (DIAL, gamma = 1, does not). A PettingZoo-style truncation would make
generic learners bootstrap from the never-trained observation ``[0, 0, 1]``.

`oracle_value(n)` is the probability that all n prisoners have visited within the T days: the
return of an omniscient teller, which DIAL uses to normalise rewards (0.7407 for n = 3,
0.7806 for n = 4).
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from games.errors import GameError, GameOptionError, PolicyError

NONE = 0
TELL = 1
MIN_PRISONERS = 2
# No property of the riddle stops at 100; the bound catches typos such as n=3000 that would
# build thousands of agents. DIAL's experiments use n = 3 and n = 4.
MAX_PRISONERS = 100


def _check_n(n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise GameOptionError(f"switch riddle option 'n' must be an int, got {n!r}")
    if not MIN_PRISONERS <= int(n) <= MAX_PRISONERS:
        raise GameOptionError(
            f"switch riddle option 'n' must be in [{MIN_PRISONERS}, {MAX_PRISONERS}], got {int(n)}"
        )
    return int(n)


def horizon(n: int) -> int:
    """Number of days of the n-prisoner riddle, 4n - 6 (DIAL's episode length)."""
    return 4 * _check_n(n) - 6


def encode_action(tell: int, message: int) -> int:
    """The Discrete(4) action for an environment action (0 none, 1 tell) and a message bit."""
    if tell not in (NONE, TELL) or message not in (0, 1):
        raise PolicyError(
            f"switch riddle action needs tell and message in {{0, 1}}, got {tell!r}, {message!r}"
        )
    return 2 * int(tell) + int(message)


def decode_action(action: int) -> tuple[int, int]:
    """``(tell, message)`` of a Discrete(4) action."""
    value = _as_action(action)
    return value // 2, value % 2


def _as_action(action: Any) -> int:
    if isinstance(action, np.ndarray) and action.size == 1:
        action = action.reshape(()).item() if np.issubdtype(action.dtype, np.integer) else action
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
        raise PolicyError(f"switch riddle actions are ints in [0, 3], got {action!r}")
    if not 0 <= int(action) <= 3:
        raise PolicyError(f"switch riddle actions are ints in [0, 3], got {int(action)}")
    return int(action)


def oracle_value(n: int) -> float:
    """Probability that all n prisoners visit within 4n - 6 uniform random days (exact DP)."""
    n = _check_n(n)
    # distinct[k] = P(exactly k distinct prisoners have visited); day 0 brings the first one.
    # Each further day adds a new prisoner with probability (n - k) / n.
    distinct = [Fraction(0)] * (n + 1)
    distinct[1] = Fraction(1)
    for _ in range(4 * n - 6 - 1):
        following = [Fraction(0)] * (n + 1)
        for k in range(1, n + 1):
            if distinct[k]:
                following[k] += distinct[k] * Fraction(k, n)
                if k < n:
                    following[k + 1] += distinct[k] * Fraction(n - k, n)
        distinct = following
    return float(distinct[n])


class SwitchRiddleEnv(ParallelEnv):
    """DIAL's n-prisoner switch riddle as a ParallelEnv (dynamics in the module docstring)."""

    metadata = {"name": "switch_riddle_v0", "render_modes": ["ansi"], "is_parallelizable": True}

    def __init__(self, n: int = 3, render_mode: str | None = None) -> None:
        self.n = _check_n(n)
        if render_mode not in (None, "ansi"):
            raise GameOptionError(f"switch riddle render_mode must be None or 'ansi', got {render_mode!r}")
        self.render_mode = render_mode
        self.horizon = 4 * self.n - 6
        self.possible_agents = [f"prisoner_{i}" for i in range(self.n)]
        self.agents: list[str] = []
        # One space object per agent, so that seeding one agent's space leaves the others alone.
        self.observation_spaces = {
            agent: spaces.Box(0.0, 1.0, shape=(3,), dtype=np.float32) for agent in self.possible_agents
        }
        self.action_spaces = {agent: spaces.Discrete(4) for agent in self.possible_agents}
        # Global state for centralised critics: one-hot visitor, visited flags, switch bit, day.
        self.state_space = spaces.Box(0.0, 1.0, shape=(2 * self.n + 2,), dtype=np.float32)
        self._rng: np.random.Generator | None = None
        self._schedule = np.zeros(self.horizon, dtype=np.int64)
        self._visited = np.zeros(self.n, dtype=bool)
        self._day = 0
        self._bit = 0
        self._running = False

    def observation_space(self, agent: str) -> spaces.Box:
        """Box(0, 1, (3,)) float32: ``[in_room, switch bit, day / T]``."""
        return self.observation_spaces[self._known(agent)]

    def action_space(self, agent: str) -> spaces.Discrete:
        """Discrete(4): ``2 * tell + message``."""
        return self.action_spaces[self._known(agent)]

    def _known(self, agent: str) -> str:
        if agent not in self.observation_spaces:
            raise PolicyError(f"the {self.n}-prisoner switch riddle has no agent {agent!r}")
        return agent

    # -- inspection (for tests, metrics and comparing implementations) ------------------------

    @property
    def day(self) -> int:
        """Index of the current day (after the end: the day after the last one played)."""
        return self._day

    @property
    def schedule(self) -> np.ndarray:
        """This episode's visitors, one prisoner index per day (a copy)."""
        return self._schedule.copy()

    @property
    def visited(self) -> np.ndarray:
        """Which prisoners have been in the room so far, today's visitor included (a copy)."""
        return self._visited.copy()

    @property
    def all_visited(self) -> bool:
        """True when every prisoner has been in the room."""
        return bool(self._visited.all())

    @property
    def prisoner_in_room(self) -> str | None:
        """The agent in the room today; None when no episode is running."""
        return self.possible_agents[int(self._schedule[self._day])] if self._running else None

    # -- the ParallelEnv API ------------------------------------------------------------------

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """Start an episode: draw the visitors of all T days (or take ``options["visits"]``)."""
        if seed is not None or self._rng is None:
            self._rng = np.random.default_rng(seed)
        visits = (options or {}).get("visits")
        if visits is None:
            self._schedule = self._rng.integers(0, self.n, size=self.horizon)
        else:
            self._schedule = self._checked_visits(visits)
        self._day = 0
        self._bit = 0
        self._visited = np.zeros(self.n, dtype=bool)
        self._visited[self._schedule[0]] = True
        self._running = True
        self.agents = self.possible_agents[:]
        return self._observations(), {agent: {} for agent in self.agents}

    def _checked_visits(self, visits: Any) -> np.ndarray:
        schedule = np.asarray(visits)
        if (
            schedule.shape != (self.horizon,)
            or not np.issubdtype(schedule.dtype, np.integer)
            or schedule.min() < 0
            or schedule.max() >= self.n
        ):
            raise GameOptionError(
                f"reset option 'visits' must be {self.horizon} prisoner indices "
                f"in [0, {self.n - 1}], got {visits!r}"
            )
        return schedule.astype(np.int64)

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Apply today's visitor's action; see the module docstring for the exact rule."""
        if not self._running:
            raise GameError("switch riddle: step() called with no episode running; call reset() first")
        for agent, action in actions.items():
            if agent not in self.agents:
                raise PolicyError(f"switch riddle: action for unknown or finished agent {agent!r}")
            _as_action(action)
        visitor = self.possible_agents[int(self._schedule[self._day])]
        if visitor not in actions:
            raise PolicyError(f"switch riddle: no action for {visitor!r}, the prisoner in the room")
        tell, message = decode_action(actions[visitor])

        terminated = truncated = False  # the riddle never truncates: its deadline is a rule
        reward = 0.0
        if tell == TELL:
            # Today's visitor is already in `_visited`, so a first-time visitor may tell correctly.
            reward = 1.0 if self._visited.all() else -1.0
            terminated = True
        else:
            self._bit = message
            terminated = self._day == self.horizon - 1
        self._day += 1
        self._running = not (terminated or truncated)
        if self._running:
            self._visited[self._schedule[self._day]] = True

        live = self.agents
        observations = self._observations() if self._running else self._final_observations()
        rewards = {agent: reward for agent in live}
        terminations = {agent: terminated for agent in live}
        truncations = {agent: truncated for agent in live}
        infos: dict[str, dict] = {agent: {} for agent in live}
        if not self._running:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _observations(self) -> dict[str, np.ndarray]:
        day = np.float32(self._day / self.horizon)
        visitor = int(self._schedule[self._day])
        observations = {}
        for index, agent in enumerate(self.possible_agents):
            in_room = index == visitor
            observations[agent] = np.array(
                [float(in_room), float(self._bit) if in_room else 0.0, day], dtype=np.float32
            )
        return observations

    def _final_observations(self) -> dict[str, np.ndarray]:
        day = np.float32(self._day / self.horizon)
        return {agent: np.array([0.0, 0.0, day], dtype=np.float32) for agent in self.agents}

    def state(self) -> np.ndarray:
        """Global state ``[one-hot visitor (n), visited (n), switch bit, day / T]`` as float32."""
        state = np.zeros(2 * self.n + 2, dtype=np.float32)
        if self._running:
            state[int(self._schedule[self._day])] = 1.0
            state[2 * self.n] = float(self._bit)
        state[self.n : 2 * self.n] = self._visited
        state[2 * self.n + 1] = self._day / self.horizon
        return state

    def render(self) -> str | None:
        """A one-line text picture of the day (render_mode 'ansi'); None otherwise."""
        if self.render_mode != "ansi":
            return None
        if not self._running:
            return f"day {self._day}/{self.horizon}: over, {int(self._visited.sum())}/{self.n} visited"
        return (
            f"day {self._day}/{self.horizon}: {self.prisoner_in_room} in the room, switch {self._bit}, "
            f"{int(self._visited.sum())}/{self.n} visited"
        )

    def close(self) -> None:
        """Nothing to release."""
