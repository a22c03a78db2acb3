"""League configuration: one dataclass per component holds the defaults; YAML holds overrides only.

A config file looks like::

    league:
      game: openspiel/kuhn_poker      # a registered id; options as a query string (?players=3)
      meta_solver: nash               # nash | uniform | alpharank | prd
      generations: 20
    prd:
      iterations: 20000
    rl:                               # only read by the rl_br oracle (league.oracle: rl_br)
      learner: tabular_q              # any discrete learner of marl.learners.registry
      learner_config: {alpha: 0.01}   # that learner's config overrides (checked by its class)
      steps_per_generation: 20000     # the learner's own decisions per response
      greedy: true                    # member = greedy policy (false: final exploring policy)
    search:                           # only read by the search_br oracle (league.oracle: search_br)
      method: cem                     # a searcher of marl.policy_search (cem, openai_es, snes, ...)
      search_config: {population_size: 32}  # that searcher's config overrides (checked by its class)
      generations: 30                 # search generations per response
    exploitability:                   # how each generation's exploitability is measured
      method: auto                    # exact | approximate (a lower bound) | auto (by game size)
      auto_max_information_states: 100000
      approximate: {learner: dqn, seeds: 3, steps: 50000, eval_episodes: 20000, confidence: 0.95}

Every section and key is optional. Unknown keys and wrong types are rejected with the key's
path in the message ("league.generations: expected int, got 'ten'"); YAML is read with
``yaml.safe_load`` only. `config_to_dict` gives the fully resolved config that a league
directory stores as ``config.yaml``. The meta-solver and oracle names are those of the
registries `league.meta_solvers.META_SOLVERS` and `league.oracles.ORACLES`; this module imports
the RL oracles so that their registrations are in place.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from games.nash_methods import EXACT_METHODS
from league import rl_oracle, rllib_oracle, search_oracle  # noqa: F401  (each registers its oracle)
from league.approx_exploitability import ApproximateConfig, check_approximate_config
from league.backends import BACKENDS, INITIAL_POLICIES
from league.errors import LeagueConfigError
from league.evaluation_schedule import SCHEDULES
from league.meta_solvers import META_SOLVERS as _META_SOLVER_REGISTRY
from league.oracles import ORACLES as _ORACLE_REGISTRY
from marl.config import ExecutorConfig
from marl.errors import ConfigError
from marl.schema import apply_overrides, from_dict

META_SOLVERS = tuple(_META_SOLVER_REGISTRY)
ORACLES = tuple(_ORACLE_REGISTRY)
POPULATION_MODES = ("auto", "per_seat", "shared")
EXPLOITABILITY_METHODS = ("auto", "exact", "approximate")
PAYOFF_METHODS = ("exact", "sampled")
# The exact (non-iterative) methods of games.nash.solve_nash; iterative ones would make the
# meta-strategy approximate without saying so.
NASH_METHODS = EXACT_METHODS


@dataclass
class LeagueConfig:
    """The league itself: which game, which meta-solver and oracle, how long, which seed, where."""

    game: str = "openspiel/kuhn_poker"
    meta_solver: str = field(default="nash", metadata={"choices": META_SOLVERS})
    oracle: str = field(default="exact_br", metadata={"choices": ORACLES})
    generations: int = field(default=20, metadata={"min": 0})
    seed: int = field(default=0, metadata={"min": 0})
    out: str | None = None
    # Generation-0 members: uniform over legal actions, the first legal action, or a random pure policy.
    initial_policy: str = field(default="uniform", metadata={"choices": INITIAL_POLICIES})
    # auto: one population for symmetric normal-form games, one per seat otherwise.
    populations: str = field(default="auto", metadata={"choices": POPULATION_MODES})
    # An oracle answer equal to an existing member adds a copy (fictitious play's count), not a member.
    deduplicate: bool = True
    # Stop early once the meta-strategy's exploitability is at most this.
    target_exploitability: float | None = field(default=None, metadata={"min": 0.0})
    # Fictitious play on a two-player normal-form game (meta_solver uniform, oracle exact_br,
    # deduplicate) may run up to this many generations per step, saved once per step
    # (league.fictitious); every other league runs one generation per step.
    generations_per_step: int = field(default=1, metadata={"min": 1})


@dataclass
class NashConfig:
    """The "nash" meta-solver: games.nash.solve_nash's method (constant-sum meta-games always use the LP)."""

    method: str = field(default="auto", metadata={"choices": NASH_METHODS})


