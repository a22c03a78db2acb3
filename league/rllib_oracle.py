"""The RLlib PPO oracle ("rllib_ppo"): an RLlib PPO best response (new API stack) to the meta-strategy mixture.

For a request of seat p, the game is `marl.rllib_env.MarlMultiAgentEnv` with every other seat
fixed to the league's meta-strategy mixture (the reach-weighted table of `league.backends.mix_tables`,
played inside the env by `TablePolicy`); RLlib's PPO (seed A13.179) trains seat p's RLModule,
RLlib's action-masking PPO module (``ActionMaskingTorchRLModule``, masks applied to the logits),
for ``iterations`` training iterations of ``train_batch_size`` env steps. The trained module is
wrapped as a marl `DiscretePolicy` (`marl.rllib_env.RLModulePolicy`) and tabularised by
`games.extensive.tabularize` into the member table format, so the new member joins the
population like any other; with ``greedy`` the table is the module's argmax (ties to the lowest
legal action), else its softmax. The reported value, and the gap to the exact best response
(``oracle_gap``), are exact (sequence form), as for the rl_br oracle.

The options are the league config's ``rllib:`` section (`RLlibPPOOptions`; errors name
``rllib.<key>``). Each job is a plain dict run through the league's executor: under the
RayExecutor it is a Ray task that builds its Algorithm in that worker (one env runner and the
learner in-process: no nested actors); under the LocalExecutor the job starts a local Ray of
one CPU if none runs, which RLlib needs. RLlib's sampling is seeded (``debugging(seed=...)``)
from the request's seed; a rerun gives the same member up to RLlib's own nondeterminism
(torch kernels), which exact runs (exact_br) do not have.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from league.backends import OpenSpielBackend
from league.errors import LeagueConfigError, LeagueError
from league.oracles import TrainedResponseOracle, register_oracle
from league.payoffs import exact_model
from marl.errors import ConfigError
from marl.play import sample_actions
from marl.schema import from_dict, validate

__all__ = ["RLlibPPOOptions", "RLlibPPOOracle", "TablePolicy", "rllib_ppo_best_response_job"]


@dataclass
class RLlibPPOOptions:
    """The rllib_ppo oracle's options (the league config's ``rllib:`` section)."""

    iterations: int = field(default=12, metadata={"min": 1})  # PPO training iterations per response
    train_batch_size: int = field(default=1000, metadata={"min": 1})  # env steps per iteration
    num_envs: int = field(default=16, metadata={"min": 1})  # env copies stepped together by the env runner
    minibatch_size: int = field(default=250, metadata={"min": 1})
    num_epochs: int = field(default=6, metadata={"min": 1})
    lr: float = field(default=1e-3, metadata={"min": 0.0})
    gamma: float = field(default=1.0, metadata={"min": 0.0, "max": 1.0})
    lambda_: float = field(default=1.0, metadata={"min": 0.0, "max": 1.0})
    entropy_coeff: float = field(default=0.01, metadata={"min": 0.0})
    hidden: list[int] = field(default_factory=lambda: [64, 64], metadata={"min": 1, "min_length": 1})
    greedy: bool = True

    def __post_init__(self) -> None:
        try:
            validate(self, "rllib")
        except ConfigError as error:
            raise LeagueConfigError(str(error)) from None
        if self.minibatch_size > self.train_batch_size:
            raise LeagueConfigError(
                f"rllib.minibatch_size: {self.minibatch_size} is larger than rllib.train_batch_size {self.train_batch_size}"
            )


def options_from_dict(data: Any) -> RLlibPPOOptions:
    """Validated options from the ``rllib:`` mapping (LeagueConfigError naming ``rllib.<key>``)."""
    try:
        return from_dict(RLlibPPOOptions, data, "rllib")
    except ConfigError as error:
        raise LeagueConfigError(str(error)) from None


class TablePolicy:
    """A tabular policy of one player of an OpenSpiel game as a marl `DiscretePolicy` (rows found by observation).

    The information-state tensor identifies the information state in the games a league
    plays (perfect recall), so a row is looked up by the observation's bytes.
    """

    def __init__(self, game: Any, player: int, table: Any) -> None:
        from games.extensive import enumerate_info_states

        self.rows: dict[bytes, np.ndarray] = {}
        for key, obs, _ in enumerate_info_states(game)[player]:
            self.rows[np.asarray(obs, dtype=np.float32).tobytes()] = np.asarray(table[key], dtype=np.float64)

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """The table's rows for a batch of observations, `[B, A]`."""
        try:
            return np.stack([self.rows[np.asarray(o, dtype=np.float32).tobytes()] for o in obs])
        except KeyError:
            raise LeagueError("an observation matches no information state of the opponent's table") from None

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """Sample one action per row of the table (`marl.play.sample_actions`)."""
        return sample_actions(self.action_probabilities(obs, legal_mask), rng)


