"""The seats of a fixed profile at pyspiel states: drawn actions for playing episodes, probabilities for walks.

`league.approx_exploitability` plays and walks profiles made of these: `TablePlayer` (a table
over information states: a tabular policy file, a league's meta-strategy mixture), `PolicyPlayer`
(a marl policy with ``action_probabilities``, a `marl train` checkpoint, which needs no tree walk)
and `ResponseTable` (a deterministic best response, `league.sampled_response`).
"""

from __future__ import annotations

import bisect
from typing import Any, Protocol, Sequence

import numpy as np

# A PolicyPlayer remembers this many information states' probabilities (its network is frozen).
_POLICY_CACHE = 1_000_000


class Player(Protocol):
    """One seat's frozen behaviour at a pyspiel state: an action drawn for the player to move, or its probabilities."""

    def act(self, state: Any, player: int, rng: np.random.Generator) -> int:
        """A legal action of `player` at `state`, drawn with `rng`."""
        ...

    def probabilities(self, state: Any, player: int) -> Sequence[float]:
        """`player`'s probability of each distinct action at `state` (what walks enumerate)."""
        ...


def _draw(row: list[float], state: Any, player: int, num_actions: int, rng: np.random.Generator) -> int:
    """The action whose cumulative probability `row` (Python floats) first exceeds a uniform draw.

    One bisect, the same index as numpy's searchsorted(side="right") on the same float64 partial
    sums, without its call cost; a draw on a zero-width edge (round-off) takes the last action
    with positive probability.
    """
    action = min(bisect.bisect_right(row, rng.random() * row[-1]), num_actions - 1)
    if not state.legal_actions_mask(player)[action]:
        action = int(np.flatnonzero(np.diff(np.concatenate([[0.0], row])) > 0)[-1])
    return action


class TablePlayer:
    """A seat that plays a table ``{info_state_key: probabilities}`` (a tabular policy, a league mixture)."""

    def __init__(self, table: Any, num_actions: int) -> None:
        """Cumulative rows of `table`, as Python lists (a draw is one bisect)."""
        self.num_actions = int(num_actions)
        self.rows = {key: np.asarray(row, dtype=np.float64).tolist() for key, row in table.items()}
        self.cumulative = {key: np.cumsum(row).tolist() for key, row in self.rows.items()}

    def probabilities(self, state: Any, player: int) -> list[float]:
        """The row of `player`'s information state."""
        from games.openspiel_env import info_state_key

        return self.rows[info_state_key(state, player)]

    def act(self, state: Any, player: int, rng: np.random.Generator) -> int:
        """One draw from the row of `player`'s information state."""
        from games.openspiel_env import info_state_key

        return _draw(self.cumulative[info_state_key(state, player)], state, player, self.num_actions, rng)


class PolicyPlayer:
    """A seat that plays a marl policy with ``action_probabilities(obs, legal_mask)`` (a trained network).

    The policy sees `games.openspiel_env.observation_vector`, as in training. It is frozen, so the
    probabilities of an information state are computed once and remembered (up to a cap).
    """

    def __init__(self, policy: Any, num_actions: int) -> None:
        """Wrap `policy` (a `marl.core.DiscretePolicy`)."""
        self.policy = policy
        self.num_actions = int(num_actions)
        self.rows: dict[str, tuple[list[float], list[float]]] = {}  # key -> (probabilities, their partial sums)

    def _row(self, state: Any, player: int) -> tuple[list[float], list[float]]:
        """The policy's probabilities at `player`'s information state and their partial sums (remembered)."""
        from games.openspiel_env import info_state_key, observation_vector

        key = info_state_key(state, player)
        row = self.rows.get(key)
        if row is None:
            obs = np.asarray(observation_vector(state, player), dtype=np.float32)[None]
            mask = np.asarray(state.legal_actions_mask(player), dtype=np.int8)[None]
            probs = np.asarray(self.policy.action_probabilities(obs, mask), dtype=np.float64)[0]
            row = (probs.tolist(), np.cumsum(probs).tolist())
            if len(self.rows) < _POLICY_CACHE:
                self.rows[key] = row
        return row

    def probabilities(self, state: Any, player: int) -> list[float]:
        """The policy's probabilities at `player`'s information state."""
        return self._row(state, player)[0]

    def act(self, state: Any, player: int, rng: np.random.Generator) -> int:
        """One draw from the policy's probabilities at `player`'s information state."""
        return _draw(self._row(state, player)[1], state, player, self.num_actions, rng)


class ResponseTable:
    """Seat `seat`'s deterministic response: an action per information state, `fallback` where it has none."""

    def __init__(self, actions: dict[str, int], fallback: Player | None, num_actions: int) -> None:
        """`actions` maps information-state keys to actions; `fallback` None plays uniformly over legal actions."""
        self.actions = dict(actions)
        self.fallback = fallback
        self.num_actions = int(num_actions)

    def probabilities(self, state: Any, player: int) -> list[float]:
        """One-hot on the table's action, else the fallback's row (uniform over legal actions without one)."""
        from games.openspiel_env import info_state_key

        action = self.actions.get(info_state_key(state, player))
        if action is not None:
            row = [0.0] * self.num_actions
            row[action] = 1.0
            return row
        if self.fallback is not None:
            return list(self.fallback.probabilities(state, player))
        legal = state.legal_actions(player)
        return [1.0 / len(legal) if a in legal else 0.0 for a in range(self.num_actions)]

    def act(self, state: Any, player: int, rng: np.random.Generator) -> int:
        """The table's action, or a draw from the fallback row (a `league.approx_exploitability.Player`)."""
        from games.openspiel_env import info_state_key

        action = self.actions.get(info_state_key(state, player))
        if action is not None:
            return action
        row = np.asarray(self.probabilities(state, player), dtype=np.float64)
        return int(rng.choice(self.num_actions, p=row / row.sum()))