@dataclass
class PRDConfig:
    """The "prd" meta-solver: projected replicator dynamics (Lanctot et al. 2017), time-averaged."""

    iterations: int = field(default=5000, metadata={"min": 1})
    step: float = field(default=0.1, metadata={"min": 0.0, "exclusive_min": True})
    gamma: float = field(default=1e-6, metadata={"min": 0.0, "max": 1.0, "exclusive_max": True})


@dataclass
class AlphaRankConfig:
    """The "alpharank" meta-solver: ranking-intensity alpha and the Moran population size m."""

    alpha: float = field(default=100.0, metadata={"min": 0.0, "exclusive_min": True})
    population_size: int = field(default=50, metadata={"min": 2})


def _default_learner_config() -> dict[str, Any]:
    return {"alpha": 0.01, "epsilon": 0.2, "gamma": 1.0}


@dataclass
class RLConfig:
    """The "rl_br" oracle: a marl learner trained for `steps_per_generation` of its own decisions per response.

    `learner` is a name of marl.learners.registry (tabular_q, dqn, ppo, ...) and `learner_config`
    its config overrides, validated by that learner's config class (errors name
    ``rl.learner_config.<key>``). A `learner_config` given in YAML replaces the default mapping
    as a whole (it is not merged key by key), so name every override the learner needs; the
    default suits tabular_q only. `greedy`: the new member is the learner's greedy policy
    (else its final exploring one). Each response trains a new learner.
    """

    learner: str = "tabular_q"
    learner_config: dict = field(default_factory=_default_learner_config)
    steps_per_generation: int = field(default=20_000, metadata={"min": 1})
    greedy: bool = True


@dataclass
class SearchOracleConfig:
    """The "search_br" oracle: a black-box search (`marl.policy_search`) for each response (`league.search_oracle`).

    `method` names a searcher of `marl.policy_search.registry` and `search_config` its config
    overrides, validated by that searcher's config class (errors name ``search.search_config.<key>``).
    `greedy`: the new member is the argmax of the search's final logits in every row (else their
    softmax). `start_from_own`: start from the seat's own meta-mixture instead of uniform play.
    """

    method: str = field(default="cem", metadata={"choices": ("cem", "openai_es", "snes", "evolution_strategy",
                                                             "genetic_algorithm", "simulated_annealing",
                                                             "metropolis_hastings", "random_search")})
    search_config: dict = field(default_factory=dict)
    generations: int = field(default=30, metadata={"min": 1})
    greedy: bool = True
    start_from_own: bool = False


@dataclass
class ExploitabilityConfig:
    """How each generation measures the meta-strategy's exploitability.

    ``exact``: the exact best responses of the game's backend. ``approximate`` (OpenSpiel games):
    learned best responses (`league.approx_exploitability`, configured by `approximate`), whose
    numbers are one-sided LOWER BOUNDS, labelled so in the history; a lower bound cannot show that a
    target was reached, so `league.target_exploitability` is refused with it. ``auto``:
    approximate for an OpenSpiel game with more than `auto_max_information_states` information
    states (all players together), exact otherwise.
    """

    method: str = field(default="auto", metadata={"choices": EXPLOITABILITY_METHODS})
    auto_max_information_states: int = field(default=100_000, metadata={"min": 1})
    approximate: ApproximateConfig = field(default_factory=ApproximateConfig)


