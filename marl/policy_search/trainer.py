"""Black-box policy search as a `marl train` trainer: one generation per train step, evaluated on the run's executor.

``train.trainer: cem`` (or ``openai_es``, ``snes``, ``evolution_strategy``, ``genetic_algorithm``,
``simulated_annealing``, ``metropolis_hastings``, ``random_search``) searches the flat parameter
vector of a `marl.policy_search.policies.FlatPolicy` (linear with ``hidden_sizes: []``, else a
tanh MLP) for the one agent of a single-agent game (``gym/CartPole-v1``, ``gym/Pendulum-v1``).
Its ``trainer_config`` holds the searcher's own keys (`CEMConfig` and the rest) beside the
`SearchSettings` every method shares.

A train step is one generation: ``ask()`` the population, evaluate every individual with
`play_episodes` as one job per individual through ``executor.map`` (local by default; with
``train.executor.kind: ray`` the jobs are Ray tasks with its retries and timeouts, and since a
job is a pure function of its contents the search is the same under either), then ``tell()`` the
fitness. With ``common_seeds`` every individual of a generation plays the same episode seeds
(common random numbers: differences in fitness are the policies', not the episodes'). The
generation's env steps count toward ``num_env_steps``; the last generation is played whole, so a
run may end a little past it.

Evaluation plays the search's ``center()`` (CEM's and ES's mean, the fittest chain or parent) on
evaluation seeds; ``eval/best_fitness`` is the best training fitness seen. Checkpoints hold the
searcher's `state_dict()` (between generations), so a resumed run is the uninterrupted one.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from marl.core import AgentID, Executor, GameHandle, TrainStep, Transitions
from marl.ctde.spaces import only_agent
from marl.errors import CheckpointError
from marl.executors import LocalExecutor
from marl.policy_search.kit import Population, SearchBase
from marl.policy_search.policies import EpisodeJob, FlatPolicy, play_episodes, policy_spec
from marl.policy_search.registry import SEARCHERS

__all__ = ["CEMTrainerConfig", "EvolutionStrategyTrainerConfig", "GeneticAlgorithmTrainerConfig",
           "MetropolisHastingsTrainerConfig", "OpenAIESTrainerConfig", "PolicySearch", "RandomSearchTrainerConfig",
           "SNESTrainerConfig", "SearchSettings", "SimulatedAnnealingTrainerConfig"]


@dataclass
class SearchSettings:
    """What every search trainer shares: the policy network and how an individual is evaluated."""

    hidden_sizes: tuple[int, ...] = (16,)  # () is the linear policy
    episodes_per_candidate: int = field(default=1, metadata={"min": 1})
    common_seeds: bool = True  # every individual of a generation plays the same episode seeds
    max_episode_steps: int | None = field(default=None, metadata={"min": 1})  # cap on top of the game's own
    scale_observations: bool = False  # divide bounded observation entries by their bound (policies.policy_spec)


def _trainer_config(name: str, searcher_name: str) -> type:
    """The trainer config ``name``: searcher `searcher_name`'s config class and `SearchSettings` in one dataclass.

    Its class attribute ``searcher`` is the searcher class `PolicySearch` builds.
    """
    searcher, config_class = SEARCHERS[searcher_name]
    doc = f"``trainer: {searcher_name}`` — `{searcher.__module__}.{searcher.__name__}` on a flat policy."
    cls = dataclasses.make_dataclass(name, [], bases=(config_class, SearchSettings),
                                     namespace={"searcher": searcher, "__doc__": doc})
    cls.__module__ = __name__
    return cls


CEMTrainerConfig = _trainer_config("CEMTrainerConfig", "cem")
OpenAIESTrainerConfig = _trainer_config("OpenAIESTrainerConfig", "openai_es")
SNESTrainerConfig = _trainer_config("SNESTrainerConfig", "snes")
EvolutionStrategyTrainerConfig = _trainer_config("EvolutionStrategyTrainerConfig", "evolution_strategy")
GeneticAlgorithmTrainerConfig = _trainer_config("GeneticAlgorithmTrainerConfig", "genetic_algorithm")
SimulatedAnnealingTrainerConfig = _trainer_config("SimulatedAnnealingTrainerConfig", "simulated_annealing")
MetropolisHastingsTrainerConfig = _trainer_config("MetropolisHastingsTrainerConfig", "metropolis_hastings")
RandomSearchTrainerConfig = _trainer_config("RandomSearchTrainerConfig", "random_search")


class PolicySearch:
    """A `marl.core.SelfCollecting`, `marl.core.UsesExecutor` trainer running one black-box search (module docstring)."""

    def __init__(self, config: Any, game: GameHandle, seed: int, executor: Executor | None = None) -> None:
        """The searcher `config.searcher` over a flat policy for the one agent of `game`."""
        self.agent: AgentID = only_agent(game, "policy search")
        self.config = config
        self.handle = game
        self.seed = int(seed)
        self.executor: Executor = executor or LocalExecutor()
        self.trained_agents: list[AgentID] = [self.agent]
        self.action_shape = tuple(getattr(game.action_spaces[self.agent], "shape", ()) or ())
        self.spec = policy_spec(game.observation_spaces[self.agent], game.action_spaces[self.agent],
                                config.hidden_sizes, config.scale_observations)
        streams = np.random.SeedSequence(self.seed).spawn(3)
        x0 = self.spec.initial_params(np.random.default_rng(streams[0]))
        self.searcher: SearchBase = type(config).searcher(config, x0, int(streams[1].generate_state(1)[0]))
        self.episode_seed_root = int(streams[2].generate_state(1)[0])
        self.env_steps = 0
        self.episodes = 0

    def _jobs(self, population: Population, seeds_of: Any) -> list[EpisodeJob]:
        options = tuple(sorted(self.handle.game_options.items()))
        return [EpisodeJob(self.handle.game_id, options, self.spec, population, i, seeds_of(i),
                           self.config.max_episode_steps) for i in range(len(population))]

    def _seeds(self, *stream: int, count: int) -> tuple[int, ...]:
        return tuple(int(s) for s in np.random.SeedSequence([self.episode_seed_root, *stream]).generate_state(count))

    def train_step(self, max_env_steps: int) -> TrainStep:
        """One generation: ask, evaluate every individual on the executor, tell (module docstring)."""
        config, generation = self.config, self.searcher.generation
        population = self.searcher.ask()
        episodes = config.episodes_per_candidate
        if config.common_seeds:
            shared = self._seeds(generation, count=episodes)
            seeds_of = lambda i: shared  # noqa: E731
        else:
            seeds_of = lambda i: self._seeds(generation, i, count=episodes)  # noqa: E731
        results = self.executor.map(play_episodes, self._jobs(population, seeds_of))
        fitness = np.array([np.mean(returns) for returns, _ in results])
        charts = self.searcher.tell(fitness)
        returns = [r for rs, _ in results for r in rs]
        lengths = [float(n) for _, ns in results for n in ns]
        steps = int(sum(lengths))
        self.env_steps += steps
        self.episodes += len(lengths)
        metrics = {f"search/charts/{k}": float(v) for k, v in charts.items()}
        metrics["search/losses/negative_fitness"] = -float(fitness.mean())  # what the search minimises
        metrics["search/charts/generation"] = float(self.searcher.generation)
        metrics["search/charts/evaluations"] = float(self.searcher.evaluations)
        return TrainStep(env_steps=steps, metrics=metrics, returns={self.agent: returns}, lengths=lengths)

    def evaluate(self, num_episodes: int, seed: int) -> dict[str, float]:
        """The search's center on `num_episodes` evaluation seeds: ``eval/mean_return`` and friends."""
        seeds = tuple(int(s) for s in np.random.SeedSequence([int(seed), 11]).generate_state(max(num_episodes, 1)))
        population = Population(params=self.searcher.center()[None])
        returns, lengths = play_episodes(self._jobs(population, lambda i: seeds)[0])
        return {"eval/mean_return": float(np.mean(returns)), "eval/min_return": float(np.min(returns)),
                "eval/mean_length": float(np.mean(lengths)), "eval/best_fitness": float(self.searcher.best_fitness)}

    # --- JointLearner ---------------------------------------------------------------------------

    def policies(self, explore: bool = True) -> dict[AgentID, FlatPolicy]:
        """The center's policy (the search has no separate exploring policy: its population explores)."""
        return {self.agent: FlatPolicy(self.spec, self.searcher.center(), self.action_shape)}

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """No-op: a search learns from the fitness of whole episodes it plays itself."""

    def update(self) -> dict[str, float]:
        """No-op: the search moves in `train_step`."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        """The searcher's state and the counters."""
        return {"searcher": self.searcher.state_dict(), "env_steps": self.env_steps, "episodes": self.episodes}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore `state_dict()`."""
        try:
            self.searcher.load_state_dict(state["searcher"])
            self.env_steps, self.episodes = int(state["env_steps"]), int(state["episodes"])
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"policy search: not a saved search ({error})") from None
