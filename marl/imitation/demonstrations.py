"""Demonstrations (A13.226): recorded trajectories of a policy, in one file that loads without running code.

A `Demonstrations` holds, row by row, what `marl.collector.VectorCollector` hands a learner —
observation, action, reward, next observation, terminated / truncated flags and the legal-action
mask where the game has one — plus two columns of its own: ``episode`` (0, 1, … in the order the
episodes were recorded) and ``agent`` (an index into ``meta["agents"]``, for games where more
than one agent was recorded). Rows of one (episode, agent) are in time order.

File format: a NumPy ``.npz`` archive with one numeric array per column and ``meta_json``, the
UTF-8 bytes of a JSON object ``{"format": "marl-demonstrations", "version": 1, "game": ...,
"game_options": ..., "agents": [...], "source": ..., "episode_returns": [...]}``. It is written
atomically (`games.io.atomic_write_bytes`: a crash leaves the old file or none, never half of
one) and read by `games.io.load_npz_bytes`, which refuses pickled objects and checks every
member's size before reading it. Why not minari: its datasets are single-agent gymnasium
episodes stored in HDF5 with environment specs that rebuild a gymnasium env; marl's games are
PettingZoo games with several agents and masks, and h5py would be one more compiled dependency
for what ten NumPy arrays hold.

`record_demonstrations` plays complete episodes of any registered game with a table of policies
(a trained run's through `record_from_run`, recurrent ones included: the collector keeps their
memory) and keeps the chosen agents' rows; ``marl demos record RUN --episodes N --out FILE`` is
its command line.
"""

from __future__ import annotations

import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from marl.core import AgentID, Policy, Transitions
from marl.errors import MarlError

__all__ = [
    "Demonstrations", "DemonstrationsError", "load_demonstrations", "record_demonstrations", "record_from_run",
    "save_demonstrations",
]

FORMAT = "marl-demonstrations"
VERSION = 1
_COLUMNS = ("obs", "actions", "rewards", "next_obs", "terminated", "truncated", "episode", "agent")


class DemonstrationsError(MarlError):
    """A demonstrations file or dataset that is missing, malformed, or does not fit what uses it."""


@dataclass(frozen=True)
class Demonstrations:
    """Recorded transitions of one or more agents (module docstring); every array has one row per transition."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray  # float64 [N]
    next_obs: np.ndarray
    terminated: np.ndarray  # bool [N]
    truncated: np.ndarray  # bool [N]
    episode: np.ndarray  # int64 [N]: 0 .. num_episodes - 1
    agent: np.ndarray  # int64 [N]: index into meta["agents"]
    legal_mask: np.ndarray | None = None  # int8 [N, A], 1 = legal
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Check that the columns agree in length and the episode and agent columns are in range."""
        n = len(self.rewards)
        for name in (*_COLUMNS, "legal_mask"):
            value = getattr(self, name)
            if value is not None and (np.ndim(value) == 0 or len(value) != n):
                raise DemonstrationsError(f"demonstrations column {name!r} has {np.shape(value)} rows, expected {n}")
        if n == 0:
            raise DemonstrationsError("demonstrations hold no transition")
        agents = self.meta.get("agents", [])
        if not isinstance(agents, list) or not agents:
            raise DemonstrationsError("demonstrations meta must name the recorded agents in a non-empty list 'agents'")
        if self.agent.min() < 0 or self.agent.max() >= len(agents):
            raise DemonstrationsError(f"demonstrations column 'agent' must index the {len(agents)} agents in meta")
        if self.episode.min() < 0:
            raise DemonstrationsError("demonstrations column 'episode' must be non-negative")
        if not np.all(np.isfinite(self.rewards)):
            raise DemonstrationsError("demonstrations rewards must be finite")

    def __len__(self) -> int:
        """The number of transitions."""
        return int(len(self.rewards))

    @property
    def num_episodes(self) -> int:
        """How many episodes the rows come from."""
        return int(len(np.unique(self.episode)))

    @property
    def agents(self) -> list[str]:
        """The recorded agents, in the order the ``agent`` column indexes them."""
        return list(self.meta["agents"])

    def episode_returns(self) -> np.ndarray:
        """The undiscounted return of each (episode, agent) recorded, in episode order (float64)."""
        keys = self.episode * len(self.agents) + self.agent
        _, inverse = np.unique(keys, return_inverse=True)
        return np.bincount(inverse, weights=self.rewards)

    def select(self, *, episodes: int | None = None, agent: AgentID | None = None) -> "Demonstrations":
        """The rows of the first `episodes` episodes (in recording order) and of `agent` only (None: all)."""
        keep = np.ones(len(self), dtype=bool)
        if agent is not None:
            if agent not in self.agents:
                raise DemonstrationsError(f"no agent {agent!r} in these demonstrations (recorded: {self.agents})")
            keep &= self.agent == self.agents.index(agent)
        if episodes is not None:
            order = np.unique(self.episode[keep])
            if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
                raise DemonstrationsError(f"episodes must be a positive int, got {episodes!r}")
            if episodes > len(order):
                raise DemonstrationsError(f"asked for {episodes} episodes; the demonstrations hold {len(order)}")
            keep &= np.isin(self.episode, order[:episodes])
        columns = {name: getattr(self, name)[keep] for name in _COLUMNS}
        mask = None if self.legal_mask is None else self.legal_mask[keep]
        return Demonstrations(**columns, legal_mask=mask, meta=dict(self.meta))

    def transitions(self) -> Transitions:
        """The rows as a learner's `Transitions` (``info["episode_id"]`` and ``info["agent_index"]`` set)."""
        return Transitions(
            obs=self.obs, actions=self.actions, rewards=self.rewards, next_obs=self.next_obs,
            terminated=self.terminated, truncated=self.truncated, legal_mask=self.legal_mask,
            info={"episode_id": self.episode, "agent_index": self.agent},
        )


