"""Model-free learners of two-player Markov games: minimax-Q, Nash-Q and friend-or-foe Q.

A Markov game (seed A13.259) is (N, S, A, P, R, γ) with the joint action a = (a_1, a_2); a
Nash equilibrium (A13.260) is a profile no player improves on alone, and in an antagonistic
(zero-sum) game it is the minimax solution that self-play targets (A13.262). The three
learners below are Q-learning (A13.124) lifted to Markov games: each player i keeps
Q_i(s, a_1, a_2) over *joint* actions, and the max over a' of Q-learning's target becomes the
value of the stage game the Q tables define at s':

    Q_i(s, a_1, a_2) ← Q_i(s, a_1, a_2) + α [ r_i + γ (1 − terminated) · V_i(s') − Q_i(s, a_1, a_2) ]

- **minimax-Q** (Littman 1994, "Markov games as a framework for multi-agent reinforcement
  learning"): V_i(s) = max_{π_i} min_{a_-i} Σ_{a_i} π_i(a_i) Q_i(s, a_i, a_-i), the value of the
  zero-sum matrix game Q_i(s) (one LP per update, `games.nash.zero_sum_lp`); player i acts by its
  maximin strategy π_i(s).
- **Nash-Q** (Hu & Wellman 2003, "Nash Q-learning for general-sum stochastic games", JMLR 4):
  (V_1(s), V_2(s)) are the payoffs of a Nash equilibrium (π_1, π_2) of the bimatrix stage game
  (Q_1(s), Q_2(s)); both players' tables are learned (each sees both rewards) and each acts by its
  part of that equilibrium. The equilibrium is chosen deterministically and without Gambit (the
  optional extra): the pure equilibria (`games.nash.pure_equilibria`) with the largest payoff sum,
  the first in lexicographic order among ties; a stage game with none is solved by support
  enumeration (`support_enumeration`, every pair of equal-size supports), again keeping the
  largest payoff sum. One trainer holds both tables, so both players select the same equilibrium.
- **friend-or-foe Q** (Littman 2001, "Friend-or-foe Q-learning in general-sum games"): each player
  labels the other a friend — V_i(s) = max_{a_1, a_2} Q_i(s, a_1, a_2), acting by its part of the
  first maximising joint action — or a foe — V_i(s) as in minimax-Q.

Why a joint trainer (A13.261's centralised training): each update needs the other player's
action, which a per-agent `marl.core.Learner` never sees. The trainer aligns the two agents'
rows by (env copy, episode, step) (`marl.ctde.maddpg.JointRows`) and keys one table by the state
(the first agent's observation; in marl's Markov-game env every agent observes the state's
one-hot, `games.markov_model.MarkovGameEnv`). Policies are decentralised: agent i's policy maps
the state to π_i(s), mixed with ε-uniform exploration while training. States with per-state
action sets restrict each stage game to the legal rows and columns.

After each update of Q(s, ·) the stage game at s is solved again and V(s), π(s) are stored, so
the value used for s' is always that of the current Q(s') (Littman's order of updates). Step
sizes: ``step_size: decay`` uses α_t = alpha · alpha_decay^t over the t updates so far (Littman:
α_0 = 1, decay 10^(log10(0.01)/10^6) per step); ``visits`` uses α = 1/n(s, a_1, a_2), the visits of
the joint action (Hu & Wellman).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

import numpy as np
from gymnasium import spaces

from games.nash import pure_equilibria, zero_sum_lp
from marl.buffers import transitions_from_state, transitions_state
from marl.core import AgentID, GameHandle, Transitions
from marl.ctde.maddpg import JointRows
from marl.errors import CheckpointError, ConfigError
from marl.learners.tabular import table_keys
from marl.play import sample_actions
from marl.schema import validate

__all__ = [
    "FriendOrFoeQ",
    "FriendOrFoeQConfig",
    "JointQLearner",
    "MarkovQConfig",
    "MinimaxQ",
    "MinimaxQConfig",
    "NashQ",
    "NashQConfig",
    "StagePolicy",
    "maximin",
    "stage_nash",
    "support_enumeration",
]

# Payoff differences below this fraction of the matrix's scale count as ties (round-off of Q sums).
_TIE = 1e-12
# How far an equilibrium found by support enumeration may miss its conditions (probabilities, gains).
_SUPPORT_TOL = 1e-9


# --- stage games ------------------------------------------------------------------------------------


def maximin(matrix: np.ndarray) -> tuple[float, np.ndarray]:
    """Value and a maximin strategy of the zero-sum matrix game `matrix` (row player's payoffs).

    A pure saddle point (max_i min_j = min_j max_i) is read off directly, with the strategy
    uniform over the rows that guarantee the value; any other game is solved by the LP
    (`games.nash.zero_sum_lp`, HiGHS).
    """
    m = np.asarray(matrix, dtype=np.float64)
    row_min = m.min(axis=1)
    lower, upper = float(row_min.max()), float(m.max(axis=0).min())
    tol = _TIE * max(1.0, float(np.abs(m).max()))
    if upper - lower <= tol:
        rows = (row_min >= lower - tol).astype(np.float64)
        return lower, rows / rows.sum()
    value, row, _ = zero_sum_lp(m)
    return float(value), row


def support_enumeration(a: np.ndarray, b: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Nash equilibria (x, y) of the bimatrix game (a, b) with supports of equal size, smallest supports first.

    For supports I, J with |I| = |J| = k, y makes the row player indifferent on I
    (a[I, J] y_J = u, Σ y = 1) and x the column player on J (x_I b[I, J] = w, Σ x = 1); a pair is
    kept when both are distributions and no action outside the supports pays more. Every
    nondegenerate game has all its equilibria among these (von Stengel 2007, "Equilibrium
    computation for two-player games in strategic and extensive form"), and the stage games here
    have at most a handful of actions (5x5 in soccer: 251 support pairs, solved as one batch per k).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    n, m = a.shape
    scale = max(1.0, float(np.abs(a).max()), float(np.abs(b).max()))
    found: list[tuple[np.ndarray, np.ndarray]] = []
    for k in range(1, min(n, m) + 1):
        pairs = list(itertools.product(itertools.combinations(range(n), k), itertools.combinations(range(m), k)))
        rows = np.array([p[0] for p in pairs], dtype=np.int64)  # [P, k]
        cols = np.array([p[1] for p in pairs], dtype=np.int64)
        y = _indifferent(a[rows[:, :, None], cols[:, None, :]], scale)  # the row player indifferent on I
        x = _indifferent(b[rows[:, :, None], cols[:, None, :]].transpose(0, 2, 1), scale)  # the column player on J
        full_x, full_y = np.zeros((len(pairs), n)), np.zeros((len(pairs), m))
        np.put_along_axis(full_x, rows, x, axis=1)
        np.put_along_axis(full_y, cols, y, axis=1)
        row_payoffs, col_payoffs = full_y @ a.T, full_x @ b  # [P, n], [P, m]
        on_rows = np.take_along_axis(row_payoffs, rows, axis=1).min(axis=1)
        on_cols = np.take_along_axis(col_payoffs, cols, axis=1).min(axis=1)
        stable = ((row_payoffs.max(axis=1) <= on_rows + _SUPPORT_TOL * scale)
                  & (col_payoffs.max(axis=1) <= on_cols + _SUPPORT_TOL * scale)
                  & np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1))
        found.extend((full_x[p], full_y[p]) for p in np.flatnonzero(stable))
    return found


def _indifferent(blocks: np.ndarray, scale: float) -> np.ndarray:
    """Per block [P, k, k], the distribution z over its columns giving every row the same payoff; NaN where there is none."""
    count, k, _ = blocks.shape
    systems = np.zeros((count, k + 1, k + 1))
    systems[:, :k, :k] = blocks
    systems[:, :k, k] = -1.0  # block z - u = 0
    systems[:, k, :k] = 1.0  # Σ z = 1
    rhs = np.zeros(k + 1)
    rhs[k] = 1.0
    solutions = np.linalg.pinv(systems) @ rhs  # least squares; singular systems included
    solved = np.abs(systems @ solutions[..., None] - rhs[:, None]).max(axis=(1, 2)) <= _SUPPORT_TOL * scale
    z = solutions[:, :k]
    valid = solved & (z.min(axis=1) >= -_SUPPORT_TOL)
    z = np.clip(z, 0.0, None)
    totals = z.sum(axis=1, keepdims=True)
    valid &= totals[:, 0] > 0
    return np.where(valid[:, None], z / np.where(totals > 0, totals, 1.0), np.nan)


def stage_nash(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nash-Q's stage equilibrium of the bimatrix game (a, b): (payoffs [2], x, y); see the module docstring.

    The pure equilibria with the largest payoff sum (the first in lexicographic order among ties);
    without a pure equilibrium, the support-enumeration equilibrium with the largest payoff sum.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    pure = pure_equilibria(np.stack([a, b]))
    if pure:
        best = max(pure, key=lambda joint: (a[joint] + b[joint], [-i for i in joint]))
        x, y = np.eye(a.shape[0])[best[0]], np.eye(a.shape[1])[best[1]]
        return np.array([a[best], b[best]]), x, y
    candidates = support_enumeration(a, b)
    if not candidates:
        raise ConfigError(f"no Nash equilibrium found by support enumeration in the degenerate stage game {np.stack([a, b]).tolist()}")
    payoffs = [np.array([x @ a @ y, x @ b @ y]) for x, y in candidates]
    best_index = max(range(len(candidates)), key=lambda i: (float(payoffs[i].sum()), -i))
    x, y = candidates[best_index]
    return payoffs[best_index], x, y


# --- configuration ---------------------------------------------------------------------------------


@dataclass
class MarkovQConfig:
    """What the joint-action Q-learners share: discount, step sizes, exploration, initial Q."""

    section = "markov_q"

    gamma: float = field(default=0.9, metadata={"min": 0.0, "max": 1.0})  # discount γ
    # "decay": α_t = alpha · alpha_decay^t after t updates; "visits": α = 1/n(s, a_1, a_2).
    step_size: str = field(default="decay", metadata={"choices": ("decay", "visits")})
    alpha: float = field(default=1.0, metadata={"min": 0.0, "exclusive_min": True, "max": 1.0})
    alpha_decay: float = field(default=1.0, metadata={"min": 0.0, "exclusive_min": True, "max": 1.0})
    epsilon: float = field(default=0.2, metadata={"min": 0.0, "max": 1.0})  # exploring: uniform with probability ε
    # Q of a state not met yet: any finite number.
    initial_q: float = field(default=0.0, metadata={"min": -math.inf, "exclusive_min": True, "max": math.inf, "exclusive_max": True})

    def __post_init__(self) -> None:
        """Check every field against its bounds (errors name the section)."""
        validate(self, self.section)


@dataclass
class MinimaxQConfig(MarkovQConfig):
    """Minimax-Q (Littman 1994); defaults are his soccer run: γ 0.9, ε 0.2, α 1 decaying to 0.01 over 10^6 steps."""

    section = "minimax_q"

    alpha_decay: float = field(default=0.9999954, metadata={"min": 0.0, "exclusive_min": True, "max": 1.0})


@dataclass
class NashQConfig(MarkovQConfig):
    """Nash-Q (Hu & Wellman 2003); defaults are their grid-game run: γ 0.99, α = 1/visits, uniformly random play."""

    section = "nash_q"

    gamma: float = field(default=0.99, metadata={"min": 0.0, "max": 1.0})
    step_size: str = field(default="visits", metadata={"choices": ("decay", "visits")})
    epsilon: float = field(default=1.0, metadata={"min": 0.0, "max": 1.0})


@dataclass
class FriendOrFoeQConfig(MarkovQConfig):
    """Friend-or-foe Q (Littman 2001): ``relation`` says how each player treats the other."""

    section = "fof_q"

    relation: str = field(default="foe", metadata={"choices": ("friend", "foe")})


# --- policies --------------------------------------------------------------------------------------


class StagePolicy:
    """One agent's stage-game strategy per state, mixed with ε-uniform exploration (a `marl.core.DiscretePolicy`).

    States the table has not met are played uniformly over the legal actions.
    """

    def __init__(self, index: dict[Any, int], strategies: np.ndarray, epsilon: float) -> None:
        """Use `strategies[index[key]]` for known states (the arguments are not copied)."""
        self._index = index
        self._strategies = strategies
        self.epsilon = float(epsilon)
        self.num_actions = int(strategies.shape[1])

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """(1 − ε) π(s) + ε · uniform over the legal actions, `[B, A]`."""
        keys, _ = table_keys(obs)
        legal = np.ones((len(keys), self.num_actions)) if legal_mask is None else (
            np.asarray(legal_mask).reshape(len(keys), self.num_actions) > 0).astype(np.float64)
        uniform = legal / legal.sum(axis=1, keepdims=True)
        rows = np.fromiter((self._index.get(key, -1) for key in keys), dtype=np.int64, count=len(keys))
        known = rows >= 0
        if not known.any():
            return uniform
        strategies = uniform.copy()
        strategies[known] = self._strategies[rows[known]] * legal[known]
        probs = (1.0 - self.epsilon) * strategies + self.epsilon * uniform
        return probs / probs.sum(axis=1, keepdims=True)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """One action per observation, drawn from `action_probabilities` with `rng`."""
        return sample_actions(self.action_probabilities(obs, legal_mask), rng)


# --- the kit ---------------------------------------------------------------------------------------


class JointQLearner:
    """Tabular Q_i(s, a_1, a_2) for both players of a two-player game, one stage game solved per update.

    Subclasses define `stage_solution`: the values and strategies of the stage game at a state.
    A `marl.core.JointLearner`; ``JointQLearner(config, game, seed)`` as every joint trainer
    (`marl.ctde.registry`). `seed` is unused: the learners draw nothing (actions are drawn by the
    collector's generator).
    """

    algorithm = "joint_q"

    def __init__(self, config: MarkovQConfig, game: GameHandle, seed: int) -> None:
        """Empty tables for `game`'s two agents (ConfigError unless there are two with Discrete actions)."""
        del seed
        self.config = config
        self.agents: list[AgentID] = list(game.agents)
        if len(self.agents) != 2:
            raise ConfigError(f"train.trainer: {self.algorithm} is for two-player games; {game.game_id} has {len(self.agents)} agents")
        for agent in self.agents:
            if not isinstance(game.action_spaces[agent], spaces.Discrete):
                raise ConfigError(f"train.trainer: {self.algorithm} needs Discrete actions, {agent} has {game.action_spaces[agent]}")
        self.trained_agents = list(self.agents)
        self.num_actions = tuple(int(game.action_spaces[a].n) for a in self.agents)
        self.rows = JointRows(self.agents)
        self._queue: list[dict[AgentID, Transitions]] = []
        self._index: dict[Any, int] = {}
        self._num_states = 0
        self._allocate(0, 0)
        self.num_updates = 0
        self.alpha = float(config.alpha)
        self._policies: dict[bool, dict[AgentID, StagePolicy]] = {}

    # --- the tables -----------------------------------------------------------------------------

    def _allocate(self, capacity: int, width: int) -> None:
        n0, n1 = self.num_actions
        old = self._num_states
        grown = {
            "_states": np.zeros((capacity, width)),
            "_q": np.full((capacity, 2, n0, n1), float(self.config.initial_q)),
            "_visits": np.zeros((capacity, n0, n1), dtype=np.int64),
            "_values": np.zeros((capacity, 2)),
            "_strategy0": np.zeros((capacity, n0)),
            "_strategy1": np.zeros((capacity, n1)),
            "_legal0": np.ones((capacity, n0), dtype=bool),
            "_legal1": np.ones((capacity, n1), dtype=bool),
        }
        for name, array in grown.items():
            if old:
                array[:old] = getattr(self, name)[:old]
            setattr(self, name, array)

    @property
    def num_states(self) -> int:
        """Number of distinct states in the tables."""
        return self._num_states

    def _rows_for(self, obs: np.ndarray, masks: list[np.ndarray | None]) -> np.ndarray:
        """Table rows of a batch of states (the first agent's observations), adding unseen ones with their legal actions."""
        keys, values = table_keys(obs)
        if self._num_states == 0 and self._states.shape[1] != values.shape[1]:
            self._allocate(0, values.shape[1])
        if values.shape[1] != self._states.shape[1]:
            raise ConfigError(f"observations of size {values.shape[1]}; the tables hold size {self._states.shape[1]}")
        rows = np.empty(len(keys), dtype=np.int64)
        for i, key in enumerate(keys):
            row = self._index.get(key)
            if row is None:
                legal = [np.ones(n, dtype=bool) if m is None else np.asarray(m[i]).reshape(n) > 0
                         for m, n in zip(masks, self.num_actions)]
                row = self._add_state(key, values[i], legal)
            rows[i] = row
        return rows

    def _add_state(self, key: Any, value: np.ndarray, legal: list[np.ndarray]) -> int:
        row = self._num_states
        if row == len(self._q):
            self._allocate(max(16, 2 * row), len(value))
        self._states[row] = value
        self._legal0[row], self._legal1[row] = legal
        self._index[key] = row
        self._num_states += 1
        self._solve(row)
        return row

    def _solve(self, row: int) -> None:
        """Solve the stage game at `row` on its legal actions and store V(s) and π(s)."""
        legal0, legal1 = self._legal0[row], self._legal1[row]
        q = self._q[row][:, legal0][:, :, legal1]
        values, (x, y) = self.stage_solution(q)
        self._values[row] = values
        self._strategy0[row] = 0.0
        self._strategy1[row] = 0.0
        self._strategy0[row, legal0] = x
        self._strategy1[row, legal1] = y

    def stage_solution(self, q: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """(V_1, V_2) and (π_1, π_2) of the stage game with payoffs `q` [2, A_1, A_2] (the algorithm's rule)."""
        raise NotImplementedError

    def state_values(self, obs: np.ndarray) -> np.ndarray:
        """V_i(s) of a batch of states `[B, 2]` (``initial_q`` for states not met)."""
        keys, _ = table_keys(obs)
        out = np.full((len(keys), 2), float(self.config.initial_q))
        for i, key in enumerate(keys):
            row = self._index.get(key)
            if row is not None:
                out[i] = self._values[row]
        return out

    def q_tables(self, obs: np.ndarray) -> np.ndarray:
        """Q_i(s, a_1, a_2) of a batch of states `[B, 2, A_1, A_2]` (``initial_q`` for states not met)."""
        keys, _ = table_keys(obs)
        out = np.full((len(keys), 2, *self.num_actions), float(self.config.initial_q))
        for i, key in enumerate(keys):
            row = self._index.get(key)
            if row is not None:
                out[i] = self._q[row]
        return out

    # --- JointLearner protocol --------------------------------------------------------------------

    def policies(self, explore: bool = True) -> dict[AgentID, StagePolicy]:
        """Each agent's stage strategies per state, ε-mixed when exploring (snapshots)."""
        if explore not in self._policies:
            n, index = self._num_states, dict(self._index)
            epsilon = self.config.epsilon if explore else 0.0
            self._policies[explore] = {
                self.agents[0]: StagePolicy(index, self._strategy0[:n].copy(), epsilon),
                self.agents[1]: StagePolicy(index, self._strategy1[:n].copy(), epsilon),
            }
        return dict(self._policies[explore])

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """Align the two agents' rows (same env copy, episode and step) and queue them for `update`."""
        aligned = self.rows.add(transitions)
        if aligned:
            self._queue.append(aligned)

    def update(self) -> dict[str, float]:
        """Apply the update to every queued joint row in arrival order; metrics per agent and ``shared``."""
        errors: list[list[float]] = [[], []]
        for batch in self._queue:
            self._update_batch(batch, errors)
        self._queue = []
        if not errors[0]:
            return {}
        self._policies = {}
        metrics = {f"{agent}/losses/td_error": float(np.mean(errors[i])) for i, agent in enumerate(self.agents)}
        metrics.update({"shared/charts/states": float(self._num_states), "shared/charts/alpha": self.alpha,
                        "shared/charts/updates": float(len(errors[0]))})
        return metrics

    def _update_batch(self, batch: Mapping[AgentID, Transitions], errors: list[list[float]]) -> None:
        first, second = batch[self.agents[0]], batch[self.agents[1]]
        s = self._rows_for(first.obs, [first.legal_mask, second.legal_mask])
        s_next = self._rows_for(first.next_obs, [first.next_legal_mask, second.next_legal_mask])
        actions0 = np.asarray(first.actions, dtype=np.int64)
        actions1 = np.asarray(second.actions, dtype=np.int64)
        rewards = np.stack([np.asarray(first.rewards, dtype=np.float64), np.asarray(second.rewards, dtype=np.float64)])
        terminated = np.asarray(first.terminated, dtype=bool)
        gamma, visits_rule = float(self.config.gamma), self.config.step_size == "visits"
        for k in range(len(first)):
            row, a0, a1 = int(s[k]), int(actions0[k]), int(actions1[k])
            self._visits[row, a0, a1] += 1
            alpha = 1.0 / float(self._visits[row, a0, a1]) if visits_rule else self.alpha
            # 1. the target r_i + γ V_i(s') for both players (nothing to bootstrap from after termination)
            bootstrap = np.zeros(2) if terminated[k] else self._values[int(s_next[k])]
            q = self._q[row, :, a0, a1]
            delta = rewards[:, k] + gamma * bootstrap - q
            # 2. the Q-learning step on the joint action taken
            self._q[row, :, a0, a1] = q + alpha * delta
            # 3. the stage game at s solved again: V(s), π(s)
            self._solve(row)
            errors[0].append(abs(float(delta[0])))
            errors[1].append(abs(float(delta[1])))
            self.num_updates += 1
            if not visits_rule:
                self.alpha *= float(self.config.alpha_decay)

    # --- state ------------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Config, the tables (state rows, Q, visits, legal actions), counters, queued and pending rows."""
        n = self._num_states
        return {
            "algorithm": self.algorithm,
            "config": asdict(self.config),
            "states": self._states[:n].copy(),
            "q": self._q[:n].copy(),
            "visits": self._visits[:n].copy(),
            "legal0": self._legal0[:n].copy(),
            "legal1": self._legal1[:n].copy(),
            "num_updates": self.num_updates,
            "alpha": self.alpha,
            "queue": [{a: transitions_state(t) for a, t in part.items()} for part in self._queue],
            "pending": self.rows.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`; V and π are solved again from Q (CheckpointError if it does not fit)."""
        try:
            if state["algorithm"] != self.algorithm:
                raise CheckpointError(f"state is from a {state['algorithm']} trainer, this is {self.algorithm}")
            states = np.asarray(state["states"], dtype=np.float64)
            q = np.asarray(state["q"], dtype=np.float64)
            visits = np.asarray(state["visits"], dtype=np.int64)
            legal = [np.asarray(state["legal0"], dtype=bool), np.asarray(state["legal1"], dtype=bool)]
            num_updates, alpha = int(state["num_updates"]), float(state["alpha"])
            queue = [{str(a): transitions_from_state(t) for a, t in part.items()} for part in state["queue"]]
            pending = state["pending"]
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"{self.algorithm} state is malformed: {error}") from None
        n = len(states)
        if q.shape != (n, 2, *self.num_actions) or visits.shape != (n, *self.num_actions):
            raise CheckpointError(f"{self.algorithm} state has Q of shape {q.shape}; these tables are [S, 2, {self.num_actions[0]}, {self.num_actions[1]}]")
        self._index, self._num_states = {}, 0
        self._allocate(0, states.shape[1] if states.ndim == 2 else 0)
        if n:
            keys, _ = table_keys(states)
            self._allocate(n, states.shape[1])
            for row, key in enumerate(keys):
                self._index[key] = row
            self._states[:n], self._q[:n], self._visits[:n] = states, q, visits
            self._legal0[:n], self._legal1[:n] = legal
            self._num_states = n
            for row in range(n):
                self._solve(row)
        self.num_updates, self.alpha = num_updates, alpha
        self._queue = queue
        self.rows.load_state_dict(pending)
        self._policies = {}


# --- the three learners ------------------------------------------------------------------------------


class MinimaxQ(JointQLearner):
    """Minimax-Q (Littman 1994): V_i(s) the maximin value of player i's own Q_i(s), π_i(s) its maximin strategy."""

    algorithm = "minimax_q"

    def stage_solution(self, q: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """Each player's maximin of its own table (rows: its own actions)."""
        v0, x = maximin(q[0])
        v1, y = maximin(q[1].T)
        return np.array([v0, v1]), (x, y)


class NashQ(JointQLearner):
    """Nash-Q (Hu & Wellman 2003): V(s) the payoffs of the selected Nash equilibrium of (Q_1(s), Q_2(s))."""

    algorithm = "nash_q"

    def stage_solution(self, q: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """The stage equilibrium of `stage_nash`, for both players."""
        values, x, y = stage_nash(q[0], q[1])
        return values, (x, y)


class FriendOrFoeQ(JointQLearner):
    """Friend-or-foe Q (Littman 2001): friend — max over joint actions of Q_i(s); foe — maximin of Q_i(s)."""

    algorithm = "fof_q"

    def stage_solution(self, q: np.ndarray) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """Friend-Q or foe-Q for each player, as ``config.relation`` says."""
        if self.config.relation == "foe":  # type: ignore[attr-defined]
            v0, x = maximin(q[0])
            v1, y = maximin(q[1].T)
            return np.array([v0, v1]), (x, y)
        values, own = np.zeros(2), []
        for i in range(2):
            joint = np.unravel_index(int(np.argmax(q[i])), q[i].shape)  # the first maximiser in row-major order
            values[i] = q[i][joint]
            own.append(np.eye(q.shape[1 + i])[joint[i]])
        return values, (own[0], own[1])