class _Greedy:
    """The argmax (lowest index on ties) of a discrete policy's probabilities, as a one-hot policy."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        probs = self.inner.action_probabilities(obs, legal_mask)
        out = np.zeros_like(probs)
        out[np.arange(len(probs)), probs.argmax(axis=1)] = 1.0
        return out


def _ppo_config(job: dict[str, Any], env_config: dict[str, Any]) -> Any:
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.rllib.examples.rl_modules.classes.action_masking_rlm import ActionMaskingTorchRLModule

    from marl.rllib_env import MarlMultiAgentEnv

    o = job["options"]
    # RLlib's own action-masking PPO module: the env's "action_mask" is applied to the logits.
    module = RLModuleSpec(module_class=ActionMaskingTorchRLModule, model_config={"fcnet_hiddens": list(o["hidden"]),
                                                                                 "head_fcnet_hiddens": []})
    return (
        PPOConfig()
        .environment(MarlMultiAgentEnv, env_config=env_config)
        .multi_agent(policies={"learner"}, policy_mapping_fn=lambda agent_id, episode, **kwargs: "learner")
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={"learner": module}))
        .env_runners(num_env_runners=0, num_envs_per_env_runner=int(o["num_envs"]))
        .learners(num_learners=0)
        .training(
            train_batch_size_per_learner=int(o["train_batch_size"]),
            minibatch_size=int(o["minibatch_size"]),
            num_epochs=int(o["num_epochs"]),
            lr=float(o["lr"]),
            gamma=float(o["gamma"]),
            lambda_=float(o["lambda_"]),
            entropy_coeff=float(o["entropy_coeff"]),
        )
        .debugging(seed=int(job["seed"]), log_level="ERROR")
        .reporting(metrics_num_episodes_for_smoothing=1)
    )


def rllib_ppo_best_response_job(job: dict[str, Any]) -> dict[str, Any]:
    """Train RLlib PPO as `job["seat"]` against the fixed opponents' tables -> {"policy", "value", ...}."""
    import ray
    import torch

    from games.extensive import tabularize
    from games.openspiel_env import agent_name
    from marl.executors.ray import connect
    from marl.rllib_env import RLModulePolicy

    torch.set_num_threads(1)
    started = connect(None, 1) if not ray.is_initialized() else False
    game = exact_model(job["game"])
    backend = OpenSpielBackend(job["game"], game)
    seat = int(job["seat"])
    opponents = job["opponents"]
    fixed = {agent_name(s): TablePolicy(game, s, opponents[s]) for s in range(game.num_players()) if s != seat}
    env_config = {"game": job["game"], "fixed": fixed, "seed": int(job["seed"])}
    algo = _ppo_config(job, env_config).build_algo()
    try:
        episodes = 0
        for _ in range(int(job["options"]["iterations"])):
            result = algo.train()
            episodes = int(result.get("env_runners", {}).get("num_episodes_lifetime", episodes))
        policy: Any = RLModulePolicy(algo.get_module("learner"), masked_input=True)
        if job["options"]["greedy"]:
            policy = _Greedy(policy)
        table = tabularize(game, {s: policy for s in range(game.num_players())})
    finally:
        algo.stop()
        if started:
            ray.shutdown()
    return {**backend.trained_response(seat, table, opponents), "episodes": episodes}


class RLlibPPOOracle(TrainedResponseOracle):
    """The RLlib PPO oracle ("rllib_ppo"), configured by the league's ``rllib:`` section."""

    name = "rllib_ppo"
    counter = "episodes"
    run_job = staticmethod(rllib_ppo_best_response_job)

    def __init__(self, rllib_config: Any) -> None:
        self.options = rllib_config if isinstance(rllib_config, RLlibPPOOptions) else options_from_dict(rllib_config)

    def job_options(self) -> dict[str, Any]:
        """The PPO options, as a plain dict."""
        import dataclasses

        return {"options": dataclasses.asdict(self.options)}

    def learner(self) -> str:
        """Always "rllib_ppo"."""
        return "rllib_ppo"


register_oracle("rllib_ppo", lambda config: RLlibPPOOracle(config.rllib))
