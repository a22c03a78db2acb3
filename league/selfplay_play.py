"""Playing the matches of a self-play league: seats and sides, the seat-1 perspective, search members.

`SelfPlayGame` is the league's game as its matches see it. It checks the game against the
config (a symmetric two-player game, or two team sides that split its agents), and it knows how
a policy sits in a seat:

- symmetric games (one population; a learner plays both seats): with ``agent_id`` a policy sees
  its seat's one-hot id after the observation; with ``perspective_swap`` the policy in seat 1
  sees the two feature ranges exchanged (`PerspectivePolicy`, `swap_features`), so a learner
  that plays both seats sees every board from the mover's side;
- team games (``sides``): one policy acts for every agent of its side, with the agent's one-hot
  id appended when the side has several agents (parameters shared by the side).

`SelfPlayGame.play` plays whole episodes of two policies and returns the payoff seats' returns.
Without a search policy it uses the vectorised collector (`marl.collector.VectorCollector`);
with one on either side it plays on the registry env itself, one move at a time
(`SelfPlayGame.play_with_search`), so that an AlphaZero member (seed A13.217) searches from the
env's state. `MatchLearner` is one training match of a league learner against a frozen opponent,
as a `marl.core.JointLearner` for `marl.train.collect_and_update`: the collect -> observe ->
update step of `marl train`, with the learner's transitions seen from its seat.

`WinningRandomPolicy` is the ``winning_random`` anchor (`league.selfplay_config.AnchorSpec`).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

from league.errors import LeagueConfigError, LeagueError
from league.selfplay_config import SelfPlayConfig, check_perspective_swap
from marl.core import AgentID, Policy, Transitions

__all__ = [
    "BOTH",
    "MatchLearner",
    "PerspectivePolicy",
    "SearchPolicy",
    "SelfPlayGame",
    "WinningRandomPolicy",
    "head_for_player",
    "swap_features",
]

# The one side of a symmetric league: both seats, one population.
BOTH = "both"


@runtime_checkable
class SearchPolicy(Protocol):
    """A policy that decides from the game state itself (`marl.planning.alphazero.AlphaZeroPolicy`)."""

    def act_state(self, state: Any, rng: np.random.Generator) -> int:
        """The action a search from `state` (a pyspiel state) chooses."""
        ...


def swap_features(obs: Any, swap: Sequence[int]) -> np.ndarray:
    """A copy of the batch `obs` [batch, ...] with the two ranges of `swap` of its flattened features exchanged."""
    start_a, start_b, length = (int(v) for v in swap)
    obs = np.asarray(obs)
    flat = obs.reshape(len(obs), -1)
    out = flat.copy()
    out[:, start_a:start_a + length] = flat[:, start_b:start_b + length]
    out[:, start_b:start_b + length] = flat[:, start_a:start_a + length]
    return out.reshape(obs.shape)


class PerspectivePolicy:
    """A policy seen from seat 1 of a symmetric game: swaps the `perspective_swap` feature ranges before acting.

    Outside the agent-id wrapper, so the ranges index the game's own observation features.
    """

    def __init__(self, inner: Any, swap: Sequence[int]) -> None:
        """Wrap `inner`, exchanging the feature ranges of `swap` = [start_a, start_b, length]."""
        self.inner = inner
        self.swap = tuple(int(v) for v in swap)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """The inner policy's actions on the swapped observations."""
        return self.inner.act(swap_features(obs, self.swap), legal_mask, rng=rng)

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """The inner policy's action probabilities on the swapped observations (discrete inner policies)."""
        probabilities = getattr(self.inner, "action_probabilities", None)
        if probabilities is None:
            raise TypeError(f"{type(self.inner).__name__} gives no action probabilities")
        return probabilities(swap_features(obs, self.swap), legal_mask)


class WinningRandomPolicy:
    """Uniform over the legal moves, or over the immediately winning ones when there are any (`AnchorSpec`)."""

    def __init__(self, num_actions: int, winning: Callable[[np.ndarray], np.ndarray]) -> None:
        """A policy over `num_actions` moves; `winning(obs)` marks each row's immediately winning moves."""
        self.num_actions, self.winning = int(num_actions), winning

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """`[B, A]`: uniform over the winning legal moves where one exists, else over the legal moves."""
        obs = np.asarray(obs)
        legal = np.ones((len(obs), self.num_actions), bool) if legal_mask is None else np.asarray(legal_mask, bool)
        wins = self.winning(obs) & legal
        chosen = np.where(wins.any(axis=1, keepdims=True), wins, legal)
        return chosen / chosen.sum(axis=1, keepdims=True)

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """One action per row, drawn from `action_probabilities` (one uniform draw per row)."""
        from marl.play import sample_actions

        return sample_actions(self.action_probabilities(obs, legal_mask), rng)


