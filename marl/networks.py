"""Small network parts the learners share: MLPs, action masking, a masked categorical, observation flattening.

Masking convention (PettingZoo's): a mask is 1/True on legal actions. `masked_logits` sends
illegal logits to the most negative finite value of the logits' dtype rather than -inf, so
softmax stays finite and gradients stay NaN-free; `MaskedCategorical` additionally zeroes
illegal terms in the entropy so that 0 * log 0 never appears.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

import numpy as np
import torch
from torch import nn

from marl.errors import ConfigError, MarlError


def mlp(
    sizes: Sequence[int],
    activation: Callable[[], nn.Module] = nn.Tanh,
    *,
    output_activation: Callable[[], nn.Module] | None = None,
    orthogonal: bool = True,
    hidden_gain: float = math.sqrt(2.0),
    output_gain: float = 1.0,
) -> nn.Sequential:
    """A fully connected network through `sizes` ([in, hidden..., out]); orthogonal init with zero biases by default.

    Orthogonal weights with gain sqrt(2) on hidden layers and a small `output_gain` on the last
    layer (0.01 for policy logits, 1 for values) is the initialisation PPO implementations rely on.
    """
    sizes = [int(s) for s in sizes]
    if len(sizes) < 2 or any(s <= 0 for s in sizes):
        raise ConfigError(f"mlp sizes must be at least [in, out], all positive; got {list(sizes)}")
    layers: list[nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        linear = nn.Linear(fan_in, fan_out)
        last = i == len(sizes) - 2
        if orthogonal:
            nn.init.orthogonal_(linear.weight, gain=output_gain if last else hidden_gain)
            nn.init.zeros_(linear.bias)
        layers.append(linear)
        if not last:
            layers.append(activation())
        elif output_activation is not None:
            layers.append(output_activation())
    return nn.Sequential(*layers)


def masked_logits(logits: torch.Tensor, mask: torch.Tensor | np.ndarray | None) -> torch.Tensor:
    """`logits` with illegal entries (mask 0/False) replaced by the dtype's most negative finite value."""
    if mask is None:
        return logits
    mask_t = torch.as_tensor(mask, device=logits.device).to(torch.bool)
    if mask_t.shape != logits.shape:
        raise ConfigError(f"mask shape {tuple(mask_t.shape)} does not match logits shape {tuple(logits.shape)}")
    if not bool(mask_t.any(dim=-1).all()):
        raise ConfigError("a row of the action mask has no legal action")
    return torch.where(mask_t, logits, torch.full_like(logits, torch.finfo(logits.dtype).min))


class MaskedCategorical:
    """A categorical distribution over logits `[B, A]` restricted to legal actions."""

    def __init__(self, logits: torch.Tensor, mask: torch.Tensor | np.ndarray | None = None) -> None:
        """Build from raw logits and an optional legality mask of the same shape."""
        self.mask = None if mask is None else torch.as_tensor(mask, device=logits.device).to(torch.bool)
        self.logits = masked_logits(logits, self.mask)
        self.log_probs = torch.log_softmax(self.logits, dim=-1)
        self.probs = self.log_probs.exp()

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        """Log-probabilities `[B]` of integer `actions` `[B]`."""
        return self.log_probs.gather(-1, actions.long().unsqueeze(-1)).squeeze(-1)

    def entropy(self) -> torch.Tensor:
        """Entropy `[B]` over legal actions only."""
        terms = self.probs * self.log_probs
        if self.mask is not None:
            terms = torch.where(self.mask, terms, torch.zeros_like(terms))
        return -terms.sum(dim=-1)

    def sample(self, generator: torch.Generator | None = None) -> torch.Tensor:
        """Integer actions `[B]` drawn with `generator` (never an illegal action)."""
        return torch.multinomial(self.probs, 1, generator=generator).squeeze(-1)

    def mode(self) -> torch.Tensor:
        """The most likely legal action of each row `[B]`."""
        return self.logits.argmax(dim=-1)


def flatten_obs(obs: Any) -> np.ndarray:
    """A batch of observations `[B, ...]` as a float32 matrix `[B, D]`."""
    array = np.asarray(obs)
    if array.ndim == 0:
        raise ConfigError("flatten_obs expects a batch [B, ...], got a scalar")
    return array.reshape(array.shape[0], -1).astype(np.float32, copy=False)


def one_hot(indices: np.ndarray, num_classes: int) -> np.ndarray:
    """float32 one-hot rows `[B, num_classes]` of integer `indices` `[B]`."""
    indices = np.asarray(indices, dtype=np.int64).reshape(-1)
    if indices.size and (indices.min() < 0 or indices.max() >= num_classes):
        raise ConfigError(f"one_hot index out of range [0, {num_classes}): {indices.min()}..{indices.max()}")
    out = np.zeros((indices.size, num_classes), dtype=np.float32)
    out[np.arange(indices.size), indices] = 1.0
    return out


def obs_size(space: Any) -> int:
    """Length of a flattened observation from `space` (Discrete -> n, for one-hot; Dict with action_mask -> its observation)."""
    from gymnasium import spaces

    if isinstance(space, spaces.Dict) and "observation" in space.spaces:
        return obs_size(space.spaces["observation"])
    if isinstance(space, spaces.Discrete):
        return int(space.n)
    if isinstance(space, spaces.MultiBinary | spaces.Box | spaces.MultiDiscrete):
        return int(np.prod(space.shape))
    raise ConfigError(f"cannot size a flat observation for space {space}")


def encode_obs(obs: np.ndarray, space: Any) -> np.ndarray:
    """Network input `[B, D]` for observations from `space`: one-hot for Discrete, flattened float32 otherwise."""
    from gymnasium import spaces

    if isinstance(space, spaces.Dict) and "observation" in space.spaces:
        space = space.spaces["observation"]
    if isinstance(space, spaces.Discrete):
        return one_hot(np.asarray(obs).reshape(-1) - int(space.start), int(space.n))
    return flatten_obs(obs)


def stack_states(states: list[Any], rows: int, size: int, who: str) -> np.ndarray:
    """The recurrent states a collector handed a policy for `rows` observations, as float32 `[rows, size]` (None: zeros).

    None is an episode's first move (`marl.core.RecurrentPolicy`); `who` names the policy in the
    MarlError raised when the count or a state's size does not fit.
    """
    if len(states) != rows:
        raise MarlError(f"{who}: {len(states)} recurrent states for {rows} observations")
    out = np.zeros((rows, size), dtype=np.float32)
    for i, state in enumerate(states):
        if state is not None:
            state = np.asarray(state, dtype=np.float32)
            if state.shape != (size,):
                raise MarlError(f"{who}: recurrent states have shape {state.shape}, the network {(size,)}")
            out[i] = state
    return out
