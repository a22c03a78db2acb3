"""RLlib interop (new API stack, Ray 2.60): registry games as RLlib MultiAgentEnvs, RLModules as marl policies.

`MarlMultiAgentEnv` is any game of `games.make` (a PettingZoo AECEnv or ParallelEnv) as an
``ray.rllib.env.multi_agent_env.MultiAgentEnv``:

- Observations. A game with action masks (PettingZoo's ``{"observation", "action_mask"}`` or
  ``info["action_mask"]``) gives each agent ``{"observations": obs, "action_mask": float32 mask}``,
  the layout RLlib's action-masking RLModule (``ray.rllib.examples.rl_modules.classes.
  action_masking_rlm.ActionMaskingTorchRLModule``) reads; a game without masks gives the plain
  observation.
- Turns. An AEC game returns an observation only for the agent to move (RLlib's turn-based
  convention); a ParallelEnv returns one for every live agent whose mask is not all zero.
- Rewards are credited as `marl.collector.VectorCollector` credits them: what reaches an agent
  while it waits is paid at its next observation (its next move or its final observation).
- The end. Every agent that played gets one final observation with its terminated / truncated
  flag when it finishes (``"__all__"`` when the episode ends); truncation stays truncation.
- ``fixed``: agents played inside the env by marl policies (e.g. a league's meta-strategy
  mixture), so RLlib trains only the others (a best response, `league.rllib_oracle`).

`RLModulePolicy` wraps an RLModule as a marl `DiscretePolicy` (``action_probabilities`` from the
module's inference logits, illegal actions at exactly zero), so an RLlib-trained module can be
tabularised, evaluated exactly and join a league population. `TablePolicyRLModule` and
`export_table_for_rllib` go the other way: a tabular league member (``{info_state_key: probs}``)
becomes an RLModule checkpoint that ``RLModule.from_checkpoint`` loads for RLlib inference.

``ray`` is imported at module level here; elsewhere in marl only inside the functions of `marl.executors` (docs/design.md).
"""

from __future__ import annotations

from typing import Any, Mapping

import gymnasium as gym
import numpy as np
from pettingzoo.utils.env import AECEnv, ParallelEnv
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.torch.torch_rl_module import TorchRLModule
from ray.rllib.env.multi_agent_env import MultiAgentEnv

from marl.core import AgentID, Policy
from marl.errors import ConfigError, MarlError
from marl.play import sample_actions, split_observation

__all__ = [
    "MarlMultiAgentEnv",
    "RLModulePolicy",
    "TablePolicyRLModule",
    "export_table_for_rllib",
    "masked_observation_space",
]

# Logit given to an illegal action: RLlib's own FLOAT_MIN (a finite -inf keeps softmax NaN-free).
_FLOAT_MIN = -3.4e38


def masked_observation_space(space: gym.Space) -> tuple[gym.Space, bool]:
    """The RLlib observation space of a PettingZoo agent space, and whether it carries a mask."""
    if isinstance(space, gym.spaces.Dict) and "action_mask" in space.spaces:
        inner = space.spaces.get("observation")
        mask = space.spaces["action_mask"]
        if inner is None:
            raise ConfigError("an observation space with action_mask but no observation is not supported")
        return (
            gym.spaces.Dict(
                {"observations": inner, "action_mask": gym.spaces.Box(0.0, 1.0, shape=mask.shape, dtype=np.float32)}
            ),
            True,
        )
    return space, False


