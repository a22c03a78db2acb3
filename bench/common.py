"""Shared helpers of the benchmarks: machine description, the results file format, figures."""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import platform
import statistics
import sys
from pathlib import Path
from typing import Any, Iterator

RESULTS = Path(__file__).resolve().parent / "results"


def machine() -> dict[str, Any]:
    """What made the numbers: CPU, cores, Python and library versions."""
    info: dict[str, Any] = {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
    }
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    for module in ("numpy", "pyspiel", "pettingzoo", "mpe2", "torch", "scipy"):
        try:
            mod = __import__(module)
            info[module] = getattr(mod, "__version__", "installed")
        except ImportError:
            pass
    return info


def write_results(name: str, command: str, seeds: list[int], results: dict[str, Any]) -> Path:
    """Write `bench/results/NAME.json` in the format docs/design.md fixes, atomically."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    document = {
        "benchmark": name,
        "command": command,
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "machine": machine(),
        "seeds": seeds,
        "results": results,
    }
    path = RESULTS / f"{name}.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(document, indent=2) + "\n")
    os.replace(tmp, path)
    return path


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend (figures written to files, no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, ax: Any, path: Path, xlabel: str, ylabel: str, title: str) -> None:
    """Label `ax`, add its legend and write `fig` to `path` (PNG, 100 dpi)."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def spread(runs: list[dict[str, Any]], values: list[float]) -> dict[str, Any]:
    """Median and full range of one figure over `runs`, with every seed's value (`values` in `runs` order)."""
    return {"median": statistics.median(values), "min": min(values), "max": max(values),
            "per_seed": {str(run["seed"]): value for run, value in zip(runs, values)}}


def summarise_curves(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per evaluation point that every run's ``curve`` has: median, min, max and each seed's ``eval_mean_return``."""
    points = sorted(set.intersection(*({p["env_steps"] for p in run["curve"]} for run in runs)))
    table = []
    for step in points:
        values = [next(p["eval_mean_return"] for p in run["curve"] if p["env_steps"] == step) for run in runs]
        table.append({"env_steps": step, **spread(runs, values)})
    return table


def separated(summary: dict[str, list[dict[str, Any]]], first: str, second: str) -> list[dict[str, Any]]:
    """Evaluation points where one method's worst seed is above the other's best (the ranges do not overlap)."""
    others = {p["env_steps"]: p for p in summary[second]}
    out = []
    for point in summary[first]:
        other = others.get(point["env_steps"])
        if other is None:
            continue
        if point["min"] > other["max"]:
            out.append({"env_steps": point["env_steps"], "leader": first, "gap": point["min"] - other["max"]})
        elif other["min"] > point["max"]:
            out.append({"env_steps": point["env_steps"], "leader": second, "gap": other["min"] - point["max"]})
    return out


def plot_median_bands(ax: Any, summary: dict[str, list[dict[str, Any]]], colors: dict[str, str]) -> None:
    """Per method of `summary` (`summarise_curves` rows), its median curve and its min-max band over seeds."""
    for method, color in colors.items():
        points = summary[method]
        x = [p["env_steps"] for p in points]
        ax.plot(x, [p["median"] for p in points], color=color, marker="o", label=f"{method} (median)")
        ax.fill_between(x, [p["min"] for p in points], [p["max"] for p in points], color=color, alpha=0.2,
                        label=f"{method} (min-max over seeds)")


def marl_greedy_returns(policy: Any, make_env: Any, episodes: int, seed: int, agent: str = "agent_0") -> list[float]:
    """Returns of `episodes` fresh episodes of a one-agent marl game played by `policy` (greedy), seeded from `seed`."""
    from marl.collector import VectorCollector

    evaluation = VectorCollector(make_env, episodes, seed=seed)
    evaluation.collect_episodes({agent: policy}, episodes)
    returns = [float(r) for r in evaluation.episode_stats().returns[agent]]
    evaluation.close()
    return returns


def sb3_greedy_returns(model: Any, env: Any, episodes: int, seed: int) -> list[float]:
    """Returns of `episodes` episodes of gymnasium `env` played by an sb3 `model`'s deterministic policy.

    Episode i is reset with seed ``seed + i``; Discrete actions are passed as ints, Box actions as arrays.
    """
    import gymnasium

    discrete = isinstance(env.action_space, gymnasium.spaces.Discrete)
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(int(action) if discrete else action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns


@contextlib.contextmanager
def simulated_ray_cluster(nodes: int) -> Iterator[Any]:
    """A `RayExecutor` joined to a `ray.cluster_utils.Cluster` of `nodes` one-CPU nodes on this machine.

    Each node has its own raylet and object store; the executor, Ray and the cluster are shut down
    on leaving the block.
    """
    import ray
    from ray.cluster_utils import Cluster

    from marl.executors.ray import RayExecutor

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    for _ in range(nodes - 1):
        cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    try:
        executor = RayExecutor(address=cluster.address)
        try:
            yield executor
        finally:
            executor.close()
            ray.shutdown()
    finally:
        cluster.shutdown()
