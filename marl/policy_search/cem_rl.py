"""CEM-RL (Pourchot & Sigaud 2019): the cross-entropy method over TD3's actor, half of every population improved by TD3.

The cross-entropy method (A13.70) searches the flat parameters of TD3's deterministic actor
(A13.185), and TD3's critics, trained on the replay of every individual's episodes, give half of
each population a push by policy gradient before it is evaluated. One train step is one
generation:

1. sample N actors θ_i ∼ N(μ, Σ) (`marl.policy_search.cem.CEM`, diagonal Σ);
2. for the first ⌈ρ_RL N⌉ of them, once the replay holds ``learning_starts`` transitions: load θ_i
   into TD3's actor (and its target), take K TD3 gradient steps — both critics, and the actor
   every ``policy_delay`` of them — and read θ_i back; K is the env steps of the previous
   generation divided among the RL actors (the paper's schedule: as many steps as were collected);
3. evaluate every actor for one episode, noise-free, storing its transitions in the replay;
4. the CEM update from the N actors as evaluated (the improved ones included) and their returns.

Until the replay holds ``learning_starts`` transitions the first generations are plain CEM.
Evaluation plays μ. The trainer is single-agent and Box-action (TD3's); it runs in this process
(the actors' episodes feed one replay). Checkpoints hold TD3's state (networks, optimisers,
replay), the CEM state and the counters, and each episode is seeded by (seed, generation,
individual), so a resumed run is the uninterrupted one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
import torch
from gymnasium import spaces

from marl.collector import VectorCollector
from marl.core import AgentID, GameHandle, TrainStep, Transitions
from marl.ctde.spaces import only_agent
from marl.errors import CheckpointError, ConfigError
from marl.learners.td3 import TD3, TD3Config
from marl.policy_search.cem import CEM, CEMConfig
from marl.schema import from_dict, validate

__all__ = ["CEMRL", "CEMRLConfig"]


@dataclass
class CEMRLConfig:
    """CEM-RL: the CEM over the actor (the paper's defaults: N = 10, half elite, half RL) and TD3's overrides."""

    population_size: int = field(default=10, metadata={"min": 2})
    elite_fraction: float = field(default=0.5, metadata={"min": 0.0, "max": 1.0, "exclusive_min": True})
    rl_fraction: float = field(default=0.5, metadata={"min": 0.0, "max": 1.0})  # ρ_RL: share improved by TD3
    sigma: float = field(default=0.03, metadata={"min": 0.0, "exclusive_min": True})  # initial σ (√1e-3)
    extra_noise: float = field(default=1e-3, metadata={"min": 0.0})  # variance added at generation 0
    extra_noise_decay: float = field(default=0.95, metadata={"min": 0.0, "max": 1.0})
    td3: dict = field(default_factory=dict)  # TD3Config overrides (errors name train.trainer_config.td3.<key>)

    def __post_init__(self) -> None:
        """Check every field against its bounds."""
        validate(self, "cem_rl")


class CEMRL:
    """A `marl.core.SelfCollecting` trainer: CEM over TD3's actor with half the population trained by TD3."""

    def __init__(self, config: CEMRLConfig, game: GameHandle, seed: int) -> None:
        """TD3 (its config from ``config.td3``) for the one agent of `game`, and a CEM around TD3's initial actor."""
        self.agent: AgentID = only_agent(game, "cem_rl")
        if not isinstance(game.action_spaces[self.agent], spaces.Box):
            raise ConfigError(f"train.trainer: cem_rl needs Box actions (TD3's), got {game.action_spaces[self.agent]}")
        self.config = config
        self.handle = game
        self.seed = int(seed)
        self.trained_agents: list[AgentID] = [self.agent]
        td3_config = from_dict(TD3Config, dict(config.td3), "train.trainer_config.td3")
        self.td3 = TD3(td3_config, game.observation_spaces[self.agent], game.action_spaces[self.agent], self.seed)
        x0 = torch.nn.utils.parameters_to_vector(self.td3.actor.parameters()).detach().double().numpy()
        cem = CEMConfig(population_size=config.population_size, elite_fraction=config.elite_fraction,
                        sigma=config.sigma, extra_noise=config.extra_noise, extra_noise_decay=config.extra_noise_decay)
        self.cem = CEM(cem, x0, int(np.random.SeedSequence([self.seed, 1]).generate_state(1)[0]))
        self.env_steps = 0
        self.last_generation_steps = 0

    def _load_actor(self, theta: np.ndarray) -> None:
        """θ into TD3's actor and its target."""
        vector = torch.as_tensor(theta, dtype=torch.float32)
        torch.nn.utils.vector_to_parameters(vector, self.td3.actor.parameters())
        torch.nn.utils.vector_to_parameters(vector, self.td3.actor_target.parameters())

    def _actor(self) -> np.ndarray:
        return torch.nn.utils.parameters_to_vector(self.td3.actor.parameters()).detach().double().numpy()

    def _episode(self, seed: int) -> tuple[Transitions, float, int]:
        """One noise-free episode of the loaded actor: its transitions, return and length."""
        collector = VectorCollector(self.handle.make_env, 1, seed=seed)
        data = collector.collect_episodes({self.agent: self.td3.snapshot(explore=False)}, 1)[self.agent]
        stats = collector.episode_stats()
        collector.close()
        return data, float(stats.returns[self.agent][0]), int(stats.lengths[0])

    def train_step(self, max_env_steps: int) -> TrainStep:
        """One generation: sample, improve the RL half by TD3, evaluate everyone, refit the CEM (module docstring)."""
        config, generation = self.config, self.cem.generation
        # 1. sample N actors
        population = self.cem.ask()
        actors = [population.candidate(i) for i in range(len(population))]
        # 2. TD3 gradient steps on the RL half, once the replay is warm
        num_rl = math.ceil(config.rl_fraction * len(actors)) if not self.td3.replay.warming_up else 0
        losses: list[float] = []
        steps_each = self.last_generation_steps // max(num_rl, 1)
        for i in range(num_rl):
            self._load_actor(actors[i])
            for _ in range(steps_each):
                metrics = self.td3.update_step(self.td3.batch(self.td3.replay.sample()))
                losses.append(metrics["losses/critic"])
            actors[i] = self._actor()
        # 3. one noise-free episode per actor, into the replay
        seeds = np.random.SeedSequence([self.seed, 2, generation]).generate_state(len(actors))
        fitness, returns, lengths = [], [], []
        for actor, episode_seed in zip(actors, seeds):
            self._load_actor(actor)
            data, episode_return, length = self._episode(int(episode_seed))
            self.td3.observe(data)
            fitness.append(episode_return)
            returns.append(episode_return)
            lengths.append(float(length))
        # 4. the CEM update from the actors as evaluated
        charts = self.cem.tell(np.asarray(fitness), evaluated=np.stack(actors))
        self._load_actor(self.cem.center())
        steps = int(sum(lengths))
        self.env_steps += steps
        self.last_generation_steps = steps
        metrics = {f"cem_rl/charts/{k}": float(v) for k, v in charts.items()}
        metrics["cem_rl/charts/rl_actors"] = float(num_rl)
        metrics["cem_rl/charts/gradient_steps"] = float(self.td3.num_gradient_steps)
        metrics["cem_rl/losses/negative_fitness"] = -float(np.mean(fitness))
        if losses:
            metrics["cem_rl/losses/critic"] = float(np.mean(losses))
        return TrainStep(env_steps=steps, metrics=metrics, returns={self.agent: returns}, lengths=lengths)

    def evaluate(self, num_episodes: int, seed: int) -> dict[str, float]:
        """μ, noise-free, on `num_episodes` seeded episodes (not stored in the replay)."""
        self._load_actor(self.cem.center())
        collector = VectorCollector(self.handle.make_env, max(num_episodes, 1), seed=int(seed))
        collector.collect_episodes({self.agent: self.td3.snapshot(explore=False)}, max(num_episodes, 1))
        returns = collector.episode_stats().returns[self.agent]
        collector.close()
        return {"eval/mean_return": float(np.mean(returns)), "eval/best_fitness": float(self.cem.best_fitness)}

    # --- JointLearner ---------------------------------------------------------------------------

    def policies(self, explore: bool = True) -> dict[AgentID, Any]:
        """μ's deterministic actor."""
        self._load_actor(self.cem.center())
        return {self.agent: self.td3.snapshot(explore=False)}

    def observe(self, transitions: Mapping[AgentID, Transitions]) -> None:
        """No-op: CEM-RL plays its own episodes."""

    def update(self) -> dict[str, float]:
        """No-op: CEM-RL learns in `train_step`."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        """TD3's state (networks, optimisers, replay), the CEM's, and the counters."""
        return {"td3": self.td3.state_dict(), "cem": self.cem.state_dict(), "env_steps": self.env_steps,
                "last_generation_steps": self.last_generation_steps}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore `state_dict()`."""
        try:
            self.td3.load_state_dict(state["td3"])
            self.cem.load_state_dict(state["cem"])
            self.env_steps = int(state["env_steps"])
            self.last_generation_steps = int(state["last_generation_steps"])
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"cem_rl: not a saved CEM-RL state ({error})") from None
