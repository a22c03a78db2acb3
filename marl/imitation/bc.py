"""Behavioural cloning (A13.226–A13.227): a policy fitted to demonstrations by maximum likelihood.

`BehaviourCloning` (learner ``"bc"``) fits the actor of the actor-critic kit's `ActorCritic` —
the network PPO, A2C and TRPO use, so a cloned policy is an `ActorCriticPolicy` like theirs —
to a `marl.imitation.demonstrations.Demonstrations` by minimising, over minibatches of
(observation, action) pairs,

    L(θ) = − mean log π_θ(a|s) − w_H mean H(π_θ(·|s)) + w_2 Σ ‖θ‖²,

the negative log-likelihood of A13.227 with the entropy and L2 terms of the `imitation`
package's BC (w_H = ``entropy_coef``, default 10⁻³; w_2 = ``l2_weight``). Discrete actions use the
masked categorical, so where the demonstrations carry legal-action masks the likelihood is taken
over the legal actions only; Box actions use the kit's diagonal Gaussian (a state-independent
log-std, learned). The critic is left untrained.

Data: ``demonstrations`` names a demonstrations file (``agent`` picks one recorded agent,
``episodes`` the first N episodes); from Python a `Demonstrations` can be handed to the
constructor instead. Minibatches run through shuffled epochs of the dataset, drawn from the
learner's generator.

Two ways to train. `fit(epochs)` is the offline fit of A13.227. In a `marl train` run
(``learner: bc``) the learner's own policy plays the game, only so that the run evaluates it
as it goes: the rows it observes are dropped, and every ``update()`` takes ``gradient_steps``
minibatch steps on the demonstrations (the run's env steps are its clock, not its data).

`clone` distils any policies — a search member of a league included — into one such network per
agent: it records them playing each other and clones each agent's moves.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np
import torch
from gymnasium import spaces

from marl.core import AgentID, Transitions
from marl.errors import CheckpointError, ConfigError
from marl.imitation.demonstrations import Demonstrations, DemonstrationsError, load_demonstrations
from marl.learners.actor_critic import ActorCriticLearner, ActorCriticNetworkConfig

__all__ = ["BCConfig", "BehaviourCloning", "clone", "demonstrations_for"]


@dataclass
class BCConfig(ActorCriticNetworkConfig):
    """Behavioural cloning: the dataset, the minibatches and the loss weights (the network fields are the kit's)."""

    section: ClassVar[str] = "bc"

    demonstrations: str | None = None  # a demonstrations file (marl demos record); None: handed in from Python
    agent: str | None = None  # learn from this recorded agent's rows only (None: every recorded agent's)
    episodes: int | None = field(default=None, metadata={"min": 1})  # the first N recorded episodes (None: all)
    batch_size: int = field(default=32, metadata={"min": 1})
    gradient_steps: int = field(default=1, metadata={"min": 1})  # minibatch steps per update() in a marl train run
    l2_weight: float = field(default=0.0, metadata={"min": 0.0})  # w_2 of Σ‖θ‖²
    learning_rate: float = field(default=1e-3, metadata={"min": 0.0, "exclusive_min": True})
    adam_eps: float = field(default=1e-8, metadata={"min": 0.0, "exclusive_min": True})
    entropy_coef: float = 1e-3  # w_H, the entropy bonus's weight
    max_grad_norm: float | None = field(default=None, metadata={"min": 0.0, "exclusive_min": True})

    _UNUSED: ClassVar[tuple[str, ...]] = ("gamma", "value_coef", "normalize_advantages", "normalize_values")

    def __post_init__(self) -> None:
        """The kit's checks; the kit's return and critic fields must keep their defaults (BC has neither)."""
        super().__post_init__()
        defaults = ActorCriticNetworkConfig()
        for name in self._UNUSED:
            if getattr(self, name) != getattr(defaults, name):
                raise ConfigError(f"{self.section}.{name}: not used by behavioural cloning (no return, no critic)")


def demonstrations_for(path: str | None, given: Demonstrations | None, *, agent: str | None, episodes: int | None,
                       section: str) -> Demonstrations:
    """The demonstrations a learner trains on: `given`, else the file at `path`, cut to `agent` and `episodes`."""
    if given is None:
        if path is None:
            raise ConfigError(f"{section}.demonstrations: a demonstrations file is required (marl demos record ...)")
        given = load_demonstrations(path)
    try:
        return given.select(episodes=episodes, agent=agent)
    except DemonstrationsError as error:
        raise ConfigError(f"{section}.demonstrations: {error}") from None


class BehaviourCloning(ActorCriticLearner):
    """Maximum-likelihood fit of the kit's actor to demonstrations (module docstring)."""

    algorithm = "bc"
    config_class = BCConfig

    def __init__(self, config: BCConfig, observation_space: spaces.Space, action_space: spaces.Space, seed: int,
                 *, demonstrations: Demonstrations | None = None) -> None:
        """The network (from `seed`), and the dataset, checked against the spaces."""
        super().__init__(config, observation_space, action_space, seed)
        self.demonstrations = demonstrations_for(config.demonstrations, demonstrations, agent=config.agent,
                                                 episodes=config.episodes, section=config.section)
        data = self.demonstrations.transitions()
        try:
            self.check_transitions(data)
        except ConfigError as error:
            raise ConfigError(f"{config.section}.demonstrations do not fit this game: {error}") from None
        if self.discrete and data.legal_mask is not None and data.legal_mask.shape[1] != int(action_space.n):
            raise ConfigError(f"{config.section}.demonstrations: masks have {data.legal_mask.shape[1]} entries, "
                              f"the game has {int(action_space.n)} actions")
        self._obs = self.encode(data.obs)
        self._actions = self.action_tensor(data.actions)
        self._masks = self.mask_tensor(data.legal_mask)
        if self._masks is not None:
            chosen = self._masks[torch.arange(len(self._actions)), self._actions]
            if not bool(chosen.all()):
                raise ConfigError(f"{config.section}.demonstrations: some recorded actions are illegal under their masks")
        self._order = np.zeros(0, dtype=np.int64)  # this epoch's row order, consumed from the front
        self.epochs = 0  # passes over the dataset begun

    # --- learning ----------------------------------------------------------------------------------

    def observe(self, transitions: Transitions) -> None:
        """Drop the run's own rows: behavioural cloning learns from the demonstrations alone."""

    def _ready(self) -> bool:
        return True

    def _learn(self) -> dict[str, float]:
        return self._steps(self.config.gradient_steps)

    def fit(self, epochs: int | None = None, *, steps: int | None = None) -> dict[str, float]:
        """`epochs` passes over the dataset in minibatches, or `steps` minibatch steps; the last minibatch's metrics."""
        if (epochs is None) == (steps is None):
            raise ConfigError("fit takes epochs or steps, not both or neither")
        count = epochs if steps is None else steps
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
            raise ConfigError(f"{'epochs' if steps is None else 'steps'} must be a positive int, got {count!r}")
        per_epoch = math.ceil(len(self.demonstrations) / self.config.batch_size)
        metrics = self._steps(int(count) * per_epoch if steps is None else int(count))
        self.num_updates += 1
        return metrics

    def loss(self, rows: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
        """L(θ) on the dataset rows `rows` (module docstring), and its parts as metrics."""
        masks = None if self._masks is None else self._masks[rows]
        dist = self.network.distribution(self._obs[rows], masks)
        nll = -dist.log_prob(self._actions[rows]).mean()
        entropy = dist.entropy().mean()
        loss = nll - self.config.entropy_coef * entropy
        if self.config.l2_weight > 0:
            loss = loss + self.config.l2_weight * sum(p.pow(2).sum() for p in self._actor_parameters())
        metrics = {"losses/bc_nll": float(nll.detach()), "losses/entropy": float(entropy.detach())}
        if self.discrete:
            metrics["charts/bc_accuracy"] = float((dist.mode() == self._actions[rows]).float().mean())
        return loss, metrics

    def _steps(self, count: int) -> dict[str, float]:
        metrics: dict[str, float] = {}
        for _ in range(count):
            loss, metrics = self.loss(torch.from_numpy(self._next_rows()))
            metrics["charts/grad_norm"] = self.gradient_step(loss)
        self.num_transitions += count * self.config.batch_size
        return metrics

    def _next_rows(self) -> np.ndarray:
        """The next minibatch's row indices: the rest of this epoch's order (a new shuffle when it runs out)."""
        if len(self._order) == 0:
            self._order = self.rng.permutation(len(self.demonstrations))
            self.epochs += 1
        rows, self._order = self._order[: self.config.batch_size], self._order[self.config.batch_size:]
        return rows

    def _actor_parameters(self) -> list[torch.Tensor]:
        """The parameters on the path from observation to action distribution (the critic's are not regularised)."""
        network = self.network
        params = list(network.trunk.parameters()) + list(network.actor.parameters())
        return params + ([] if self.discrete else [network.log_std])

    # --- state ---------------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """The kit's state plus the epoch's remaining row order and the epoch count (the data is the config's)."""
        return {**super().state_dict(), "order": self._order.copy(), "epochs": self.epochs,
                "dataset_rows": len(self.demonstrations)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore; the saved state must come from a dataset with as many rows as this one."""
        try:
            if int(state["dataset_rows"]) != len(self.demonstrations):
                raise CheckpointError(f"bc state was trained on {state['dataset_rows']} demonstration rows, "
                                      f"this dataset has {len(self.demonstrations)}")
            order = np.asarray(state["order"], dtype=np.int64)
            epochs = int(state["epochs"])
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"malformed bc state: {error!r}") from None
        super().load_state_dict(state)
        self._order, self.epochs = order, epochs


def clone(game: str, game_options: Mapping[str, Any] | None, teachers: Mapping[AgentID, Any], *, episodes: int,
          seed: int, steps: int, config: BCConfig | None = None, opening_moves: int = 0,
          agents: Sequence[AgentID] | None = None) -> tuple[dict[AgentID, BehaviourCloning], Demonstrations]:
    """Distil `teachers` (any policies: a search member's ``act_state`` too) into one fast network per agent by BC.

    Records `episodes` episodes of the teachers playing each other
    (`marl.imitation.demonstrations.record_demonstrations`, with `opening_moves` random first
    moves where they search) and fits a `BehaviourCloning` learner for each of `agents` (default:
    every agent) to its own rows for `steps` minibatch steps. Turn-based games get one network per
    seat because their observations need not say whose move it is. Returns the learners (their
    ``policy(explore=False)`` is the clone) and the demonstrations.
    """
    from marl.envs import game_handle
    from marl.imitation.demonstrations import record_demonstrations

    handle = game_handle(game, game_options)
    demos = record_demonstrations(game, game_options, teachers, episodes=episodes, seed=seed, agents=agents,
                                  source="marl.imitation.bc.clone", opening_moves=opening_moves)
    base = config or BCConfig()
    learners = {}
    for agent in demos.agents:
        learner = BehaviourCloning(dataclasses.replace(base, agent=agent), handle.observation_spaces[agent],
                                   handle.action_spaces[agent], seed, demonstrations=demos)
        learner.fit(steps=steps)
        learners[agent] = learner
    return learners, demos