class SelfPlayGame:
    """The game of a self-play league: its agents and spaces, its seats or sides, and its matches."""

    def __init__(self, config: SelfPlayConfig) -> None:
        """The game of `config`, checked against the league's layout (LeagueConfigError naming the key)."""
        from games.errors import GameError
        from marl.envs import game_handle

        try:
            self.handle = game_handle(config.game)
        except GameError as error:
            raise LeagueConfigError(f"selfplay.game: {error}") from None
        self.game_id, self.game_options, self.kind = self.handle.game_id, dict(self.handle.game_options), self.handle.kind
        self.agents: list[AgentID] = list(self.handle.agents)
        self.observation_spaces = dict(self.handle.observation_spaces)
        self.action_spaces = dict(self.handle.action_spaces)
        self.name = config.game
        self.symmetric = config.sides is None
        self.num_envs = config.num_envs
        self.agent_id = config.agent_id
        self.perspective_swap = config.perspective_swap
        if self.symmetric:
            if len(self.agents) != 2:
                raise LeagueConfigError(f"selfplay.game: a symmetric league needs a two-player game; "
                                        f"{config.game} has {len(self.agents)} agents (give selfplay.sides)")
            for spaces in (self.observation_spaces, self.action_spaces):
                if spaces[self.agents[0]] != spaces[self.agents[1]]:
                    raise LeagueConfigError(f"selfplay.game: the two seats of {config.game} have different spaces; "
                                            "give selfplay.sides to train one learner per seat")
            self.side_agents = {BOTH: list(self.agents)}
        else:
            if config.perspective_swap is not None:
                raise LeagueConfigError("selfplay.perspective_swap: only symmetric two-player leagues (no selfplay.sides) "
                                        "have a seat-1 perspective to swap")
            listed = [a for agents in config.sides.values() for a in agents]
            if sorted(listed) != sorted(self.agents):
                raise LeagueConfigError(f"selfplay.sides: must split the agents {self.agents} into two sides, got {config.sides}")
            self.side_agents = {side: list(agents) for side, agents in config.sides.items()}
        self.sides = list(self.side_agents)
        # Seat s of the payoff table is side s (symmetric: both seats are the one population).
        self.seat_population = [0, 0] if self.symmetric else [0, 1]
        self._side_spaces: dict[str, tuple[Any, Any, bool]] = {}  # `side_space`, filled on first use
        if config.perspective_swap is not None:
            check_perspective_swap(config.perspective_swap, self.observation_spaces[self.agents[0]])

    # --- sides and seats ----------------------------------------------------------------------------

    def side_space(self, side: str) -> tuple[Any, Any, bool]:
        """(observation space, action space, append agent id) of a side's shared learner.

        Computed once per side: every batch of transitions asks for it, and comparing the agents'
        Box spaces element-wise is slow next to a lockstep step.
        """
        if side not in self._side_spaces:
            self._side_spaces[side] = self._compute_side_space(side)
        return self._side_spaces[side]

    def _compute_side_space(self, side: str) -> tuple[Any, Any, bool]:
        from marl.envs import flat_obs_space

        agents = self.side_agents[side]
        first = agents[0]
        for agent in agents[1:]:
            if self.observation_spaces[agent] != self.observation_spaces[first] or self.action_spaces[agent] != self.action_spaces[first]:
                raise LeagueConfigError(f"selfplay.sides.{side}: {agent} and {first} have different spaces")
        append = (not self.symmetric or self.agent_id) and len(agents) > 1
        space = flat_obs_space(self.observation_spaces[first], len(agents)) if append else self.observation_spaces[first]
        return space, self.action_spaces[first], append

    def population_of(self, side: str) -> int:
        """The population (and payoff seat) of a side: 0 in a symmetric league."""
        return 0 if self.symmetric else self.sides.index(side)

    def uniform_policy(self, side: str) -> Any:
        """Uniform play for the agents of `side`."""
        from marl.play import UniformRandomPolicy

        return UniformRandomPolicy(self.action_spaces[self.side_agents[side][0]])

    def side_policies(self, side: str, policy: Any) -> dict[AgentID, Any]:
        """A side's policy for each of its agents (id-appended when the side shares parameters)."""
        from marl.independent import AgentIdPolicy

        agents = self.side_agents[side]
        _, _, append = self.side_space(side)
        if not append:
            return {a: policy for a in agents}
        return {a: AgentIdPolicy(policy, i, len(agents)) for i, a in enumerate(agents)}

    def seat_policy(self, policy: Any, seat: int) -> Any:
        """`policy` in seat `seat` of a symmetric game: with `agent_id`, it sees the seat's one-hot id;
        with `perspective_swap`, seat 1 sees its observation swapped (`PerspectivePolicy`).

        Search policies choose from the env's state (or their own head's input) and are left alone.
        """
        if isinstance(policy, SearchPolicy):
            return policy
        if self.agent_id:
            from marl.independent import AgentIdPolicy

            policy = AgentIdPolicy(policy, seat, len(self.agents))
        if seat == 1 and self.perspective_swap is not None:
            policy = PerspectivePolicy(policy, self.perspective_swap)
        return policy

    def play_table(self, first: Any, second: Any, swap: bool = False) -> dict[AgentID, Any]:
        """Agent -> policy with `first` in seat 0 and `second` in seat 1 (swapped when `swap`)."""
        a, b = (second, first) if swap else (first, second)
        if self.symmetric:
            return {self.agents[0]: self.seat_policy(a, 0), self.agents[1]: self.seat_policy(b, 1)}
        return {**self.side_policies(self.sides[0], a), **self.side_policies(self.sides[1], b)}

    def learner_transitions(self, transitions: Transitions, side: str, agent: AgentID) -> Transitions:
        """`agent`'s transitions as its side's learner sees them: seat 1's observations swapped under
        `perspective_swap`, the agent's one-hot id appended for a side that shares parameters."""
        from marl.independent import append_agent_ids

        out = transitions
        if self.perspective_swap is not None and agent == self.agents[1]:  # only symmetric leagues take a swap
            out = dataclasses.replace(out, obs=swap_features(out.obs, self.perspective_swap),
                                      next_obs=swap_features(out.next_obs, self.perspective_swap))
        _, _, append = self.side_space(side)
        if append:
            agents = self.side_agents[side]
            rows = np.full(len(out), agents.index(agent))
            out = dataclasses.replace(out, obs=append_agent_ids(out.obs, rows, len(agents)),
                                      next_obs=append_agent_ids(out.next_obs, rows, len(agents)))
        return out

    # --- playing ------------------------------------------------------------------------------------

    def collector(self, seed: int) -> Any:
        """A fresh vectorised collector of ``num_envs`` copies of the game, seeded with `seed`."""
        from marl.collector import VectorCollector

        return VectorCollector(self.handle.make_env, self.num_envs, seed)

    def _side_return(self, stats: Any, seat: int, swap: bool) -> np.ndarray:
        """Per episode, the mean return of the agents in payoff seat `seat` (the side, or the agent)."""
        if self.symmetric:
            agent = self.agents[seat ^ int(swap)]
            return np.asarray(stats.returns[agent], dtype=np.float64)
        agents = self.side_agents[self.sides[seat]]
        return np.mean([np.asarray(stats.returns[a], dtype=np.float64) for a in agents], axis=0)

    def play(self, first: Any, second: Any, episodes: int, seed: int, swap: bool = False) -> np.ndarray:
        """Returns [episodes, 2] of payoff seats 0 and 1 with `first` in seat 0 (`swap`: agents' seats exchanged)."""
        if isinstance(first, SearchPolicy) or isinstance(second, SearchPolicy):
            return self.play_with_search(first, second, episodes, seed, swap)
        collector = self.collector(seed)
        try:
            collector.collect_episodes(self.play_table(first, second, swap), episodes)
            stats = collector.episode_stats()
        finally:
            collector.close()
        return np.stack([self._side_return(stats, 0, swap), self._side_return(stats, 1, swap)], axis=1)

    def play_with_search(self, first: Any, second: Any, episodes: int, seed: int, swap: bool = False) -> np.ndarray:
        """`play` with a search policy on a side: whole games on one registry env, one move at a time.

        A search policy (`SearchPolicy`) chooses with ``act_state`` on the env's pyspiel state, so an
        AlphaZero member plays with its search (A13.217), not with its policy head alone; any other
        policy acts on the observation and action mask the env gives its player
        (`marl.play.split_observation`), the inputs it trained on through the collector. Episode k
        resets the env with ``seed + k``; every action draws from one generator seeded with `seed`.
        Returns are summed from ``env.last()`` as in `marl.play.play_episodes`.
        """
        from marl.play import split_observation

        table = self.play_table(first, second, swap)
        env = self.handle.make_env()
        rng = np.random.default_rng(seed)
        out = np.zeros((episodes, 2), dtype=np.float64)
        try:
            if not hasattr(env, "agent_iter") or not hasattr(env, "state"):
                raise LeagueError(f"{self.name}: a search member needs a turn-based OpenSpiel env (its state to search from)")
            for episode in range(episodes):
                env.reset(seed=seed + episode)
                totals = {agent: 0.0 for agent in self.agents}
                for agent in env.agent_iter():
                    observation, reward, termination, truncation, info = env.last()
                    totals[agent] += float(reward)
                    if termination or truncation:
                        env.step(None)
                        continue
                    policy = table[agent]
                    if isinstance(policy, SearchPolicy):
                        action = int(policy.act_state(env.state, rng))
                    else:
                        obs, mask = split_observation(observation, info)
                        batch_mask = None if mask is None else np.asarray(mask)[None]
                        action = int(np.asarray(policy.act(np.asarray(obs)[None], batch_mask, rng=rng))[0])
                    env.step(action)
                out[episode] = [totals[self.agents[int(swap)]], totals[self.agents[1 - int(swap)]]]
        finally:
            env.close()
        return out


