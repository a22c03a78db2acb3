"""The training loop: collect -> observe -> update, with evaluation, metrics, checkpoints and exact resume.

`train(config)` runs a `marl.config.TrainConfig` from scratch; `resume(directory)` continues a
run that stopped or was killed (SIGKILL included) from its last checkpoint. Both return the
run's summary (also written to ``summary.json``).

The loop. ``num_envs`` copies of the game (`marl.envs.game_handle`) are stepped in lockstep by a
`marl.collector.VectorCollector` or a `marl.batched_collector.BatchedCollector` (config key
``collector``); every iteration (`collect_and_update`) collects ``steps_per_update`` lockstep steps
with the exploring policies, hands the transitions to the run's JointLearner
(`marl.independent.RunLearners`: independent learners, one shared learner for a parameter-sharing
group, and fixed opponents whose data is dropped, or a joint trainer of `marl.ctde.registry`) and
calls ``update()`` once; learners decide when there is enough data to learn (else it returns ``{}``).
Environment steps count every copy's steps (turn-based games: moves) up to ``num_env_steps``.

The run directory (``train.out``) holds:

- ``config.yaml``    the resolved config (written atomically at the start);
- ``metrics.jsonl``  one JSON object per row: ``env_steps``, ``wall_time`` (seconds, summed over
  resumed sessions), ``losses/<agent>/...`` and ``charts/<agent>/...`` (learner metrics averaged
  over the update calls since the previous row; a shared group reports as ``shared``),
  ``charts/<agent>/episode_return``, ``charts/episode_length``, ``charts/episodes``,
  ``charts/env_steps_per_second``, and after an evaluation ``eval/...`` (see `Trainer.evaluate`);
- ``tensorboard/``   the same scalars, when ``torch.utils.tensorboard`` imports (it needs the
  tensorboard package; without it this is skipped silently; `marl.metrics.MetricsLog`);
- ``checkpoint.pt``  the last checkpoint (`marl.checkpoint`: atomic, loaded with
  ``weights_only=True``): every learner's ``state_dict()`` (weights, optimiser, buffers and
  their RNGs, counters), the collector's ``state_dict()`` (its episodes in flight), torch's and
  numpy's global RNG states, the step counter, the schedule of evaluations / checkpoints / rows,
  the partial metrics window and the config;
- ``summary.json``   written at the end: status, steps, wall time, last evaluation;
- ``owner.json``     while a process runs the directory, its owner record (`marl.ownership`):
  a second process is refused, and a run killed without cleaning up is told apart from one
  that stopped (`marl.ownership.run_status`).

Checkpoints do not interrupt episodes. A checkpoint saves the collector with the learners
(`marl.collector.VectorCollector.state_dict`: pending transitions, RNG, counters, and the env
calls of each episode in flight, which a resume replays from the episode's reset seed), so the
run goes on with the same collector and a run resumed from any checkpoint, SIGKILL included,
continues bit for bit as the uninterrupted run did (learners, metrics rows). ``metrics.jsonl``
is cut back to the rows written before the checkpoint, so it holds each row once. A collector
that cannot save its episodes (the Ray collector) is closed at every checkpoint instead, and a
fresh one starts new episodes seeded from ``(seed, segment number)``; the abandoned episodes end
without a flag for the learners, which `marl.buffers` treats as a cut stream (episode ids of
segment k start at ``k << 32``), so resume stays exact there too. If a saved episode cannot be
replayed (an env that is not deterministic given its seed and actions), the resume says so in
one line on stderr and starts new episodes at the next segment; a batched collector, which cannot
replay one copy, restarts all its copies so (deterministic, but not bit for bit).

Divergence. A non-finite ``losses/*`` value from ``update()`` stops the run with a
`marl.errors.MarlError` naming the metric and the step; no checkpoint is written after it, so
``checkpoint.pt`` keeps the last good weights, and ``summary.json`` records status
``"diverged"``.

Evaluation uses the greedy policies (``policy(explore=False)``) in a separate collector whose
seed does not change during the run (`marl.metrics.evaluate_greedy`), so every evaluation plays
the same episodes and training data never depends on when evaluations happen. See `marl.config`
for ``eval_opponent``; with ``eval_exploitability`` (OpenSpiel games) an evaluation also holds the exact
``eval/nash_conv`` and ``eval/exploitability`` of the greedy profile (`games.extensive.exploitability`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from games.io import atomic_write_text, json_safe
from marl.buffers import EPISODE_ID
from marl.config import TrainConfig, dump_train_config, train_config_from_dict, train_config_to_dict
from marl.core import (AgentID, Collector, DescribesProtocol, DiscretePolicy, JointLearner, Policy, SavesEpisodes,
                       SelfCollecting, Transitions, UsesExecutor)
from marl.envs import flat_obs_space, game_handle, seed_int
from marl.errors import CheckpointError, ConfigError, MarlError
from marl.metrics import EVAL_STREAM, MetricsLog, MetricsWindow, evaluate_greedy, learner_key
from marl.ownership import Claim, claim
from marl.play import UniformRandomPolicy
from marl.schema import apply_overrides, load_yaml_text, parse_overrides

__all__ = ["RESUME_KEYS", "TrainedRun", "Trainer", "collect_and_update", "load_policies", "renumber_episodes", "resume",
           "train"]

CONFIG_FILE = "config.yaml"
METRICS_FILE = "metrics.jsonl"
CHECKPOINT_FILE = "checkpoint.pt"
SUMMARY_FILE = "summary.json"
TENSORBOARD_DIR = "tensorboard"
_CHECKPOINT_KIND = "marl-train"  # meta["kind"] of the checkpoints written here

# Keys `resume` may change: how long the run is and how it reports. Everything else fixes what
# the checkpoint holds (learners, spaces, seeds) and must stay as it was.
RESUME_KEYS = ("num_env_steps", "eval_every", "eval_episodes", "eval_exploitability", "checkpoint_every", "log_every")

# Episode ids of segment k start at k << 32: learners that cut streams at episode boundaries
# (SARSA, n-step returns, GAE) must never see an episode of a new segment continue an old one.
_SEGMENT_ID_BITS = 32

# Streams of SeedSequence([seed, stream, ...]) for the learners and the training collectors (the
# evaluation's is `marl.metrics.EVAL_STREAM`).
_LEARNER_STREAM, _COLLECTOR_STREAM = 1, 2


# --- one step of the loop --------------------------------------------------------------------------


def renumber_episodes(batch: Mapping[AgentID, Transitions], segment: int) -> dict[AgentID, Transitions]:
    """`batch` with its episode ids offset to ``segment << 32``: each collector numbers its episodes from 0 again."""
    offset = segment << _SEGMENT_ID_BITS
    if not offset:
        return dict(batch)
    out = {}
    for agent, transitions in batch.items():
        info = dict(transitions.info)
        if EPISODE_ID in info:
            info[EPISODE_ID] = np.asarray(info[EPISODE_ID], dtype=np.int64) + offset
        out[agent] = dataclasses.replace(transitions, info=info)
    return out


def collect_and_update(collector: Collector, learners: JointLearner, steps: int, segment: int) -> tuple[int, dict[str, float]]:
    """One collect -> observe -> update: `steps` lockstep steps with the exploring policies, then one update.

    The transitions reach `learners` with the episode ids of collector number `segment`
    (`renumber_episodes`). Returns the env steps taken (``collector.num_env_steps`` before and
    after) and the update's metrics.
    """
    before = collector.num_env_steps
    batch = collector.collect(learners.policies(explore=True), steps)
    done = collector.num_env_steps - before
    learners.observe(renumber_episodes(batch, segment))
    return done, learners.update()


# --- the trainer -----------------------------------------------------------------------------------


class Trainer:
    """One training run in one directory: build with `create` or `resume_from`, then `run`."""

    def __init__(self, config: TrainConfig, out: Path) -> None:
        """Build the game, the learners and the (empty) schedule for `config`, writing into `out`."""
        from games.errors import GameError

        self.config = config
        self.out = Path(out)
        try:
            self.game = game_handle(config.game, config.game_options)
        except GameError as error:
            raise ConfigError(f"train.game: {error}") from None
        self.game_id = self.game.game_id
        self.game_options: dict[str, Any] = self.game.game_options
        self.agents: list[AgentID] = list(self.game.agents)
        self.action_spaces = dict(self.game.action_spaces)

        mode = config.eval_opponent
        if mode == "auto":
            mode = "uniform" if self.game.kind == "zero-sum" and len(self.agents) > 1 else "learned"
        self.eval_mode = mode
        self.learner_names: dict[str, str] = {}
        if config.trainer is not None:
            from marl.ctde.registry import build_trainer

            self.learners = build_trainer(config.trainer, config.trainer_config, self.game,
                                          seed_int(config.seed, _LEARNER_STREAM), "train")
            if isinstance(self.learners, UsesExecutor) and config.executor.kind != "local":
                from marl.executors import make_executor

                self.learners.executor = make_executor(config.executor)
            self.learner_names["joint"] = config.trainer
        else:
            self._build_learners(config, dict(self.game.observation_spaces))
        self.exploitability_game = self._exploitability_game() if config.eval_exploitability else None
        self._init_schedule()

    def _build_learners(self, config: TrainConfig, observation_spaces: dict[AgentID, Any]) -> None:
        from marl.independent import IndependentLearners, RunLearners, SharedLearners
        from marl.learners.registry import build_learner

        for key, table in (("agents", config.agents), ("opponents", config.opponents)):
            for agent in table:
                if agent not in self.agents:
                    raise ConfigError(
                        f"train.{key}.{agent}: unknown agent {agent!r} (the game's agents: {', '.join(self.agents)})"
                    )
        trained = [a for a in self.agents if a not in config.opponents]
        if not trained:
            raise ConfigError("train.opponents: every agent is a fixed opponent; nothing would be trained")
        fixed = {a: UniformRandomPolicy(self.action_spaces[a]) for a in config.opponents}

        index = {a: i for i, a in enumerate(self.agents)}
        shared_group = [a for a in trained if a not in config.agents] if config.parameter_sharing else []
        shared = None
        if shared_group:
            first = shared_group[0]
            for agent in shared_group[1:]:
                for what, table in (("observation", observation_spaces), ("action", self.action_spaces)):
                    if table[agent] != table[first]:
                        raise ConfigError(
                            f"train.parameter_sharing: {agent} and {first} have different {what} spaces "
                            f"({table[agent]} vs {table[first]}); give one of them its own learner under train.agents"
                        )
            obs_space = observation_spaces[first]
            if config.append_agent_id:
                obs_space = flat_obs_space(obs_space, len(shared_group))
            name, overrides, path = config.agent_learner(first)
            learner = build_learner(
                name, overrides, obs_space, self.action_spaces[first], seed_int(config.seed, _LEARNER_STREAM, index[first]), path
            )
            shared = SharedLearners(shared_group, learner, append_agent_id=config.append_agent_id, name="shared")
            self.learner_names["shared"] = name
        own = [a for a in trained if a not in shared_group]
        independent = None
        if own:
            learners = {}
            for agent in own:
                name, overrides, path = config.agent_learner(agent)
                learners[agent] = build_learner(
                    name, overrides, observation_spaces[agent], self.action_spaces[agent],
                    seed_int(config.seed, _LEARNER_STREAM, index[agent]), path,
                )
                self.learner_names[agent] = name
            independent = IndependentLearners(learners)
        self.learners = RunLearners(shared, independent, fixed)

    def _exploitability_game(self) -> Any:
        """The OpenSpiel game each evaluation measures (``eval_exploitability``), checked now: its tree is walked once
        (cached for the evaluations; simultaneous moves are refused) and every greedy policy must give probabilities."""
        import games
        from games.errors import GameError
        from games.extensive import enumerate_info_states

        try:
            game = games.model(self.game_id, **self.game_options)
            enumerate_info_states(game)
        except GameError as error:
            raise ConfigError(f"train.eval_exploitability: {error}") from None
        for agent, policy in self.learners.policies(explore=False).items():
            if not isinstance(policy, DiscretePolicy):
                raise ConfigError(f"train.eval_exploitability: the policy of {agent} ({type(policy).__name__}) gives no "
                                  "action probabilities")
        return game

    def _init_schedule(self) -> None:
        config = self.config
        # The schedule and counters; `resume_from` overwrites them from a checkpoint.
        self.env_steps = 0
        self.segment = 0  # collectors started so far (one per checkpoint interval)
        self.next_eval = config.eval_every if config.eval_every > 0 else None
        self.next_checkpoint = config.checkpoint_every if config.checkpoint_every > 0 else None
        self.next_log = config.log_every
        self.wall_time_before = 0.0  # seconds spent in earlier sessions of this run
        self.last_eval: dict[str, float] = {}
        self.last_eval_step: int | None = None
        self.checkpoint_step: int | None = None
        self.metrics_bytes = 0  # length of metrics.jsonl at the last checkpoint
        self._window = MetricsWindow()
        self._collector: Any = None
        self._session_start = time.perf_counter()
        self.claim: Claim | None = None  # this process's claim on `out` (`marl.ownership`) while it runs it

    # --- construction ----------------------------------------------------------------------------

    def make_env(self) -> Any:
        """A fresh copy of the game."""
        return self.game.make_env()

    @classmethod
    def create(cls, config: TrainConfig, out: str | os.PathLike[str] | None = None) -> "Trainer":
        """A new run writing into `out` (default ``config.out``), which must not hold a run already."""
        directory = out if out is not None else config.out
        config = dataclasses.replace(config, out=None if directory is None else str(directory))
        # Building first checks the config against the game (agent ids, spaces) before any directory is touched.
        trainer = cls(config, Path(directory if directory is not None else "."))
        if directory is None:
            raise ConfigError("train.out: no output directory; set train.out or give --out DIR")
        directory = Path(directory)
        if directory.exists() and not directory.is_dir():
            raise ConfigError(f"train.out: {directory} exists and is not a directory")
        with claim(directory) as trainer.claim:  # before the checks: a run in progress is refused as such
            for name in (CHECKPOINT_FILE, METRICS_FILE, SUMMARY_FILE):
                if (directory / name).exists():
                    raise ConfigError(
                        f"train.out: {directory} already holds a training run; continue it with "
                        f"`marl train --resume {directory}` or choose another output directory"
                    )
            atomic_write_text(directory / CONFIG_FILE, dump_train_config(config))
        return trainer

    @classmethod
    def resume_from(cls, directory: str | os.PathLike[str], overrides: list[str] | None = None) -> "Trainer":
        """The run in `directory`, restored from its checkpoint (or restarted from its config if none was written)."""
        directory = Path(directory)
        if not (directory / CHECKPOINT_FILE).exists() and not (directory / CONFIG_FILE).exists():
            raise ConfigError(f"{directory}: not a training run directory (no {CHECKPOINT_FILE} or {CONFIG_FILE})")
        with claim(directory) as ownership:  # a run another live process is training is refused here
            trainer = cls._resume_claimed(directory, overrides)
        trainer.claim = ownership
        return trainer

    @classmethod
    def _resume_claimed(cls, directory: Path, overrides: list[str] | None) -> "Trainer":
        from marl.checkpoint import load_checkpoint

        checkpoint = directory / CHECKPOINT_FILE
        if checkpoint.exists():
            tensors, meta = load_checkpoint(checkpoint)
            text = meta.get("config_yaml")
            if meta.get("kind") != _CHECKPOINT_KIND or not isinstance(text, str):
                raise CheckpointError(f"{checkpoint}: not a checkpoint of `marl train` (no training config in it)")
            data = load_yaml_text(text, f"{checkpoint} (config)")
        elif (directory / CONFIG_FILE).exists():
            tensors, meta = None, None  # killed before its first checkpoint: start over from the config
            data = load_yaml_text((directory / CONFIG_FILE).read_text(encoding="utf-8"), str(directory / CONFIG_FILE))
        else:
            raise ConfigError(f"{directory}: not a training run directory (no {CHECKPOINT_FILE} or {CONFIG_FILE})")
        pairs = parse_overrides(overrides)
        for dotted, _ in pairs:
            key = dotted.split(".", 1)[1] if dotted.startswith("train.") else dotted
            if key not in RESUME_KEYS and key.split(".")[0] != "executor":
                raise ConfigError(
                    f"{dotted}: cannot change when resuming (the checkpoint fixes it); changeable: "
                    + ", ".join(f"train.{k}" for k in RESUME_KEYS) + ", train.executor.*"
                )
        config = train_config_from_dict(apply_overrides(data, pairs))
        config.out = str(directory)
        trainer = cls(config, directory)
        if tensors is not None:
            trainer._restore(tensors, meta or {})
        else:
            (directory / METRICS_FILE).unlink(missing_ok=True)
        atomic_write_text(directory / CONFIG_FILE, dump_train_config(config))
        return trainer

    def _restore(self, tensors: dict[str, Any], meta: dict[str, Any]) -> None:
        import torch

        try:
            self.learners.load_state_dict(tensors["learners"])
            rng = tensors["rng"]
            torch.set_rng_state(torch.as_tensor(rng["torch"], dtype=torch.uint8))
            np.random.set_state(("MT19937", np.asarray(rng["numpy_keys"], dtype=np.uint32), int(rng["numpy_pos"]),
                                 int(rng["numpy_has_gauss"]), float(rng["numpy_cached_gaussian"])))
            self._window = MetricsWindow.from_state(tensors["window"])
            self.env_steps = int(meta["env_steps"])
            self.segment = int(meta["segment"])
            self.wall_time_before = float(meta["wall_time"])
            self.metrics_bytes = int(meta["metrics_bytes"])
            self.last_eval = {k: (math.nan if v is None else float(v)) for k, v in dict(meta["last_eval"]).items()}
            self.last_eval_step = None if meta["last_eval_step"] is None else int(meta["last_eval_step"])
        except (KeyError, TypeError, ValueError) as error:
            raise CheckpointError(f"{self.out / CHECKPOINT_FILE}: not a training checkpoint ({error})") from None
        self.checkpoint_step = self.env_steps
        self._restore_collector(tensors.get("collector"))
        config = self.config
        # Every threshold is reset to the first multiple of its interval past the step it was
        # last acted on, and nothing was due between that step and the checkpoint: so the first
        # multiple past the checkpoint's step is exactly where the uninterrupted run stood.
        self.next_eval = self._after(self.env_steps, config.eval_every)
        self.next_checkpoint = self._after(self.env_steps, config.checkpoint_every)
        self.next_log = self._after(self.env_steps, config.log_every)
        metrics = self.out / METRICS_FILE
        # Rows written after the checkpoint will be written again by the resumed run: cut them.
        if metrics.exists() and metrics.stat().st_size > self.metrics_bytes:
            with open(metrics, "r+b") as file:
                file.truncate(self.metrics_bytes)

    def _restore_collector(self, state: Any) -> None:
        """Rebuild the saved collector (segment ``meta["segment"] - 1``); warn and start afresh if it cannot be replayed."""
        if state is None:
            return  # checkpointed at an episode boundary: a fresh collector starts the next segment
        from marl.collector import ReplayMismatch

        self.segment -= 1
        collector = self._new_collector()
        try:
            if not isinstance(collector, SavesEpisodes):
                raise ReplayMismatch(f"the {self.config.executor.kind} collector cannot load the saved episodes")
            collector.load_state_dict(state)
            note = getattr(collector, "restart_note", None)  # a batched game restarts its episodes in flight
        except ReplayMismatch as error:
            collector.close()
            self.segment += 1
            note, collector = str(error), None
        except BaseException:
            collector.close()
            raise
        if note is not None:
            print(f"warning: resuming {self.config.game} restarts the episodes that were in flight ({note})", file=sys.stderr)
        self._collector = collector

    @staticmethod
    def _after(step: int, every: int) -> int | None:
        return None if every <= 0 else (step // every + 1) * every

    # --- running ---------------------------------------------------------------------------------

    @property
    def wall_time(self) -> float:
        """Seconds this run has trained, over all its sessions."""
        return self.wall_time_before + (time.perf_counter() - self._session_start)

    def _new_collector(self) -> Any:
        from marl.batched_collector import training_collector
        from marl.collector import VectorCollector

        seed = seed_int(self.config.seed, _COLLECTOR_STREAM, self.segment)
        if self.config.batched_collector():  # all copies in one batched game (one VMAS world for vmas/*)
            return training_collector(self.game_id, self.config.num_envs, self.game_options, seed)
        if self.config.executor.kind == "ray":
            # Env copies in Ray actors (built from the handle's picklable factory), policies shipped to
            # them each call; same interface and data format.
            from marl.executors.ray_collector import RayVectorCollector

            return RayVectorCollector(self.game.make_env, self.config.num_envs, seed, self.config.executor)
        return VectorCollector(self.game.make_env, self.config.num_envs, seed)

    def run(self, *, progress: bool = True, on_eval: Callable[[int, dict[str, float]], None] | None = None,
            on_progress: Callable[["Trainer"], None] | None = None) -> dict[str, Any]:
        """Train to ``num_env_steps`` (progress bar on stderr when `progress` and stderr is a terminal); the summary.

        `on_eval(env_steps, result)` runs after each evaluation, `on_progress(trainer)` after each
        iteration (the CLI's progress lines; it must only read). The directory is claimed
        (`marl.ownership`) while the run lasts and released when it ends, however it ends.
        """
        if self.claim is None or not self.claim.held:
            self.claim = claim(self.out)
        try:
            return self._run(progress, on_eval, on_progress, self.claim)
        finally:
            self.claim.release()

    def _run(self, progress: bool, on_eval: Callable[[int, dict[str, float]], None] | None,
             on_progress: Callable[["Trainer"], None] | None, ownership: Claim) -> dict[str, Any]:
        from tqdm import tqdm

        config = self.config
        self.out.mkdir(parents=True, exist_ok=True)
        self._session_start = time.perf_counter()
        log = MetricsLog(self.out / METRICS_FILE, self.out / TENSORBOARD_DIR, self.env_steps)
        bar = tqdm(total=config.num_env_steps, initial=min(self.env_steps, config.num_env_steps), unit="step",
                   desc="train", file=sys.stderr, dynamic_ncols=True, leave=False, disable=None if progress else True)
        self._postfix(bar, None)
        try:
            while self.env_steps < config.num_env_steps:
                evaluated = self._iteration(bar)
                row_due = self.env_steps >= self.next_log
                if row_due or evaluated:
                    self._write_row(log, evaluated)
                    if row_due:
                        self.next_log = self._after(self.env_steps, config.log_every)
                    self._postfix(bar, self._window.last_sps)
                    if evaluated and on_eval is not None:
                        on_eval(self.env_steps, dict(self.last_eval))
                if self.next_checkpoint is not None and self.env_steps >= self.next_checkpoint:
                    self._checkpoint(log)
                    self.next_checkpoint = self._after(self.env_steps, config.checkpoint_every)
                ownership.beat()
                if on_progress is not None:
                    on_progress(self)
            final_eval = config.eval_episodes > 0 and self.last_eval_step != self.env_steps
            if final_eval:
                self.evaluate()
            if final_eval or self._window.has_data():
                self._write_row(log, final_eval)
                if final_eval and on_eval is not None:
                    on_eval(self.env_steps, dict(self.last_eval))
            if self.checkpoint_step != self.env_steps:
                self._checkpoint(log)
        except _Diverged as diverged:
            summary = self._summary("diverged", str(diverged))
            atomic_write_text(self.out / SUMMARY_FILE, json.dumps(json_safe(summary), indent=2) + "\n")
            raise MarlError(str(diverged)) from None
        finally:
            bar.close()
            log.close()
            if self._collector is not None:
                self._collector.close()
                self._collector = None
        summary = self._summary("finished", None)
        if isinstance(self.learners, DescribesProtocol):
            summary["protocol"] = self.learners.describe_protocol()
        atomic_write_text(self.out / SUMMARY_FILE, json.dumps(json_safe(summary), indent=2) + "\n")
        return summary

    def _iteration(self, bar: Any) -> bool:
        """One collect -> observe -> update (-> evaluate when due); True if it evaluated."""
        config = self.config
        if isinstance(self.learners, SelfCollecting):
            return self._self_collecting_iteration(bar)
        if self._collector is None:
            self._collector = self._new_collector()
        remaining = config.num_env_steps - self.env_steps
        steps = min(config.steps_per_update, -(-remaining // config.num_envs))
        done, update = collect_and_update(self._collector, self.learners, steps, self.segment)
        self.env_steps += done
        bar.update(min(done, max(0, config.num_env_steps - bar.n)))
        return self._after_update(update, self._collector.episode_stats(), done)

    def _after_update(self, update: Mapping[str, float], episodes: Any, done: int) -> bool:
        """Check and record one update's metrics and finished episodes; evaluate when due (True if it did)."""
        config = self.config
        metrics = {learner_key(k): float(v) for k, v in update.items()}
        for key, value in metrics.items():
            if key.startswith("losses/") and not math.isfinite(value):
                raise _Diverged(self._divergence_message(key, value))
        self._window.add_metrics(metrics)
        self._window.add_episodes(episodes, self.learners.trained_agents)
        self._window.steps += done
        if self.next_eval is not None and self.env_steps >= self.next_eval and config.eval_episodes > 0:
            self.evaluate()
            self.next_eval = self._after(self.env_steps, config.eval_every)
            return True
        return False

    def _self_collecting_iteration(self, bar: Any) -> bool:
        """One ``train_step`` of a trainer that plays its own episodes (DIAL, AlphaZero)."""
        config = self.config
        step = self.learners.train_step(config.num_env_steps - self.env_steps)
        done = int(step.env_steps)
        if done <= 0:
            raise MarlError(f"{config.trainer}: train_step took no env step (env step {self.env_steps})")
        self.env_steps += done
        bar.update(min(done, max(0, config.num_env_steps - bar.n)))
        return self._after_update(step.metrics, step, done)

    def _divergence_message(self, key: str, value: float) -> str:
        where = self.out / CHECKPOINT_FILE
        kept = (
            f"the last good checkpoint {where} (env step {self.checkpoint_step}) is kept"
            if self.checkpoint_step is not None
            else "no checkpoint had been written yet"
        )
        return f"training diverged at env step {self.env_steps}: {key} is {value}; stopped, {kept}"

    # --- evaluation ------------------------------------------------------------------------------

    def evaluate(self) -> dict[str, float]:
        """Greedy policies over ``eval_episodes`` episodes: ``eval/<agent>/mean_return`` (and ``win_rate``), means.

        ``learned``: all trained agents play together (fixed opponents as configured).
        ``uniform``: each trained agent plays against uniform-random others (`marl.metrics.evaluate_greedy`).
        A `SelfCollecting` trainer evaluates itself. With ``eval_exploitability``, ``eval/nash_conv`` and
        ``eval/exploitability`` are the exact values of the profile of every agent's greedy policy.
        """
        config = self.config
        if isinstance(self.learners, SelfCollecting):
            result = {k: float(v) for k, v in self.learners.evaluate(config.eval_episodes, seed_int(config.seed, EVAL_STREAM)).items()}
            if "eval/mean_return" not in result:
                raise MarlError(f"{config.trainer}: evaluate() returned no eval/mean_return")
        else:
            result = evaluate_greedy(self.game, self.learners.policies(explore=False), self.learners.trained_agents,
                                     self.eval_mode, config.eval_episodes, config.num_envs, config.seed)
        if self.exploitability_game is not None:
            from games.extensive import exploitability

            measured = exploitability(self.exploitability_game, self.learners.policies(explore=False))
            result["eval/nash_conv"] = float(measured.nash_conv)
            result["eval/exploitability"] = float(measured.exploitability)
        self.last_eval = result
        self.last_eval_step = self.env_steps
        return result

    # --- output ----------------------------------------------------------------------------------

    def _write_row(self, log: MetricsLog, evaluated: bool) -> None:
        row: dict[str, Any] = {"env_steps": self.env_steps, "wall_time": self.wall_time}
        row.update(self._window.flush(time.perf_counter()))
        if evaluated:
            row.update(self.last_eval)
        log.write(row, self.env_steps)

    def _postfix(self, bar: Any, sps: float | None) -> None:
        parts = []
        if sps is not None:
            parts.append(f"{sps:.0f} steps/s")
        if "eval/mean_return" in self.last_eval:
            parts.append(f"eval return {self.last_eval['eval/mean_return']:.4g}")
        if "eval/exploitability" in self.last_eval:
            parts.append(f"exploitability {self.last_eval['eval/exploitability']:.4g}")
        bar.set_postfix_str(", ".join(parts), refresh=False)

    def _checkpoint(self, log: MetricsLog) -> None:
        import torch

        from marl.checkpoint import save_checkpoint

        self.metrics_bytes = log.tell()
        # A collector that can save its episodes keeps running; any other is replaced after the checkpoint.
        saves = isinstance(self._collector, SavesEpisodes)
        keys, pos, has_gauss, cached = np.random.get_state()[1:]
        tensors = {
            "learners": self.learners.state_dict(),
            "rng": {
                "torch": torch.get_rng_state(),
                "numpy_keys": np.asarray(keys, dtype=np.uint32),
                "numpy_pos": int(pos),
                "numpy_has_gauss": int(has_gauss),
                "numpy_cached_gaussian": float(cached),
            },
            "window": self._window.state(),
            "collector": self._collector.state_dict() if saves else None,
        }
        meta = {
            "kind": _CHECKPOINT_KIND,
            "env_steps": self.env_steps,
            "segment": self.segment + 1,
            "wall_time": self.wall_time,
            "metrics_bytes": self.metrics_bytes,
            "last_eval": json_safe(self.last_eval),
            "last_eval_step": self.last_eval_step,
            "learners": dict(self.learner_names),
            "config_yaml": dump_train_config(self.config),
        }
        save_checkpoint(self.out / CHECKPOINT_FILE, tensors, meta)
        self.checkpoint_step = self.env_steps
        if not saves:  # an episode boundary (module docstring): the next steps use a fresh collector
            self.segment += 1
            if self._collector is not None:
                self._collector.close()
                self._collector = None

    def _summary(self, status: str, message: str | None) -> dict[str, Any]:
        wall = self.wall_time
        return {
            "status": status,
            "message": message,
            "game": self.config.game,
            "learners": dict(self.learner_names),
            "opponents": dict(self.config.opponents),
            "eval_opponent": self.eval_mode,
            "seed": self.config.seed,
            "env_steps": self.env_steps,
            "num_env_steps": self.config.num_env_steps,
            "wall_time": wall,
            "env_steps_per_second": self.env_steps / wall if wall > 0 else None,
            "eval": dict(self.last_eval),
            "eval_env_steps": self.last_eval_step,
            "checkpoint": str(self.out / CHECKPOINT_FILE) if self.checkpoint_step is not None else None,
            "checkpoint_env_steps": self.checkpoint_step,
            "out": str(self.out),
            "config": train_config_to_dict(self.config)["train"],
        }


class _Diverged(Exception):
    """Raised inside the loop on a non-finite loss, so `run` can record it before reporting a MarlError."""


# --- entry points ----------------------------------------------------------------------------------


def train(config: TrainConfig, out: str | os.PathLike[str] | None = None, *, progress: bool = True,
          on_eval: Callable[[int, dict[str, float]], None] | None = None) -> dict[str, Any]:
    """Run `config` from scratch in `out` (default ``config.out``); returns the summary."""
    return Trainer.create(config, out).run(progress=progress, on_eval=on_eval)


def resume(directory: str | os.PathLike[str], overrides: list[str] | None = None, *, progress: bool = True,
           on_eval: Callable[[int, dict[str, float]], None] | None = None) -> dict[str, Any]:
    """Continue the run in `directory` from its last checkpoint (``--set`` `overrides` of `RESUME_KEYS` allowed)."""
    return Trainer.resume_from(directory, overrides).run(progress=progress, on_eval=on_eval)


@dataclasses.dataclass(frozen=True)
class TrainedRun:
    """The greedy policies of a training run's last checkpoint, with the game they were trained on."""

    game_id: str
    game_options: dict[str, Any]
    policies: dict[AgentID, Policy]
    env_steps: int


def load_policies(path: str | os.PathLike[str], *, explore: bool = False) -> TrainedRun:
    """Greedy (or, with `explore`, exploring) policies from a run directory or its ``checkpoint.pt``, read-only."""
    from marl.checkpoint import load_checkpoint

    path = Path(path)
    checkpoint = path / CHECKPOINT_FILE if path.is_dir() else path
    if not checkpoint.exists():
        raise CheckpointError(f"{path}: no training checkpoint ({checkpoint} does not exist)")
    tensors, meta = load_checkpoint(checkpoint)
    text = meta.get("config_yaml")
    if meta.get("kind") != _CHECKPOINT_KIND or not isinstance(text, str):
        raise CheckpointError(f"{checkpoint}: not a checkpoint of `marl train` (no training config in it)")
    config = train_config_from_dict(load_yaml_text(text, f"{checkpoint} (config)"))
    trainer = Trainer(config, checkpoint.parent)  # builds learners only; writes nothing
    try:
        trainer.learners.load_state_dict(tensors["learners"])
        env_steps = int(meta["env_steps"])
    except (KeyError, TypeError, ValueError) as error:
        raise CheckpointError(f"{checkpoint}: not a training checkpoint ({error})") from None
    return TrainedRun(trainer.game_id, dict(trainer.game_options), trainer.learners.policies(explore=explore), env_steps)
