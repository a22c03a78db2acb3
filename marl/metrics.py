"""What a training run measures and records: the metrics window, the rows log, the greedy evaluation.

`MetricsWindow` gathers learner metrics, finished episodes and env steps between two rows of
``metrics.jsonl``; a checkpoint keeps it (`MetricsWindow.state`) so that the row after a resume
averages the same updates as the uninterrupted run's. `MetricsLog` appends each row to
``metrics.jsonl`` (one write per row) and writes its scalars to TensorBoard when
``torch.utils.tensorboard`` imports (it needs the tensorboard package; without it TensorBoard is
skipped silently). `evaluate_greedy` plays the greedy policies in a collector seeded from
``(seed, EVAL_STREAM)``, so every evaluation of a run plays the same episodes.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from games.io import json_safe
from marl.core import AgentID, GameHandle, Policy
from marl.envs import seed_int
from marl.play import UniformRandomPolicy

__all__ = ["EVAL_STREAM", "MetricsLog", "MetricsWindow", "evaluate_greedy", "learner_key", "tensorboard_writer"]

# The stream of SeedSequence([seed, stream]) the evaluation episodes are seeded from (`marl.train`
# draws the learners' seeds from stream 1 and the training collectors' from stream 2).
EVAL_STREAM = 3


def learner_key(key: str) -> str:
    """``"agent_0/losses/td_error"`` -> ``"losses/agent_0/td_error"`` (TensorBoard groups by the first part)."""
    owner, _, rest = key.partition("/")
    category, _, name = rest.partition("/")
    if category in ("losses", "charts") and name:
        return f"{category}/{owner}/{name}"
    return f"charts/{owner}/{rest or owner}"


class MetricsWindow:
    """Metrics gathered since the last row of metrics.jsonl: learner metric sums, episode stats, steps."""

    def __init__(self) -> None:
        """An empty window whose clock starts now."""
        self.last_sps: float | None = None
        self.reset()

    def reset(self) -> None:
        """Start an empty window now."""
        self.sums: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self.returns: dict[str, list[float]] = {}
        self.lengths: list[float] = []
        self.steps = 0
        self.started = time.perf_counter()

    def has_data(self) -> bool:
        """Whether anything arrived since the last row."""
        return bool(self.steps or self.sums or self.lengths)

    def add_metrics(self, metrics: Mapping[str, float]) -> None:
        """Add one update's metrics."""
        for key, value in metrics.items():
            self.sums[key] = self.sums.get(key, 0.0) + value
            self.counts[key] = self.counts.get(key, 0) + 1

    def add_episodes(self, stats: Any, agents: Sequence[AgentID]) -> None:
        """Add the training episodes that finished (`stats` has per-agent ``returns`` and ``lengths``)."""
        for agent in agents:
            self.returns.setdefault(agent, []).extend(float(r) for r in stats.returns.get(agent, []))
        self.lengths.extend(float(n) for n in stats.lengths)

    def flush(self, now: float) -> dict[str, float]:
        """The window's means as a row's entries; starts a new window."""
        row = {key: self.sums[key] / self.counts[key] for key in sorted(self.sums)}
        if self.lengths:
            row["charts/episodes"] = float(len(self.lengths))
            row["charts/episode_length"] = float(np.mean(self.lengths))
            for agent, values in self.returns.items():
                if values:
                    row[f"charts/{agent}/episode_return"] = float(np.mean(values))
        elapsed = now - self.started
        if self.steps and elapsed > 0:
            self.last_sps = self.steps / elapsed
            row["charts/env_steps_per_second"] = self.last_sps
        self.reset()
        return row

    def state(self) -> dict[str, Any]:
        """What a checkpoint keeps, so the row after a resume averages the same updates."""
        return {"sums": dict(self.sums), "counts": dict(self.counts), "returns": {a: list(v) for a, v in self.returns.items()},
                "lengths": list(self.lengths), "steps": self.steps}

    @classmethod
    def from_state(cls, state: Mapping[str, Any]) -> "MetricsWindow":
        """A window restored from `state()` (its clock starts now)."""
        window = cls()
        window.sums = {str(k): float(v) for k, v in dict(state["sums"]).items()}
        window.counts = {str(k): int(v) for k, v in dict(state["counts"]).items()}
        window.returns = {str(a): [float(x) for x in v] for a, v in dict(state["returns"]).items()}
        window.lengths = [float(x) for x in state["lengths"]]
        window.steps = int(state["steps"])
        return window