def head_for_player(policy: Any, player: int) -> Any:
    """A search member as the collector meets it: its network's policy head for OpenSpiel player `player`.

    The vectorised collector hands policies observations, not states, so a learner training
    against a search member meets its policy head alone (its payoff entries and evaluations
    play its search, `SelfPlayGame.play_with_search`); the head's input includes the player to move.
    """
    if not isinstance(policy, SearchPolicy) or getattr(policy, "player", player) == player:
        return policy
    from marl.planning.alphazero import AlphaZeroPolicy

    return AlphaZeroPolicy(policy.game, policy.net, player, policy.search_config, explore=policy.explore,
                           temperature=policy.temperature)


class MatchLearner:
    """One training match as a JointLearner: a league learner in one seat (or on its side), a frozen opponent opposite.

    Symmetric games: the learner plays `seat` (a search opponent with its policy head,
    `head_for_player`); team games: the learner acts for every agent of `side`. Only the
    learner's agents' transitions are kept (`SelfPlayGame.learner_transitions`). The exploring
    policy is a snapshot of the learner's parameters: it is taken again after every update that
    changed them, not on every step.
    """

    def __init__(self, game: SelfPlayGame, learner: Any, opponent: Any, side: str, seat: int) -> None:
        """`learner` (a per-agent Learner) on `side` in payoff seat `seat`, against the frozen policy `opponent`."""
        self.game, self.learner, self.side, self.seat = game, learner, side, seat
        if game.symmetric:
            self.trained_agents = [game.agents[seat]]
            self.opponent = head_for_player(opponent, 1 - seat)
        else:
            self.trained_agents = list(game.side_agents[side])
            self.opponent = opponent
        self._table = self._policies(explore=True)

    def _policies(self, explore: bool) -> dict[AgentID, Policy]:
        mine = self.learner.policy(explore=explore)
        game = self.game
        if game.symmetric:
            return {game.agents[self.seat]: game.seat_policy(mine, self.seat),
                    game.agents[1 - self.seat]: game.seat_policy(self.opponent, 1 - self.seat)}
        other = game.sides[1 - game.sides.index(self.side)]
        return {**game.side_policies(self.side, mine), **game.side_policies(other, self.opponent)}

    def policies(self, explore: bool = True) -> dict[AgentID, Policy]:
        """The match's policy table: the learner's (exploring or greedy) policy in its seats, the opponent in the others."""
        return dict(self._table) if explore else self._policies(explore=False)

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """Hand the learner its agents' transitions (seen from its seat); the opponent's are dropped."""
        for agent in self.trained_agents:
            batch = transitions[agent]
            if len(batch):
                self.learner.observe(self.game.learner_transitions(batch, self.side, agent))

    def update(self) -> dict[str, float]:
        """One update of the learner; its metrics as the learner names them (``{}`` while it waits for data)."""
        metrics = self.learner.update()
        if metrics:  # the learner changed: act with its new parameters from now on
            self._table = self._policies(explore=True)
        return metrics

    def state_dict(self) -> dict[str, Any]:
        """The learner's state (the opponent is frozen)."""
        return self.learner.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore the learner's state."""
        self.learner.load_state_dict(state)
