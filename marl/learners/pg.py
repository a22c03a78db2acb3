"""Policy-gradient learners: REINFORCE with a learned baseline (A13.166, A13.170) and A2C (A13.174).

Both are `marl.core.Learner`s on the actor-critic kit `marl.learners.actor_critic`, as PPO is:
the same `ActorCritic` networks (Discrete actions with masks, Box actions as a diagonal Gaussian
with a state-independent log-std), numpy policy snapshots, value normalisation, Adam with
gradient-norm clipping and state dicts. log π(a|s) and V(s) are computed at update time with the
network that collected the data (it has not changed since).

REINFORCE (A13.166) with baseline (A13.170), per update:

1. Learn once at least ``num_episodes`` (N) episodes are complete (a transition that
   terminates or truncates completes its episode); every complete episode stored is used.
2. Reward-to-go R_t = Σ_{t̂ ≥ t} γ^{t̂−t} r_t̂ within each episode. A truncated episode (a time
   limit, not the end of the MDP) adds γ^{T−t} V(s_T) for the state it was cut at, when there
   is a learned baseline to give it (``bootstrap_truncated``).
3. ∇J = (1/N) Σ_episodes Σ_t γ^t ∇ log π(a_t|s_t) (R_t − b(s_t)) with b(s) = V_φ(s) (or 0
   without a baseline); ``discount_weighting=False`` drops the γ^t factor, the common variant.
   The critic regresses V_φ(s_t) on R_t (mean squared error).
4. One gradient step on −J + value_coef · L_V − entropy_coef · entropy.

REINFORCE is on-policy, and "the collected episodes must be discarded after each update": the
stored episodes still in progress when it learns were begun by the old policy, so they are
dropped, and so are their later transitions as they arrive (``charts/dropped_transitions``).
With one environment copy nothing is ever in progress at an update; with several, expect to
lose up to one partial episode per other copy per update.

A2C (A13.174), per update: once the rollout holds ``rollout_steps`` transitions (M envs × N
steps), the N-step return Q_est(s_t, a_t) = Σ_{k=t}^{N−1} γ^{k−t} r_k + γ^{N−t} V(s_N) of every
row — the GAE recursion with λ = 1 (``gae_lambda``; λ < 1 gives GAE instead), cut at episode
ends (termination bootstraps from nothing, truncation from V(next_obs)) — then
L_critic = mean (Q_est − V_φ(s))², ∇J = mean ∇ log π(a|s) (Q_est − V_φ(s)) with the advantage
held constant, and one synchronous gradient step on −J + value_coef · L_critic −
entropy_coef · entropy. The rollout is then cleared.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from marl.buffers import EPISODE_ID, index_transitions, stream_ids
from marl.core import Transitions
from marl.errors import CheckpointError, ConfigError
from marl.learners.actor_critic import (
    ActorCriticLearner,
    ActorCriticNetworkConfig,
    explained_variance,
    normalize_advantages,
)

__all__ = ["A2C", "A2CConfig", "Reinforce", "ReinforceConfig", "reward_to_go"]


# --- REINFORCE -------------------------------------------------------------------------------


@dataclass
class ReinforceConfig(ActorCriticNetworkConfig):
    """Hyperparameters of REINFORCE with a learned baseline (A13.166, A13.170); the kit's fields: `ActorCriticConfig`.

    The critic is the baseline: ``value_coef`` weighs its squared error, ``normalize_advantages``
    standardises R − b(s) over the update's batch, ``shared_network`` gives actor and baseline
    one trunk.
    """

    section = "reinforce"

    num_episodes: int = field(default=8, metadata={"min": 1})  # N: learn once this many episodes are complete
    learning_rate: float = field(default=1e-3, metadata={"min": 0.0, "exclusive_min": True})
    baseline: bool = True  # subtract a learned V_φ(s) (A13.170); False: plain REINFORCE
    discount_weighting: bool = True  # the γ^t factor of A13.166 step 3 (False: the common undiscounted weighting)
    bootstrap_truncated: bool = True  # a truncated episode's return adds γ^{T−t} V(s_T) (needs the baseline)

    def __post_init__(self) -> None:
        """The kit's checks, and that normalised values have a critic to normalise."""
        super().__post_init__()
        if self.normalize_values and not self.baseline:
            raise ConfigError("reinforce.normalize_values: needs reinforce.baseline (there is no critic to normalise)")