def tensorboard_writer(directory: Path, first_step: int) -> Any:
    """A TensorBoard ``SummaryWriter`` into `directory`, or None without the tensorboard package.

    ``purge_step`` drops the events a killed session logged at or after `first_step` (the step of
    the checkpoint a resumed run starts from).
    """
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # the tensorboard package is optional
        return None
    return SummaryWriter(str(directory), purge_step=first_step or None)


class MetricsLog:
    """The rows of a run: appended to a JSON-lines file and, when TensorBoard is available, as its scalars."""

    def __init__(self, path: Path, tensorboard_dir: Path, first_step: int) -> None:
        """Append to `path`; TensorBoard events go to `tensorboard_dir` from `first_step` on."""
        self.file = open(path, "ab")
        try:
            self.writer = tensorboard_writer(tensorboard_dir, first_step)
        except BaseException:
            self.file.close()
            raise

    def write(self, row: Mapping[str, Any], step: int) -> None:
        """Append `row` as one line (a kill leaves at most a partial last line) and log its finite numbers at `step`."""
        self.file.write((json.dumps(json_safe(dict(row))) + "\n").encode("utf-8"))
        self.file.flush()
        if self.writer is not None:
            for key, value in row.items():
                if key not in ("env_steps", "wall_time") and isinstance(value, (int, float)) and math.isfinite(value):
                    self.writer.add_scalar(key, value, step)

    def tell(self) -> int:
        """The length in bytes of the rows written so far (flushed)."""
        self.file.flush()
        return self.file.tell()

    def close(self) -> None:
        """Close the file and the TensorBoard writer."""
        self.file.close()
        if self.writer is not None:
            self.writer.close()


def evaluate_greedy(game: GameHandle, greedy: Mapping[AgentID, Policy], trained: Sequence[AgentID], mode: str,
                    episodes: int, num_envs: int, seed: int) -> dict[str, float]:
    """Greedy policies over `episodes` episodes: ``eval/<agent>/mean_return`` (and ``win_rate``), and the means.

    `mode` ``learned``: the `trained` agents play together (the other agents with their `greedy`
    entries). ``uniform``: each trained agent plays against uniform-random others. In two-player
    zero-sum games ``eval/<agent>/win_rate`` is the fraction of episodes the agent's return beat
    its opponent's. The collector has at most `num_envs` copies and is seeded from
    ``(seed, EVAL_STREAM)``.
    """
    from marl.collector import VectorCollector

    uniform = {a: UniformRandomPolicy(game.action_spaces[a]) for a in game.agents}
    if mode == "learned":
        passes = [(list(trained), dict(greedy))]
    else:
        passes = [([agent], {**uniform, agent: greedy[agent]}) for agent in trained]
    win_rate = game.kind == "zero-sum" and len(game.agents) == 2
    result: dict[str, float] = {}
    lengths: list[float] = []
    means: list[float] = []
    copies = max(1, min(num_envs, episodes))
    for scored, table in passes:
        collector = VectorCollector(game.make_env, copies, seed_int(seed, EVAL_STREAM))
        try:
            collector.collect_episodes(table, episodes)
            stats = collector.episode_stats()
        finally:
            collector.close()
        lengths.extend(stats.lengths)
        for agent in scored:
            returns = np.asarray(stats.returns[agent], dtype=np.float64)
            result[f"eval/{agent}/mean_return"] = float(returns.mean())
            means.append(float(returns.mean()))
            if win_rate:
                (other,) = [a for a in game.agents if a != agent]
                theirs = np.asarray(stats.returns[other], dtype=np.float64)
                result[f"eval/{agent}/win_rate"] = float(np.mean(returns > theirs))
    result["eval/mean_return"] = float(np.mean(means))
    result["eval/mean_length"] = float(np.mean(lengths))
    return result