@dataclass
class PayoffsConfig:
    """How the payoff table is measured.

    ``exact``: the backend's exact values. ``sampled`` (two-player zero-sum OpenSpiel games with
    the ``nash`` meta-solver): episodes of the members, every matchup first `min_samples`, then
    `chunk` at a time where `schedule` puts them, until the bound on the Nash meta-strategy's
    NashConv over the entries' 95% intervals is at most `epsilon` or `budget` episodes have been
    played in the generation (`league.evaluation_schedule.sample_until_bound`). The
    exploitability the league reports stays exact.
    """

    method: str = field(default="exact", metadata={"choices": PAYOFF_METHODS})
    schedule: str = field(default="bandit", metadata={"choices": SCHEDULES})
    epsilon: float = field(default=0.1, metadata={"min": 0.0, "exclusive_min": True})
    min_samples: int = field(default=10, metadata={"min": 2})
    chunk: int = field(default=20, metadata={"min": 1})
    budget: int = field(default=200_000, metadata={"min": 1})


@dataclass
class Config:
    """Everything a league run needs."""

    league: LeagueConfig = field(default_factory=LeagueConfig)
    nash: NashConfig = field(default_factory=NashConfig)
    prd: PRDConfig = field(default_factory=PRDConfig)
    alpharank: AlphaRankConfig = field(default_factory=AlphaRankConfig)
    rl: RLConfig = field(default_factory=RLConfig)
    search: SearchOracleConfig = field(default_factory=SearchOracleConfig)
    # The "rllib_ppo" oracle's options, validated by league.rllib_oracle (only read by that oracle).
    rllib: dict = field(default_factory=dict)
    exploitability: ExploitabilityConfig = field(default_factory=ExploitabilityConfig)
    payoffs: PayoffsConfig = field(default_factory=PayoffsConfig)
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)


# --- validation --------------------------------------------------------------------------------


def _build(cls: Any, data: Any, path: str) -> Any:
    """Dataclass `cls` from the overrides in `data`, validated by `marl.schema.from_dict` (errors as LeagueConfigError)."""
    try:
        return from_dict(cls, data, path)
    except LeagueConfigError:
        raise
    except ConfigError as error:
        raise LeagueConfigError(str(error)) from None


def _check_game(config: Config) -> None:
    import games
    from games.errors import GameError

    try:
        bare, options = games.parse_id(config.league.game)
        spec = games.spec(bare)
        players = spec.players(**options)
    except GameError as error:
        raise LeagueConfigError(f"league.game: {error}") from None
    if spec.exact_model not in BACKENDS:
        raise LeagueConfigError(
            f"league.game: {bare!r} has exact model {spec.exact_model!r}; a PSRO league needs a "
            f"{', '.join(BACKENDS)} game"
        )
    if players < 2:
        raise LeagueConfigError(
            f"league.game: {bare!r} has {players} player; a league needs at least 2 (for a one-player game's optimal "
            "policy: marl eval mdp)"
        )
    if config.league.oracle == "rl_br" and spec.exact_model != "openspiel":
        raise LeagueConfigError(
            f"league.oracle: the rl_br oracle needs an OpenSpiel game; {bare!r} has exact model {spec.exact_model!r}"
        )
    if config.league.oracle == "search_br" and spec.exact_model not in ("normal-form", "openspiel"):
        raise LeagueConfigError(
            f"league.oracle: the search_br oracle needs a normal-form or OpenSpiel game; {bare!r} has exact model "
            f"{spec.exact_model!r}"
        )
    if config.payoffs.method == "sampled" and not (
        spec.exact_model == "openspiel" and players == 2 and spec.kind == "zero-sum" and config.league.meta_solver == "nash"
    ):
        raise LeagueConfigError(
            "payoffs.method: 'sampled' needs a two-player zero-sum OpenSpiel game and the nash meta-solver; "
            f"this league has {bare!r} ({spec.exact_model}, {players} players, {spec.kind}) and "
            f"meta_solver {config.league.meta_solver!r}"
        )
    if config.exploitability.method == "approximate" and spec.exact_model != "openspiel":
        raise LeagueConfigError(
            f"exploitability.method: 'approximate' (learned best responses) needs an OpenSpiel game; {bare!r} has "
            f"exact model {spec.exact_model!r} (use exact or auto)"
        )


