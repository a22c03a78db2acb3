"""The RL best-response oracle ("rl_br"): a marl learner trained against the meta-strategy mixture.

For a request of seat p, the other seats play the league's meta-strategy mixture, i.e. the
reach-weighted behavioural table from `league.backends.mix_tables`, sampled by information-state key;
chance is sampled from pyspiel's chance outcomes. The job drives pyspiel directly (no
PettingZoo wrapper: one environment, no per-step wrapper overhead) and hands player p's
transitions to any discrete-action learner of `marl.learners.registry` (tabular_q, dqn, ppo, ...),
observing the game's information-state tensor (`games.openspiel_env.observation_vector`, the
same vector the env and `games.extensive.tabularize` use).

A transition is (p's observation at a decision, p's action, p's reward until its next decision
or the end, p's next observation); the last one of an episode is `terminated` with a zero next
observation (and an all-legal next mask, so that no learner masks a row to -inf).

After `steps` of p's decisions the learner's greedy (or, with ``greedy: false``, its final
exploring) policy is tabularised with `games.extensive.tabularize` into the member table
format. The reported value is EXACT (sequence form), and so is the gap to the exact best
response (`best_response_value`), which the history keeps as ``oracle_gap``.

Jobs are plain dicts run through the league's executor; everything random comes from the
request's seed (drawn from the league RNG), so a league is reproducible and resumable. Each
response trains a new learner: nothing of a learner travels between generations.
"""

from __future__ import annotations

import bisect
import itertools
from typing import Any

import numpy as np

from league.backends import OpenSpielBackend
from league.oracles import TrainedResponseOracle, register_oracle
from league.payoffs import exact_model

#: Player-p decisions between two `observe` + `update` calls of the learner.
_BATCH = 32


def rl_best_response_job(job: dict[str, Any]) -> dict[str, Any]:
    """Train `job["learner"]` as `job["seat"]` against the fixed opponents' tables -> {"policy", "value", ...}."""
    import torch

    from games.extensive import tabularize
    from games.openspiel_env import info_state_key, observation_vector
    from marl.core import Transitions
    from marl.learners.registry import build_learner

    torch.set_num_threads(1)
    torch.manual_seed(int(job["seed"]))
    from gymnasium import spaces

    game = exact_model(job["game"])
    backend = OpenSpielBackend(job["game"], game)
    seat = int(job["seat"])
    opponents = job["opponents"]
    num_actions = game.num_distinct_actions()
    obs_shape = tuple(game.information_state_tensor_shape())
    observation_space = spaces.Box(low=-np.inf, high=np.inf, shape=obs_shape, dtype=np.float32)
    action_space = spaces.Discrete(num_actions)
    rng = np.random.default_rng(int(job["seed"]))
    learner = build_learner(
        job["learner"], job["learner_config"], observation_space, action_space, int(rng.integers(2**31 - 1)), "league.rl"
    )
    # Opponent tables as cumulative rows (Python lists: a draw is one bisect, the same index as
    # numpy's searchsorted(side="right") on the same float64 partial sums, without its call cost).
    cumulative = [
        None if s == seat else {key: np.cumsum(np.asarray(row, dtype=np.float64)).tolist() for key, row in opponents[s].items()}
        for s in range(game.num_players())
    ]
    steps = int(job["steps"])
    zero_obs = np.zeros(obs_shape, dtype=np.float32)
    all_legal = np.ones(num_actions, dtype=np.int8)

    buffer: dict[str, list] = {k: [] for k in ("obs", "actions", "rewards", "next_obs", "terminated", "legal", "next_legal")}

    def flush() -> None:
        if not buffer["actions"]:
            return
        n = len(buffer["actions"])
        learner.observe(
            Transitions(
                obs=np.stack(buffer["obs"]),
                actions=np.asarray(buffer["actions"], dtype=np.int64),
                rewards=np.asarray(buffer["rewards"], dtype=np.float32),
                next_obs=np.stack(buffer["next_obs"]),
                terminated=np.asarray(buffer["terminated"], dtype=bool),
                truncated=np.zeros(n, dtype=bool),
                legal_mask=np.stack(buffer["legal"]),
                next_legal_mask=np.stack(buffer["next_legal"]),
            )
        )
        learner.update()
        for values in buffer.values():
            values.clear()

    taken = 0
    policy = learner.policy(explore=True)

    def record(pending: tuple, reward: float, next_obs: np.ndarray, terminated: bool, next_mask: np.ndarray) -> None:
        """Buffer one of p's transitions; every _BATCH of them the learner observes, updates and acts anew."""
        nonlocal taken, policy
        obs, action, mask = pending
        for key, value in zip(("obs", "actions", "rewards", "next_obs", "terminated", "legal", "next_legal"),
                              (obs, action, reward, next_obs, terminated, mask, next_mask)):
            buffer[key].append(value)
        taken += 1
        if len(buffer["actions"]) >= _BATCH:
            flush()
            policy = learner.policy(explore=True)

    while taken < steps:
        state = game.new_initial_state()
        pending: tuple[np.ndarray, int, np.ndarray] | None = None  # p's last (obs, action, mask)
        reward = 0.0
        while not state.is_terminal():
            if state.is_chance_node():
                outcomes, probs = zip(*state.chance_outcomes())
                index = bisect.bisect_right(list(itertools.accumulate(probs)), rng.random() * sum(probs))
                state.apply_action(outcomes[min(index, len(outcomes) - 1)])
                continue
            player = state.current_player()
            if player != seat:
                row = cumulative[player][info_state_key(state, player)]
                action = bisect.bisect_right(row, rng.random() * row[-1])
                action = min(action, num_actions - 1)
                if not state.legal_actions_mask(player)[action]:  # round-off at a zero-width edge
                    action = int(np.flatnonzero(np.diff(np.concatenate([[0.0], row])) > 0)[-1])
                state.apply_action(action)
                reward += float(state.rewards()[seat])
                continue
            obs = np.asarray(observation_vector(state, seat), dtype=np.float32)
            mask = np.asarray(state.legal_actions_mask(seat), dtype=np.int8)
            if pending is not None:
                record(pending, reward, obs, False, mask)
            action = int(policy.act(obs[None], mask[None], rng=rng)[0])
            pending, reward = (obs, action, mask), 0.0
            state.apply_action(action)
            reward += float(state.rewards()[seat])
        if pending is not None:
            record(pending, reward, zero_obs, True, all_legal)
    flush()

    final = learner.policy(explore=not bool(job["greedy"]))
    table = tabularize(game, {seat: final, **{s: final for s in range(game.num_players()) if s != seat}})
    return {**backend.trained_response(seat, table, opponents), "steps": taken}


class RLBestResponse(TrainedResponseOracle):
    """The RL best-response oracle ("rl_br"), configured by the league's `rl` section."""

    name = "rl_br"
    counter = "steps"
    run_job = staticmethod(rl_best_response_job)

    def __init__(self, rl_config: Any) -> None:
        self.config = rl_config

    def job_options(self) -> dict[str, Any]:
        """The learner, its config overrides, its decisions per response and whether the member is greedy."""
        c = self.config
        return {"learner": c.learner, "learner_config": dict(c.learner_config), "steps": int(c.steps_per_generation),
                "greedy": bool(c.greedy)}

    def learner(self) -> str:
        """The marl learner's registry name."""
        return str(self.config.learner)


register_oracle("rl_br", lambda config: RLBestResponse(config.rl))
