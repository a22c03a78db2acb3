"""`check_game`: marl's own contract test for a registered game, beyond PettingZoo's API tests.

PettingZoo's `api_test` checks the API's mechanics; this checks what marl relies on: the spec
tells the truth (players, move structure, exact model), observations lie in their spaces,
action masks always leave a legal move, rewards are finite, episodes end, and the same seed
replays the same episode.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from games.errors import GameError


class GameContractError(GameError):
    """A registered game that breaks the contract marl relies on."""


def _mask_of(observation: Any, info: Any) -> np.ndarray | None:
    if isinstance(observation, dict) and "action_mask" in observation:
        return np.asarray(observation["action_mask"], dtype=np.int8)
    if isinstance(info, dict) and "action_mask" in info:
        return np.asarray(info["action_mask"], dtype=np.int8)
    return None


def _sample(space: Any, mask: np.ndarray | None, game_id: str, agent: str) -> Any:
    if mask is not None:
        if not mask.any():
            raise GameContractError(f"{game_id}: agent {agent} must act but its action mask is all zero")
        return space.sample(mask=mask)
    return space.sample()


def _finite(game_id: str, agent: str, reward: Any) -> float:
    value = float(reward)
    if not math.isfinite(value):
        raise GameContractError(f"{game_id}: agent {agent} received a non-finite reward {reward!r}")
    return value


def _episode(env: Any, parallel: bool, seed: int, max_steps: int, game_id: str) -> tuple[dict[str, float], int, list]:
    totals: dict[str, float] = {a: 0.0 for a in env.possible_agents}
    trace: list = []
    steps = 0
    for agent in env.possible_agents:
        env.action_space(agent).seed(seed + 7919 * env.possible_agents.index(agent))
    if parallel:
        observations, infos = env.reset(seed=seed)
        while env.agents:
            actions = {}
            for agent in env.agents:
                if not env.observation_space(agent).contains(observations[agent]):
                    raise GameContractError(f"{game_id}: observation of {agent} is outside its observation space")
                actions[agent] = _sample(env.action_space(agent), _mask_of(observations[agent], infos.get(agent)), game_id, agent)
            observations, rewards, _, _, infos = env.step(actions)
            for agent, reward in rewards.items():
                totals[agent] += _finite(game_id, agent, reward)
            trace.append(sorted((a, str(v)) for a, v in actions.items()))
            steps += 1
            if steps > max_steps:
                raise GameContractError(f"{game_id}: an episode did not end within {max_steps} steps")
        return totals, steps, trace
    env.reset(seed=seed)
    for agent in env.agent_iter():
        observation, reward, termination, truncation, info = env.last()
        totals[agent] += _finite(game_id, agent, reward)
        if termination or truncation:
            env.step(None)
            continue
        if not env.observation_space(agent).contains(observation):
            raise GameContractError(f"{game_id}: observation of {agent} is outside its observation space")
        action = _sample(env.action_space(agent), _mask_of(observation, info), game_id, agent)
        trace.append((agent, str(action)))
        env.step(action)
        steps += 1
        if steps > max_steps:
            raise GameContractError(f"{game_id}: an episode did not end within {max_steps} steps")
    return totals, steps, trace


def check_game(game_id: str, *, episodes: int = 3, seed: int = 0, max_steps: int = 10_000, **options: Any) -> None:
    """Raise `GameContractError` unless the game keeps marl's contract (see module docstring)."""
    from pettingzoo.utils.env import AECEnv, ParallelEnv

    from games import registry

    spec = registry.spec(game_id)
    env = registry.make(game_id, **options)
    parallel = isinstance(env, ParallelEnv)
    if spec.api == "parallel" and not parallel:
        raise GameContractError(f"{game_id}: the spec says parallel but make() returned {type(env).__name__}")
    if spec.api == "aec" and not isinstance(env, AECEnv):
        raise GameContractError(f"{game_id}: the spec says aec but make() returned {type(env).__name__}")
    players = spec.players(**options)
    if len(env.possible_agents) != players:
        raise GameContractError(f"{game_id}: spec says {players} players, env has {len(env.possible_agents)}")
    if spec.model_fn is not None:
        model = registry.model(game_id, **options)
        model_players = model.num_players() if callable(getattr(model, "num_players", None)) else model.num_players
        if model_players != players:
            raise GameContractError(f"{game_id}: exact model has {model_players} players, spec says {players}")
        if spec.kind == "zero-sum" and hasattr(model, "is_zero_sum") and not model.is_zero_sum():
            raise GameContractError(f"{game_id}: spec says zero-sum but the exact model is not")
    for k in range(episodes):
        first = _episode(env, parallel, seed + k, max_steps, game_id)
        second = _episode(env, parallel, seed + k, max_steps, game_id)
        if first[2] != second[2] or first[0] != second[0]:
            raise GameContractError(f"{game_id}: the same seed ({seed + k}) did not replay the same episode")
    env.close()