def _check_rl(config: Config) -> None:
    """Validate the `rl` section against the learner registry (only when the rl_br oracle uses it)."""
    if config.league.oracle != "rl_br":
        return
    from marl.learners.registry import learner_config

    try:
        learner_config(config.rl.learner, config.rl.learner_config, "rl")
    except ConfigError as error:
        raise LeagueConfigError(str(error)) from None


def _check_search(config: Config) -> None:
    """Validate the `search` section's searcher config (only when the search_br oracle uses it)."""
    if config.league.oracle != "search_br":
        return
    from marl.policy_search.registry import searcher_config

    try:
        searcher_config(config.search.method, config.search.search_config, "search.search_config")
    except ConfigError as error:
        raise LeagueConfigError(str(error)) from None


def _check_exploitability(config: Config) -> None:
    """Validate the approximate measurement's learner (when it may run) and its combination with a target."""
    method = config.exploitability.method
    # The default learner and overrides are valid; checking them would import the learner (torch)
    # into commands that only read a league (`marl league status`).
    if method != "exact" and config.exploitability.approximate != ApproximateConfig():
        try:
            check_approximate_config(config.exploitability.approximate, "exploitability.approximate")
        except ConfigError as error:
            raise LeagueConfigError(str(error)) from None
    if method == "approximate" and config.league.target_exploitability is not None:
        raise LeagueConfigError(
            "league.target_exploitability: exploitability.method 'approximate' measures a lower bound, which cannot "
            "show that the exploitability is below a target (unset the target or use the exact method)"
        )


def config_from_dict(data: Any) -> Config:
    """A validated Config from a (possibly partial) nested mapping of overrides."""
    config = _build(Config, data, "")
    _check_game(config)
    _check_rl(config)
    _check_search(config)
    _check_exploitability(config)
    return config


def config_to_dict(config: Config) -> dict[str, Any]:
    """The fully resolved config as a nested dict (what `config.yaml` of a league directory holds).

    The `rl`, `search` and `rllib` sections are left out while no oracle uses them and they hold only
    defaults, `exploitability`, `payoffs` and `executor` while they are the defaults (auto, exact, local), so that
    the stored config of an exact-oracle league names only the sections it uses.
    """
    data = dataclasses.asdict(config)
    if config.league.oracle != "rl_br" and config.rl == RLConfig():
        del data["rl"]
    if config.league.oracle != "search_br" and config.search == SearchOracleConfig():
        del data["search"]
    if config.league.oracle != "rllib_ppo" and not config.rllib:
        del data["rllib"]
    if config.exploitability == ExploitabilityConfig():
        del data["exploitability"]
    if config.payoffs == PayoffsConfig():
        del data["payoffs"]
    if config.executor == ExecutorConfig():
        del data["executor"]
    return data


def load_config_text(text: str, source: str) -> Config:
    """Parse YAML overrides (safe_load) and validate them; errors name `source` or the key path."""
    from marl.schema import load_yaml_text

    try:
        data = load_yaml_text(text, source)
    except ConfigError as error:
        raise LeagueConfigError(str(error)) from None
    return config_from_dict(data)


def load_config(path: str | Path) -> Config:
    """Read and validate a YAML config file (reading and YAML errors as in `marl.schema.load_yaml`)."""
    from marl.schema import load_yaml

    try:
        data = load_yaml(path)
    except ConfigError as error:
        raise LeagueConfigError(str(error)) from None
    return config_from_dict(data)


def with_overrides(config: Config, overrides: dict[str, Any]) -> Config:
    """A copy of `config` with dotted-path overrides (``{"league.generations": 5}``), validated.

    The same path as ``--set``: `marl.schema.apply_overrides` on the resolved config's data.
    """
    try:
        data = apply_overrides(config_to_dict(config), list(overrides.items()))
    except ConfigError as error:
        raise LeagueConfigError(str(error)) from None
    return config_from_dict(data)


def dump_config(config: Config) -> str:
    """The resolved config as YAML text."""
    import yaml

    return yaml.safe_dump(config_to_dict(config), sort_keys=False)