def _numeric(name: str, value: Any) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind not in "biuf":
        raise DemonstrationsError(f"demonstrations column {name!r} must be numeric, got dtype {array.dtype}")
    if array.dtype.kind == "f" and not np.all(np.isfinite(array)):
        raise DemonstrationsError(f"demonstrations column {name!r} holds a NaN or infinity")
    return array


def save_demonstrations(path: str | os.PathLike[str], demos: Demonstrations) -> Path:
    """Write `demos` to `path` (``.npz``) atomically; returns the path."""
    from games.io import atomic_write_bytes

    meta = {**demos.meta, "format": FORMAT, "version": VERSION}
    try:
        meta_bytes = json.dumps(meta, allow_nan=False).encode("utf-8")
    except (TypeError, ValueError) as error:
        raise DemonstrationsError(f"demonstrations meta is not plain JSON: {error}") from None
    arrays = {name: _numeric(name, getattr(demos, name)) for name in _COLUMNS}
    if demos.legal_mask is not None:
        arrays["legal_mask"] = _numeric("legal_mask", demos.legal_mask).astype(np.int8)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, meta_json=np.frombuffer(meta_bytes, dtype=np.uint8), **arrays)
    return atomic_write_bytes(path, buffer.getvalue())


def load_demonstrations(path: str | os.PathLike[str]) -> Demonstrations:
    """Read a file written by `save_demonstrations`; `DemonstrationsError` with one line if it is not one."""
    from games.io import display_path, load_npz_bytes, parse_json, read_bytes

    where = f"demonstrations file {display_path(path)}"
    arrays = load_npz_bytes(read_bytes(path, DemonstrationsError, "demonstrations file"),
                            lambda problem: DemonstrationsError(f"{where}: {problem}"))
    missing = [name for name in ("meta_json", *_COLUMNS) if name not in arrays]
    if missing:
        raise DemonstrationsError(f"{where}: not a marl demonstrations file (missing {', '.join(missing)})")
    raw = arrays.pop("meta_json")
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise DemonstrationsError(f"{where}: meta_json must be a 1-D uint8 array of UTF-8 JSON")
    try:
        text = raw.tobytes().decode("utf-8")
    except UnicodeDecodeError:
        raise DemonstrationsError(f"{where}: meta_json is not UTF-8") from None
    meta = parse_json(text, DemonstrationsError, f"{where} (meta_json)")
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise DemonstrationsError(f"{where}: not a marl demonstrations file (its meta has no format {FORMAT!r})")
    if meta.get("version") != VERSION:
        raise DemonstrationsError(f"{where}: format version {meta.get('version')!r}; this marl reads version {VERSION}")
    extra = sorted(set(arrays) - set(_COLUMNS) - {"legal_mask"})
    if extra:
        raise DemonstrationsError(f"{where}: unknown arrays {extra}")
    try:
        return Demonstrations(
            obs=arrays["obs"], actions=arrays["actions"], rewards=arrays["rewards"].astype(np.float64),
            next_obs=arrays["next_obs"], terminated=arrays["terminated"].astype(bool),
            truncated=arrays["truncated"].astype(bool), episode=arrays["episode"].astype(np.int64),
            agent=arrays["agent"].astype(np.int64), legal_mask=arrays.get("legal_mask"), meta=meta,
        )
    except DemonstrationsError as error:
        raise DemonstrationsError(f"{where}: {error}") from None


