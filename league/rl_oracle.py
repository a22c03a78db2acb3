"""The RL best-response oracle ("rl_br"): a marl learner trained against the meta-strategy mixture.

For a request of seat p, the other seats play the league's meta-strategy mixture, i.e. the
reach-weighted behavioural table from `league.backends.mix_tables`, sampled by information-state key;
chance is sampled from pyspiel's chance outcomes. The job drives pyspiel directly (no
PettingZoo wrapper: one environment, no per-step wrapper overhead) and hands player p's
transitions to any discrete-action learner of `marl.learners.registry` (tabular_q, dqn, ppo, ...),
observing the game's information-state tensor (`games.openspiel_env.observation_vector`, the
same vector the env and `games.extensive.tabularize` use). The loop is
`league.approx_exploitability.train_response`, which the learned best responses that bound a
league's exploitability from below share: a transition is (p's observation at a decision, p's
action, p's reward until its next decision or the end, p's next observation); the last one of an
episode is `terminated` with a zero next observation (and an all-legal next mask, so that no
learner masks a row to -inf).

After `steps` of p's decisions the learner's greedy (or, with ``greedy: false``, its final
exploring) policy is tabularised with `games.extensive.tabularize` into the member table
format. The reported value is EXACT (sequence form), and so is the gap to the exact best
response (`best_response_value`), which the history keeps as ``oracle_gap``, except in a league
that measures its exploitability approximately (`exploitability.method`, resolved: a game too
large for pyspiel's best response), where no exact best response is computed.

Jobs are plain dicts run through the league's executor; everything random comes from the
request's seed (drawn from the league RNG), so a league is reproducible and resumable. Each
response trains a new learner: nothing of a learner travels between generations.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from league.backends import OpenSpielBackend
from league.oracles import TrainedResponseOracle, register_oracle
from league.payoffs import exact_model

def rl_best_response_job(job: dict[str, Any]) -> dict[str, Any]:
    """Train `job["learner"]` as `job["seat"]` against the fixed opponents' tables -> {"policy", "value", ...}."""
    import torch
    from gymnasium import spaces

    from games.extensive import tabularize
    from league.approx_exploitability import observation_shape, train_response
    from league.players import TablePlayer
    from marl.learners.registry import build_learner

    torch.set_num_threads(1)
    torch.manual_seed(int(job["seed"]))
    game = exact_model(job["game"])
    backend = OpenSpielBackend(job["game"], game)
    seat = int(job["seat"])
    opponents = job["opponents"]
    num_actions = game.num_distinct_actions()
    observation_space = spaces.Box(low=-np.inf, high=np.inf, shape=observation_shape(game), dtype=np.float32)
    rng = np.random.default_rng(int(job["seed"]))
    learner = build_learner(
        job["learner"], job["learner_config"], observation_space, spaces.Discrete(num_actions),
        int(rng.integers(2**31 - 1)), "league.rl"
    )
    players = [None if s == seat else TablePlayer(opponents[s], num_actions) for s in range(game.num_players())]
    taken = train_response(game, seat, players, learner, int(job["steps"]), rng)
    final = learner.policy(explore=not bool(job["greedy"]))
    table = tabularize(game, {seat: final, **{s: final for s in range(game.num_players()) if s != seat}})
    return {**backend.trained_response(seat, table, opponents, bool(job.get("exact_gap", True))), "steps": taken}


class RLBestResponse(TrainedResponseOracle):
    """The RL best-response oracle ("rl_br"), configured by the league's `rl` section."""

    name = "rl_br"
    counter = "steps"
    run_job = staticmethod(rl_best_response_job)

    def __init__(self, rl_config: Any, exact_gap: bool = True) -> None:
        self.config = rl_config
        self.exact_gap = exact_gap

    def job_options(self) -> dict[str, Any]:
        """The learner, its config overrides, its decisions per response and whether the member is greedy."""
        c = self.config
        return {"learner": c.learner, "learner_config": dict(c.learner_config), "steps": int(c.steps_per_generation),
                "greedy": bool(c.greedy)}

    def learner(self) -> str:
        """The marl learner's registry name."""
        return str(self.config.learner)


# A league that measures its exploitability approximately (a game too large for exact best
# responses) does not compute one per response either.
register_oracle("rl_br", lambda config: RLBestResponse(config.rl, config.exploitability.method != "approximate"))