class MarlMultiAgentEnv(MultiAgentEnv):
    """A `games.make` game as an RLlib MultiAgentEnv, action masks carried through (module docstring)."""

    def __init__(self, config: Mapping[str, Any] | None = None) -> None:
        """`config`: ``game`` (registry id), ``game_options``, ``fixed`` ({agent: marl Policy}), ``seed``."""
        super().__init__()
        import games

        config = dict(config or {})
        unknown = set(config) - {"game", "game_options", "fixed", "seed"}
        if unknown:
            raise ConfigError(f"MarlMultiAgentEnv config: unknown keys {sorted(unknown)}")
        if "game" not in config:
            raise ConfigError("MarlMultiAgentEnv config: 'game' (a registry id) is required")
        self.game_id = str(config["game"])
        self.env = games.make(self.game_id, **dict(config.get("game_options") or {}))
        if isinstance(self.env, ParallelEnv):
            self.parallel = True
        elif isinstance(self.env, AECEnv):
            self.parallel = False
        else:
            raise ConfigError(f"{self.game_id} is neither a PettingZoo ParallelEnv nor an AECEnv")
        self.fixed: dict[AgentID, Policy] = dict(config.get("fixed") or {})
        all_agents = list(self.env.possible_agents)
        for agent in self.fixed:
            if agent not in all_agents:
                raise ConfigError(f"MarlMultiAgentEnv config: fixed agent {agent!r} is not one of {all_agents}")
        self.possible_agents = [a for a in all_agents if a not in self.fixed]
        if not self.possible_agents:
            raise ConfigError("MarlMultiAgentEnv config: every agent is fixed; RLlib would have nobody to train")
        self.agents = list(self.possible_agents)
        self._masked: dict[AgentID, bool] = {}
        self.observation_spaces = {}
        self.action_spaces = {}
        for agent in self.possible_agents:
            space, masked = masked_observation_space(self.env.observation_space(agent))
            self.observation_spaces[agent] = space
            self.action_spaces[agent] = self.env.action_space(agent)
            self._masked[agent] = masked
        seed = config.get("seed")
        self._rng = np.random.default_rng(None if seed is None else np.random.SeedSequence([int(seed), 2]))
        self._seen: set[AgentID] = set()
        self._finished: set[AgentID] = set()
        self._current: dict[AgentID, tuple[Any, np.ndarray | None]] = {}  # parallel: live agents' (obs, mask)

    # --- the MultiAgentEnv API --------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start an episode; the first observations (of whoever is to move)."""
        if seed is not None:
            # A stream of its own: the game seeds its chance moves with `seed` itself, and fixed
            # agents drawing from the same stream would play correlated with the cards.
            self._rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
        self._seen, self._finished = set(), set()
        self.agents = list(self.possible_agents)
        if self.parallel:
            observations, infos = self.env.reset(seed=seed)
            self._current = {a: split_observation(observations[a], infos.get(a)) for a in self.env.agents}
            out = self._parallel_observations(self.env.agents)
            return out, {a: {} for a in out}
        self.env.reset(seed=seed)
        obs, rewards, terminateds, truncateds = self._aec_advance()
        # Reward before an agent's first move belongs to no action (as in the collector).
        return obs, {a: {} for a in obs}

    def step(self, action_dict: Mapping[AgentID, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Apply the exposed agents' actions (and the fixed agents'); observations, rewards, flags, infos."""
        if self.parallel:
            return self._parallel_step(action_dict)
        agent = self.env.agent_selection
        if agent not in action_dict:
            raise MarlError(f"{self.game_id}: {agent} is to move but got no action (actions for {sorted(action_dict)})")
        self.env.step(_plain(action_dict[agent]))
        obs, rewards, terminateds, truncateds = self._aec_advance()
        return obs, rewards, terminateds, truncateds, {a: {} for a in obs}

    def close(self) -> None:
        """Close the game."""
        self.env.close()

    # --- AEC ------------------------------------------------------------------------------------

    def _aec_advance(self) -> tuple[dict, dict, dict, dict]:
        """Play fixed agents and dead steps until an exposed agent is to move or the episode is over."""
        env = self.env
        obs: dict[AgentID, Any] = {}
        rewards: dict[AgentID, float] = {}
        terminateds: dict[AgentID, bool] = {}
        truncateds: dict[AgentID, bool] = {}
        while env.agents:
            agent = env.agent_selection
            observation, reward, terminated, truncated, info = env.last()
            split = split_observation(observation, info)
            if agent in self.fixed:
                if terminated or truncated:
                    env.step(None)
                else:
                    env.step(_plain(self._fixed_action(agent, *split)))
                continue
            if agent in self._seen:
                # last() holds what reached the agent since its previous move: credit it now.
                rewards[agent] = rewards.get(agent, 0.0) + float(reward)
            if terminated or truncated:
                if agent in self._seen:
                    obs[agent] = self._observation(agent, *split)
                    terminateds[agent], truncateds[agent] = bool(terminated), bool(truncated)
                    self._finished.add(agent)
                env.step(None)
                continue
            obs[agent] = self._observation(agent, *split)
            self._seen.add(agent)
            terminateds["__all__"] = truncateds["__all__"] = False
            return obs, rewards, terminateds, truncateds
        for agent in self._seen - self._finished:
            # Removed without a dead step: nothing more is known, and the MDP is not claimed over.
            obs.setdefault(agent, self._last_observation(agent))
            terminateds[agent], truncateds[agent] = False, True
            self._finished.add(agent)
        terminateds["__all__"] = all(terminateds.get(a, True) for a in self._seen) if self._seen else True
        truncateds["__all__"] = not terminateds["__all__"]
        return obs, rewards, terminateds, truncateds

    def _last_observation(self, agent: AgentID) -> Any:
        return self._observation(agent, *split_observation(self.env.observe(agent), None))

    # --- Parallel -------------------------------------------------------------------------------

    def _parallel_observations(self, agents: Any) -> dict[AgentID, Any]:
        out = {}
        for agent in agents:
            if agent in self.fixed:
                continue
            obs, mask = self._current[agent]
            if mask is None or np.asarray(mask).any():
                out[agent] = self._observation(agent, obs, mask)
                self._seen.add(agent)
        return out

    def _parallel_step(self, action_dict: Mapping[AgentID, Any]) -> tuple[dict, dict, dict, dict, dict]:
        env = self.env
        joint: dict[AgentID, Any] = {}
        for agent in env.agents:
            obs, mask = self._current[agent]
            to_move = mask is None or np.asarray(mask).any()
            if agent in self.fixed:
                joint[agent] = self._fixed_action(agent, obs, mask) if to_move else _placeholder(env.action_space(agent))
            elif agent in action_dict:
                joint[agent] = _plain(action_dict[agent])
            elif to_move:
                raise MarlError(f"{self.game_id}: {agent} is to move but got no action")
            else:
                joint[agent] = _placeholder(env.action_space(agent))
        observations, step_rewards, terminations, truncations, infos = env.step(joint)
        for agent, observation in observations.items():
            self._current[agent] = split_observation(observation, infos.get(agent))
        out = self._parallel_observations(env.agents)
        rewards = {a: float(r) for a, r in step_rewards.items() if a not in self.fixed and a in self._seen}
        terminateds: dict[AgentID, bool] = {}
        truncateds: dict[AgentID, bool] = {}
        for agent in list(self._seen - self._finished):
            terminated = bool(terminations.get(agent, False))
            truncated = bool(truncations.get(agent, False))
            if agent not in env.agents and not (terminated or truncated):
                truncated = True
            if terminated or truncated:
                obs, mask = self._current.get(agent, (None, None))
                if obs is not None:
                    out[agent] = self._observation(agent, obs, mask)
                terminateds[agent], truncateds[agent] = terminated, truncated
                self._finished.add(agent)
        done = not env.agents
        terminateds["__all__"] = done and all(terminateds.get(a, True) for a in self._seen)
        truncateds["__all__"] = done and not terminateds["__all__"]
        return out, rewards, terminateds, truncateds, {a: {} for a in out}

    # --- helpers --------------------------------------------------------------------------------

    def _observation(self, agent: AgentID, obs: Any, mask: np.ndarray | None) -> Any:
        space = self.observation_spaces[agent]
        if self._masked[agent]:
            if mask is None or not np.asarray(mask).any():
                # A final observation (nothing legal) is never acted on; all-ones keeps the
                # masked logits finite where RLlib still evaluates them (values, entropy).
                mask = np.ones(space["action_mask"].shape, dtype=np.float32)
            inner = space["observations"]
            return {
                "observations": np.asarray(obs, dtype=inner.dtype),
                "action_mask": np.asarray(mask, dtype=np.float32),
            }
        return np.asarray(obs, dtype=space.dtype) if isinstance(space, gym.spaces.Box) else obs

    def _fixed_action(self, agent: AgentID, obs: Any, mask: np.ndarray | None) -> Any:
        batch_mask = None if mask is None else np.asarray(mask, dtype=np.int8)[None]
        return self.fixed[agent].act(np.asarray(obs)[None], batch_mask, rng=self._rng)[0]


def _plain(action: Any) -> Any:
    value = np.asarray(action)
    return value.item() if value.ndim == 0 else value


def _placeholder(space: gym.Space) -> Any:
    if isinstance(space, gym.spaces.Discrete):
        return int(space.start)
    if isinstance(space, gym.spaces.Box):
        return np.asarray(space.low, dtype=space.dtype).copy()
    return space.sample()


# --- RLModule -> marl policy ----------------------------------------------------------------------


class RLModulePolicy:
    """An RLlib RLModule (discrete actions) as a marl `DiscretePolicy`: inference logits, masks respected."""

    def __init__(self, module: Any, masked_input: bool | None = None) -> None:
        """`masked_input`: the module reads ``{"observations", "action_mask"}`` (default: from its observation space)."""
        self.module = module
        if masked_input is None:
            space = module.observation_space
            masked_input = isinstance(space, gym.spaces.Dict) and "action_mask" in space.spaces
        self.masked_input = bool(masked_input)

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        """Softmax of the module's inference logits over the legal actions, `[B, A]` (zero on illegal ones)."""
        import torch

        obs = np.asarray(obs, dtype=np.float32)
        batch = len(obs)
        with torch.no_grad():
            logits = self._logits(torch.from_numpy(obs), legal_mask, batch)
        logits = logits.double().numpy()
        if legal_mask is not None:
            legal = np.asarray(legal_mask).reshape(batch, -1).astype(bool)
            if not legal.any(axis=1).all():
                raise ValueError("a row of legal_mask has no legal action")
            logits = np.where(legal, logits, -np.inf)
        logits = logits - logits.max(axis=1, keepdims=True)
        probs = np.exp(logits)
        return probs / probs.sum(axis=1, keepdims=True)

    def _logits(self, obs: Any, legal_mask: np.ndarray | None, batch: int) -> Any:
        import torch

        if self.masked_input:
            num_actions = int(self.module.action_space.n)
            mask = np.ones((batch, num_actions), dtype=np.float32) if legal_mask is None else np.asarray(
                legal_mask, dtype=np.float32
            ).reshape(batch, num_actions)
            inputs = {Columns.OBS: {"observations": obs, "action_mask": torch.from_numpy(mask)}}
        else:
            inputs = {Columns.OBS: obs}
        return self.module.forward_inference(inputs)[Columns.ACTION_DIST_INPUTS]

    def act(self, obs: np.ndarray, legal_mask: np.ndarray | None = None, *, rng: np.random.Generator) -> np.ndarray:
        """Sample one action per row from `action_probabilities` (`marl.play.sample_actions`: never an illegal action)."""
        return sample_actions(self.action_probabilities(obs, legal_mask), rng)


# --- tabular member -> RLModule -------------------------------------------------------------------


class TablePolicyRLModule(TorchRLModule):
    """A tabular policy as an RLlib RLModule: logits = log of the row whose observation the input equals.

    ``model_config``: ``observations`` [S, D] (one row per information state) and ``probabilities``
    [S, A]. An observation that matches no row raises (the table knows nothing about it).
    """

    def setup(self) -> None:
        """Hold the table as buffers (saved and loaded with the module's state)."""
        import torch

        config = self.model_config or {}
        observations = np.asarray(config["observations"], dtype=np.float32)
        probabilities = np.asarray(config["probabilities"], dtype=np.float64)
        with np.errstate(divide="ignore"):
            logits = np.maximum(np.log(probabilities), _FLOAT_MIN).astype(np.float32)
        self.register_buffer("table_observations", torch.from_numpy(observations))
        self.register_buffer("table_logits", torch.from_numpy(logits))

    def _rows(self, obs: Any) -> Any:
        import torch

        if isinstance(obs, Mapping):
            obs = obs["observations"]
        obs = torch.as_tensor(obs, dtype=torch.float32).reshape(len(obs), -1)
        distance = torch.cdist(obs, self.table_observations, p=1.0)
        best, index = distance.min(dim=1)
        if bool((best > 1e-6).any()):
            raise ValueError("an observation matches no information state of the exported table")
        return self.table_logits[index]

    def _forward(self, batch: dict, **kwargs: Any) -> dict:
        logits = self._rows(batch[Columns.OBS])
        obs = batch[Columns.OBS]
        if isinstance(obs, Mapping) and "action_mask" in obs:
            import torch

            mask = torch.as_tensor(obs["action_mask"], dtype=torch.float32)
            logits = torch.where(mask > 0, logits, torch.full_like(logits, _FLOAT_MIN))
        return {Columns.ACTION_DIST_INPUTS: logits}


def export_table_for_rllib(game_id: str, agent: AgentID, table: Mapping[str, Any], path: str) -> str:
    """Write a tabular member of `agent` in OpenSpiel game `game_id` as an RLModule checkpoint at `path`."""
    import games
    from games.extensive import enumerate_info_states

    if games.spec(game_id).exact_model != "openspiel":
        raise ConfigError(f"{game_id} is not an OpenSpiel game; only tabular members of those can be exported")
    env = games.make(game_id)
    player = int(env.unwrapped.player(agent))
    space, _ = masked_observation_space(env.observation_space(agent))
    states = enumerate_info_states(env.unwrapped.game)[player]
    missing = [key for key, _, _ in states if key not in table]
    if missing:
        raise ConfigError(f"the table has no row for {len(missing)} information states of {agent} (e.g. {missing[0]!r})")
    observations = np.stack([np.asarray(obs, dtype=np.float32) for _, obs, _ in states])
    probabilities = np.stack([np.asarray(table[key], dtype=np.float64) for key, _, _ in states])
    module = TablePolicyRLModule(
        observation_space=space,
        action_space=env.action_space(agent),
        inference_only=True,
        model_config={"observations": observations.tolist(), "probabilities": probabilities.tolist()},
    )
    module.save_to_path(path)
    return str(path)