def record_demonstrations(
    game: str, game_options: Mapping[str, Any] | None, policies: Mapping[AgentID, Policy], *, episodes: int, seed: int,
    agents: Sequence[AgentID] | None = None, source: str = "", opening_moves: int = 0,
) -> Demonstrations:
    """Play `episodes` complete episodes of `game` with `policies` (every agent's) and keep `agents`' rows (None: all).

    Episodes come from one `marl.collector.VectorCollector` copy seeded with `seed`, so the same
    arguments record the same data; the episode column numbers them in the order they finished.
    Where a policy searches (``act_state``: an AlphaZero member, an OpenSpiel bot) the collector,
    which hands out observations only, cannot play it: the episodes are played move by move on
    the game's env instead (`marl.play.act_in_env`), episode k reset with ``seed + k``. There the
    first `opening_moves` moves of every episode are uniform over the legal moves and not
    recorded, so that a deterministic teacher is shown more than one game.
    """
    from marl.collector import VectorCollector
    from marl.envs import game_handle

    for name, value, low in (("episodes", episodes, 1), ("opening_moves", opening_moves, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise DemonstrationsError(f"{name} must be an int >= {low}, got {value!r}")
    handle = game_handle(game, game_options)
    missing = [a for a in handle.agents if a not in policies]
    if missing:
        raise DemonstrationsError(f"no policy for agents {missing} of {game}")
    chosen = list(handle.agents if agents is None else agents)
    unknown = [a for a in chosen if a not in handle.agents]
    if unknown or not chosen:
        raise DemonstrationsError(f"agents {unknown or chosen} are not agents of {game} ({list(handle.agents)})")
    if any(hasattr(policy, "act_state") for policy in policies.values()):
        batches, stats = _play_turns(handle, policies, episodes, seed, opening_moves)
    else:
        if opening_moves:
            raise DemonstrationsError("opening_moves applies to games played move by move (search policies) only")
        collector = VectorCollector(handle.make_env, 1, seed)
        try:
            batches = collector.collect_episodes(dict(policies), episodes)
            stats = collector.episode_stats()
        finally:
            collector.close()
    order = {int(episode_id): k for k, episode_id in enumerate(stats.episode_ids)}
    parts = []
    for index, agent in enumerate(chosen):
        batch = batches[agent]
        if len(batch):
            parts.append((index, batch))
    if not parts:
        raise DemonstrationsError(f"agents {chosen} made no move in {episodes} episodes of {game}")
    masks = [batch.legal_mask for _, batch in parts]
    if any(m is None for m in masks) and not all(m is None for m in masks):
        raise DemonstrationsError("some recorded agents have action masks and some do not")

    def column(name: str) -> np.ndarray:
        return np.concatenate([np.asarray(getattr(batch, name)) for _, batch in parts])

    returns = [[float(stats.returns[agent][k]) for agent in chosen] for k in range(len(stats.episode_ids))]
    meta = {"game": handle.game_id, "game_options": _plain(handle.game_options), "agents": [str(a) for a in chosen],
            "source": str(source), "seed": int(seed), "episode_returns": returns}
    return Demonstrations(
        obs=column("obs"), actions=column("actions"), rewards=column("rewards").astype(np.float64),
        next_obs=column("next_obs"), terminated=column("terminated").astype(bool),
        truncated=column("truncated").astype(bool),
        episode=np.concatenate([[order[int(e)] for e in batch.info["episode_id"]] for _, batch in parts]).astype(np.int64),
        agent=np.concatenate([np.full(len(batch), index, dtype=np.int64) for index, batch in parts]),
        legal_mask=None if masks[0] is None else np.concatenate(masks).astype(np.int8), meta=meta,
    )


def _play_turns(handle: Any, policies: Mapping[AgentID, Policy], episodes: int, seed: int,
                opening_moves: int) -> tuple[dict[AgentID, Transitions], Any]:
    """Episodes of a turn-based game played move by move (`marl.play.play_episodes`; search policies act on the state).

    Each agent's transition runs from its move to its next move or the episode's end, with the
    reward it received in between, as the collector builds them.
    """
    from marl.buffers import concat_transitions
    from marl.collector import CollectorEpisodeStats
    from marl.play import Turn, play_episodes, split_observation

    env = handle.make_env()
    if not hasattr(env, "agent_iter"):
        raise DemonstrationsError(f"{handle.game_id}: search policies need a turn-based game")
    rows: dict[AgentID, list[Transitions]] = {agent: [] for agent in handle.agents}
    pending: dict[AgentID, list[Any]] = {}  # agent -> [obs, mask, action, episode] of its move awaiting the next turn

    def on_turn(turn: Turn) -> None:
        obs, mask = split_observation(turn.observation, turn.info)
        if turn.agent in pending:  # the turn's reward is the agent's since that move
            first, first_mask, action, episode = pending.pop(turn.agent)
            rows[turn.agent].append(_row(first, first_mask, action, turn.reward, obs, turn.terminated, turn.truncated,
                                         episode))
        if turn.action is not None and not turn.opening:
            pending[turn.agent] = [np.asarray(obs), mask, turn.action, turn.episode]

    try:
        stats = play_episodes(env, dict(policies), episodes=int(episodes), seed=seed, opening_moves=opening_moves,
                              on_turn=on_turn)
    finally:
        env.close()
    batches = {agent: concat_transitions(parts) if parts else _no_rows() for agent, parts in rows.items()}
    return batches, CollectorEpisodeStats(returns=stats.returns, lengths=stats.lengths,
                                          episode_ids=list(range(int(episodes))), env_indices=[0] * int(episodes))


def _row(obs: np.ndarray, mask: np.ndarray | None, action: Any, reward: float, next_obs: Any, terminated: bool,
         truncated: bool, episode: int) -> Transitions:
    return Transitions(
        obs=obs[None], actions=np.asarray([action]), rewards=np.asarray([reward], dtype=np.float64),
        next_obs=np.asarray(next_obs)[None], terminated=np.asarray([bool(terminated)]),
        truncated=np.asarray([bool(truncated and not terminated)]),
        legal_mask=None if mask is None else np.asarray(mask, dtype=np.int8)[None],
        info={"episode_id": np.asarray([episode], dtype=np.int64)},
    )


def _no_rows() -> Transitions:
    empty = np.zeros(0)
    return Transitions(obs=empty, actions=empty, rewards=empty, next_obs=empty, terminated=empty.astype(bool),
                       truncated=empty.astype(bool), info={"episode_id": np.zeros(0, dtype=np.int64)})


def record_from_run(run: str | os.PathLike[str], *, episodes: int, seed: int, agents: Sequence[AgentID] | None = None,
                    explore: bool = False) -> Demonstrations:
    """Demonstrations of a `marl train` run's policies (greedy unless `explore`), from its last checkpoint."""
    from marl.train import load_policies

    trained = load_policies(run, explore=explore)
    return record_demonstrations(trained.game_id, trained.game_options, trained.policies, episodes=episodes, seed=seed,
                                 agents=agents, source=f"marl train run {os.fspath(run)} at env step {trained.env_steps}")


def _plain(value: Any) -> Any:
    """Game options as JSON values (numbers, strings, lists, dicts); anything else by its text."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)