def reward_to_go(rewards: np.ndarray, gamma: float, bootstrap: float = 0.0) -> np.ndarray:
    """R_t = Σ_{t̂ ≥ t} γ^{t̂−t} r_t̂ + γ^{T−t} · bootstrap for one episode's rewards r_0..r_{T−1} (A13.166 step 2)."""
    rewards = np.asarray(rewards, dtype=np.float64).reshape(-1)
    out = np.empty_like(rewards)
    running = float(bootstrap)
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def _segments(transitions: Transitions) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """Split rows into episodes: (rows in stream-then-time order, each episode's rows as positions in that order, complete?).

    An episode is a run of one stream's rows with one episode id, ended by a terminated or
    truncated row; a run without such a row is still in progress (or was abandoned).
    """
    n = len(transitions)
    streams = stream_ids(transitions)
    episode_ids = transitions.info.get(EPISODE_ID)
    episodes = np.zeros(n, dtype=np.int64) if episode_ids is None else np.asarray(episode_ids, dtype=np.int64)
    done = np.asarray(transitions.terminated, dtype=bool) | np.asarray(transitions.truncated, dtype=bool)
    order = np.argsort(streams, kind="stable")  # keeps each stream's rows in time order
    s, e, d = streams[order], episodes[order], done[order]
    starts = np.ones(n, dtype=bool)
    starts[1:] = (s[1:] != s[:-1]) | (e[1:] != e[:-1]) | d[:-1]
    bounds = np.append(np.flatnonzero(starts), n)
    pieces = [np.arange(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
    complete = np.array([bool(d[p[-1]]) for p in pieces], dtype=bool)
    return order, pieces, complete


class Reinforce(ActorCriticLearner):
    """REINFORCE (A13.166) with a learned state-value baseline (A13.170); see the module docstring."""

    algorithm = "reinforce"
    config_class = ReinforceConfig

    def __init__(
        self, config: ReinforceConfig, observation_space: spaces.Space, action_space: spaces.Space, seed: int
    ) -> None:
        """A REINFORCE learner for one agent with the given spaces; `seed` fixes the initial weights."""
        super().__init__(config, observation_space, action_space, seed)
        self._complete = 0  # complete episodes stored (= stored terminated-or-truncated rows)
        # stream -> the episode id still in progress at the last update, whose rows are dropped
        # on arrival (-1 where rows carry no episode id: drop until the stream's next episode end).
        self._stale: dict[int, int] = {}
        self._dropped = 0

    def observe(self, transitions: Transitions) -> None:
        """Store a batch, dropping rows of episodes the previous policy began (they would be off-policy)."""
        if len(transitions) and self._stale:
            transitions = self._drop_stale(transitions)
        super().observe(transitions)
        self._complete += int(np.count_nonzero(np.asarray(transitions.terminated) | np.asarray(transitions.truncated)))

    def _drop_stale(self, transitions: Transitions) -> Transitions:
        streams = stream_ids(transitions)
        episode_ids = transitions.info.get(EPISODE_ID)
        done = np.asarray(transitions.terminated, dtype=bool) | np.asarray(transitions.truncated, dtype=bool)
        keep = np.ones(len(transitions), dtype=bool)
        for i in np.flatnonzero(np.isin(streams, np.fromiter(self._stale, dtype=np.int64))):
            stream = int(streams[i])
            stale = self._stale.get(stream)
            if stale is None:
                continue
            if episode_ids is not None and stale >= 0 and int(episode_ids[i]) != stale:
                del self._stale[stream]  # the stale episode is over; this row begins a fresh one
                continue
            keep[i] = False
            if done[i]:
                del self._stale[stream]
        if keep.all():
            return transitions
        self._dropped += int(np.count_nonzero(~keep))
        return index_transitions(transitions, keep)

    def _ready(self) -> bool:
        """Step 1: learn once ``num_episodes`` episodes are complete."""
        return self._complete >= self.config.num_episodes

    def _learn(self) -> dict[str, float]:
        """One iteration of A13.166 (with the baseline of A13.170) on the complete episodes stored."""
        config = self.config
        data = self._stored()
        order, pieces, complete = _segments(data)
        episode_ids = data.info.get(EPISODE_ID)
        streams = stream_ids(data)
        # 1. The N episodes played: the complete ones. An incomplete run that is its stream's last is still being
        # played, begun by this (soon old) policy: its later rows are dropped as they arrive. An
        # incomplete run followed by another was abandoned by the collector and is simply dropped.
        for piece, is_complete in zip(pieces, complete):
            if is_complete:
                continue
            last = int(piece[-1])
            row = order[last]
            if last == len(order) - 1 or streams[order[last + 1]] != streams[row]:
                self._stale[int(streams[row])] = -1 if episode_ids is None else int(episode_ids[row])
        learned = [piece for piece, is_complete in zip(pieces, complete) if is_complete]
        if not learned:  # only reachable through hand-made data whose episode ends were all stale
            self._data, self._complete = [], 0
            return {}
        rows = order[np.concatenate(learned)]
        num_episodes = len(learned)

        # 2. Reward-to-go R_t per episode (A13.166 step 2), bootstrapped at a truncation when there is a baseline.
        use_baseline = config.baseline
        bootstrap = config.bootstrap_truncated and use_baseline
        returns, positions, totals = [], [], []
        next_values = self.values(data.next_obs[order[[p[-1] for p in learned]]]) if bootstrap else None
        for k, piece in enumerate(learned):
            last = order[piece[-1]]
            cut = data.truncated[last] and not data.terminated[last]
            tail = float(next_values[k]) if bootstrap and cut else 0.0
            episode_rewards = data.rewards[order[piece]]
            returns.append(reward_to_go(episode_rewards, config.gamma, tail))
            positions.append(np.arange(len(piece)))
            totals.append(float(np.sum(episode_rewards)))
        returns_np = np.concatenate(returns)
        weights_np = config.gamma ** np.concatenate(positions) if config.discount_weighting else np.ones(len(rows))

        # 3. The estimator (1/N) Σ γ^t ∇ log π (R_t − b(s_t)), with b(s) = V_φ(s) held constant (A13.170);
        #    the critic regresses V_φ(s_t) on R_t.
        obs = self.encode(data.obs[rows])
        log_probs, entropy, values = self.network.evaluate(
            obs, self.action_tensor(data.actions[rows]),
            self.mask_tensor(None if data.legal_mask is None else data.legal_mask[rows]),
        )
        baseline_np = self.values(data.obs[rows]) if use_baseline else np.zeros(len(rows))
        advantages = torch.from_numpy(returns_np - baseline_np).float()
        if config.normalize_advantages:
            advantages = normalize_advantages(advantages)
        weights = torch.from_numpy(np.asarray(weights_np, dtype=np.float32))
        policy_loss = -(weights * log_probs * advantages).sum() / num_episodes
        if use_baseline:
            targets = torch.from_numpy(np.asarray(self.value_targets(returns_np))).float()
            value_loss = (values - targets).pow(2).mean()
        else:
            value_loss = torch.zeros(())
        # 4. One gradient step on −J + value_coef · L_V − entropy_coef · entropy.
        losses = self.loss_step(policy_loss, value_loss, entropy.mean())

        dropped = self._dropped + len(data) - len(rows)
        self.num_transitions += len(rows)
        self._data, self._complete, self._dropped = [], 0, 0
        return {
            **losses,
            "charts/explained_variance": explained_variance(baseline_np, returns_np) if use_baseline else float("nan"),
            "charts/episodes": float(num_episodes),
            "charts/episode_return": float(np.mean(totals)),
            "charts/dropped_transitions": float(dropped),
            **self._std_metrics(),
        }

    def state_dict(self) -> dict[str, Any]:
        """The shared learner state plus the stale episodes and the counters of complete episodes and drops."""
        state = super().state_dict()
        items = sorted(self._stale.items())
        state["stale_streams"] = np.asarray([k for k, _ in items], dtype=np.int64)
        state["stale_episodes"] = np.asarray([v for _, v in items], dtype=np.int64)
        state["complete_episodes"] = self._complete
        state["dropped"] = self._dropped
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from `state_dict()`."""
        super().load_state_dict(state)
        try:
            streams = np.asarray(state["stale_streams"], dtype=np.int64)
            episodes = np.asarray(state["stale_episodes"], dtype=np.int64)
            self._stale = {int(k): int(v) for k, v in zip(streams, episodes)}
            self._complete = int(state["complete_episodes"])
            self._dropped = int(state["dropped"])
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"reinforce learner state is malformed: {error}") from None


# --- A2C -------------------------------------------------------------------------------------


@dataclass
class A2CConfig(ActorCriticNetworkConfig):
    """Hyperparameters of A2C (A13.174); every field has a default (the kit's fields: `ActorCriticConfig`).

    ``normalize_advantages`` standardises Q_est − V over the rollout.
    """

    section = "a2c"

    rollout_steps: int = field(default=40, metadata={"min": 1})  # learn once the rollout holds this many (M envs × N steps)
    learning_rate: float = field(default=7e-4, metadata={"min": 0.0, "exclusive_min": True})
    gae_lambda: float = field(default=1.0, metadata={"min": 0.0, "max": 1.0})  # 1: the N-step returns of A13.174; < 1: GAE


class A2C(ActorCriticLearner):
    """Advantage actor-critic (A13.174), synchronous: one gradient step per rollout; see the module docstring.

    ``A2C(config, observation_space, action_space, seed)``: `seed` fixes the initial weights.
    """

    algorithm = "a2c"
    config_class = A2CConfig

    def _learn(self) -> dict[str, float]:
        """One iteration of A13.174 on the stored rollout, which `ActorCriticLearner._ready` found complete."""
        config = self.config
        # 1. The rollout `observe` stored: rollout_steps transitions from M copies × N steps.
        data = self._stored()
        # 2. Q_est − V(s) per row: N-step returns bootstrapped from V(s_N) (GAE for λ < 1).
        estimates = self.estimate(data, config.gae_lambda)
        log_probs, entropy, values = self.network.evaluate(
            self.encode(data.obs), self.action_tensor(data.actions), self.mask_tensor(data.legal_mask)
        )
        # 3. The critic's mean squared error against Q_est (no gradient through the target).
        targets = torch.from_numpy(np.asarray(self.value_targets(estimates.returns))).float()
        value_loss = (targets - values).pow(2).mean()
        # 5. The actor's advantage-weighted score, the advantage held constant.
        advantages = torch.from_numpy(estimates.advantages).float()
        if config.normalize_advantages:
            advantages = normalize_advantages(advantages)
        policy_loss = -(log_probs * advantages).mean()
        # 4 and 6. One synchronous step of the shared optimiser on both losses.
        losses = self.loss_step(policy_loss, value_loss, entropy.mean())

        self.num_transitions += len(data)
        self._data = []  # on-policy: the rollout is spent
        return {
            **losses,
            "charts/explained_variance": explained_variance(estimates.values, estimates.returns),
            "charts/rollout_size": float(len(data)),
            **self._std_metrics(),
        }
