"""MADDPG against its DDPG baseline head to head in the two competitive MPE games (Lowe et al. 2017).

The MADDPG paper (Lowe et al. 2017, "Multi-Agent Actor-Critic for Mixed Cooperative-Competitive
Environments", Sec. 5; MADDPG is A13.263 in the reference text) trains every game once with
MADDPG and once with DDPG (independent learners: each critic sees only its own observation and
action) and then plays the good agents of one against the adversaries of the other: MADDPG
agents vs DDPG adversaries and the reverse, besides both self-play pairings. This script does
the same on mpe2's simple_adversary (physical deception) and simple_tag (predator-prey).

Training. ``train GAME ALGO`` trains one run from the preset configs/train/{ALGO}_simple_{GAME}.yaml
(DDPG = the same MADDPG trainer with ``centralized_critic: false``) through `marl.train.train`,
with the seed and ``num_env_steps`` overridden and one checkpoint, at the end. The run lives in
``DIR/{GAME}_{ALGO}_s{SEED}`` (the Trainer's usual files) plus ``head_to_head.json`` (CPU and
wall seconds, the command).

Evaluation. ``evaluate`` loads the four runs of one seed with `marl.train.load_policies` (the
greedy actors, explore=False, of each run's last checkpoint) and, per game, plays every pairing
(good-agent run, adversary run) in {MADDPG, DDPG}²: the good agents' actors from one run, the
adversaries' from the other. Every pairing plays the same E episodes of 25 steps (episode k is
reset with the same seed in every pairing), so the pairings differ only in who plays. Sides:
simple_adversary's good agents are ``agent_0``, ``agent_1``, its adversary ``adversary_0``;
simple_tag's good agent (the prey) is ``agent_0``, the adversaries (predators) ``adversary_0..2``.
Metrics are read from the underlying mpe2 world (``env.unwrapped.world``) after each of the 25
steps, i.e. in the state each step's reward is computed from:

- simple_adversary. The paper reports the good agents' and the adversary's success rates
  without a distance that we could check, so "success" here is a *touch*: the good side
  succeeds at a step when the good agent closest to the goal landmark is within
  agent size + landmark size (0.15 + 0.08 = 0.23, read from the world) of it; the adversary
  succeeds when it is within the same distance of the goal. ``good_success`` /
  ``adversary_success`` are the fractions of all episode steps with a success (the primary
  numbers); ``*_final`` the fractions of episodes whose last step is one; ``delta_success`` =
  good − adversary. Mean distances to the goal and per-side returns too.
  (mpe2's unused sparse reward would use 2 × landmark size = 0.16 instead.)
- simple_tag. ``touches``: predator-prey collisions per episode as the scenario's reward counts
  them (`Scenario.is_collision`: distance < sum of the sizes), summed over steps and over
  (predator, prey) pairs; per-side returns.

A return "per side" is the mean per-agent episode return over that side's agents (each side's
agents share one reward in both games, so it is also every member's return).

    bench/ctde_head_to_head.py train adversary maddpg --seed 0 --steps 1000000 --out /tmp/h2h
    bench/ctde_head_to_head.py train adversary ddpg   --seed 0 --steps 1000000 --out /tmp/h2h
    bench/ctde_head_to_head.py train tag maddpg       --seed 0 --steps 1000000 --out /tmp/h2h
    bench/ctde_head_to_head.py train tag ddpg         --seed 0 --steps 1000000 --out /tmp/h2h
    bench/ctde_head_to_head.py evaluate --runs /tmp/h2h --episodes 1000 --seed 0

    bench/ctde_head_to_head.py combine

`evaluate` writes bench/results/ctde_head_to_head_s{SEED}.json and prints that seed's tables in
markdown. `combine` reads every per-seed file and writes bench/results/ctde_head_to_head.json
(each seed's tables, and per pairing the mean and standard deviation over the seeds) and
ctde_head_to_head.png (each pairing's mean over the seeds as a bar, every seed as a dot).

Algorithm effects. The paper's ordering is a statement about one side's algorithm with the
other side's fixed, so for each side and each seed ``effects`` gives the change in that side's
success when it switches from DDPG to MADDPG, averaged over the two opposing algorithms:
simple_adversary, good side Δ good_success, adversary side Δ adversary_success; simple_tag,
predators Δ touches and prey −Δ touches (fewer touches is the prey's success). Positive
numbers are the paper's ordering (MADDPG better on that side).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import RESULTS, write_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GAMES: dict[str, str] = {"adversary": "mpe/simple_adversary", "tag": "mpe/simple_tag"}
ALGOS: tuple[str, ...] = ("maddpg", "ddpg")
CENTRALIZED = {"maddpg": True, "ddpg": False}  # MADDPGConfig.centralized_critic of each algorithm
EPISODE_STEPS = 25
TRAIN_INFO = "head_to_head.json"
_EVAL_STREAM = 7  # SeedSequence([seed, stream]) gives the evaluation episodes' first reset seed


def preset(game: str, algo: str) -> Path:
    """configs/train/{algo}_simple_{game}.yaml."""
    return ROOT / "configs" / "train" / f"{algo}_simple_{game}.yaml"


def run_dir(root: Path, game: str, algo: str, seed: int) -> Path:
    """Where run (game, algo, seed) lives under `root`."""
    return root / f"{game}_{algo}_s{seed}"


def is_adversary(agent: str) -> bool:
    """mpe2 names adversaries ``adversary_<i>`` and good agents ``agent_<i>`` in both games."""
    return agent.startswith("adversary_")


# --- training ------------------------------------------------------------------------------------


def train_run(game: str, algo: str, seed: int, steps: int, out_root: Path, overwrite: bool) -> Path:
    """Train (game, algo) from its preset to `steps` env steps with `seed`; the run directory."""
    import yaml

    from marl.config import train_config_from_dict
    from marl.train import train

    data = yaml.safe_load(preset(game, algo).read_text(encoding="utf-8"))
    if data["train"].get("trainer_config", {}).get("centralized_critic", True) != CENTRALIZED[algo]:
        raise SystemExit(f"{preset(game, algo)}: centralized_critic does not match {algo}")
    # One checkpoint, at the end (train() always writes one there): its actors are what evaluate plays.
    data["train"].update({"seed": seed, "num_env_steps": steps, "checkpoint_every": 0})
    out = run_dir(out_root, game, algo, seed)
    if out.exists():
        if not overwrite:
            raise SystemExit(f"{out} exists; pass --overwrite to train it again from scratch")
        shutil.rmtree(out)
    config = train_config_from_dict(data)
    cpu0, wall0 = time.process_time(), time.perf_counter()
    summary = train(config, out, progress=False)
    info = {
        "game": GAMES[game], "algo": algo, "seed": seed, "preset": str(preset(game, algo).relative_to(ROOT)),
        "env_steps": summary["env_steps"], "cpu_seconds": time.process_time() - cpu0,
        "wall_seconds": time.perf_counter() - wall0,
        "command": " ".join(["bench/ctde_head_to_head.py", *sys.argv[1:]]),
    }
    (out / TRAIN_INFO).write_text(json.dumps(info, indent=2) + "\n")
    return out


# --- loading the runs ----------------------------------------------------------------------------


@dataclass
class LoadedRun:
    """One trained run's greedy policies and what its directory says about its training."""

    game: str
    algo: str
    directory: Path
    policies: dict[str, Any]
    train_info: dict[str, Any]


def load_run(root: Path, game: str, algo: str, seed: int) -> LoadedRun:
    """The greedy policies of run (game, algo, seed), checked to be that game and that algorithm."""
    import yaml

    from marl.checkpoint import read_meta
    from marl.train import CHECKPOINT_FILE, SUMMARY_FILE, load_policies

    directory = run_dir(root, game, algo, seed)
    trained = load_policies(directory)
    # The checkpoint's own config, not the preset: the run must be what its name says.
    config = yaml.safe_load(read_meta(directory / CHECKPOINT_FILE)["config_yaml"])["train"]
    centralized = (config.get("trainer_config") or {}).get("centralized_critic", True)
    if trained.game_id != GAMES[game] or config.get("trainer") != "maddpg" or centralized != CENTRALIZED[algo]:
        raise SystemExit(f"{directory}: holds {trained.game_id} trained by {config.get('trainer')} with "
                         f"centralized_critic={centralized}, not {GAMES[game]} by {algo}")
    summary = json.loads((directory / SUMMARY_FILE).read_text())
    extra = json.loads((directory / TRAIN_INFO).read_text()) if (directory / TRAIN_INFO).exists() else {}
    evaluation = summary.get("eval", {})
    sides: dict[str, list[float]] = {"good": [], "adversary": []}
    for agent in trained.policies:
        value = evaluation.get(f"eval/{agent}/mean_return")
        if value is not None:
            sides["adversary" if is_adversary(agent) else "good"].append(float(value))
    info = {
        "directory": str(directory), "env_steps": trained.env_steps, "wall_seconds": summary.get("wall_time"),
        "cpu_seconds": extra.get("cpu_seconds"), "train_command": extra.get("command"),
        "final_eval_mean_return": evaluation.get("eval/mean_return"),
        "final_eval_good_return": float(np.mean(sides["good"])) if sides["good"] else None,
        "final_eval_adversary_return": float(np.mean(sides["adversary"])) if sides["adversary"] else None,
        "final_eval_env_steps": summary.get("eval_env_steps"),
    }
    return LoadedRun(game, algo, directory, dict(trained.policies), info)


def pairing_table(good: LoadedRun, adversary: LoadedRun) -> dict[str, Any]:
    """Good agents' policies from run `good`, adversaries' from run `adversary`, checked to come from them."""
    if good.game != adversary.game or set(good.policies) != set(adversary.policies):
        raise ValueError(f"cannot pair runs of {good.game} and {adversary.game}")
    table = {a: (adversary if is_adversary(a) else good).policies[a] for a in good.policies}
    for agent, policy in table.items():
        source, other = (adversary, good) if is_adversary(agent) else (good, adversary)
        assert policy is source.policies[agent], f"{agent} should play the {source.algo} run's policy"
        if other is not source:
            assert policy is not other.policies[agent], f"{agent} plays the {other.algo} run's policy"
    return table


def _weights(policy: Any) -> list[torch.Tensor] | None:
    """The actor's weight tensors (MADDPGPolicy's FrozenMLP layers), None for another kind of policy."""
    layers = getattr(getattr(policy, "net", None), "layers", None)
    return None if layers is None else [t for layer in layers if layer is not None for t in layer]


def check_swap(runs: Mapping[str, LoadedRun]) -> None:
    """The MADDPG and DDPG runs' actors differ for every agent, so the mixed pairings really mix them."""
    for agent in runs["maddpg"].policies:
        a, b = _weights(runs["maddpg"].policies[agent]), _weights(runs["ddpg"].policies[agent])
        assert a is not None and b is not None, f"{agent}: not MADDPG actor snapshots"
        assert any(not torch.equal(x, y) for x, y in zip(a, b)), f"{agent}: the MADDPG and DDPG actors are identical"


# --- playing -------------------------------------------------------------------------------------


def _distance(a: Any, b: Any) -> float:
    return float(np.sqrt(np.sum(np.square(a.state.p_pos - b.state.p_pos))))


def play(game: str, table: Mapping[str, Any], episodes: int, first_seed: int) -> dict[str, float]:
    """Play `episodes` greedy episodes of `game` with `table`; the head-to-head metrics (module docstring)."""
    import games

    env = games.make(GAMES[game], max_cycles=EPISODE_STEPS)
    world, scenario = env.unwrapped.world, env.unwrapped.scenario
    for entity in world.agents:
        if bool(entity.adversary) != is_adversary(entity.name):
            raise ValueError(f"{entity.name}: its adversary flag does not match its name")
    goods = [e for e in world.agents if not e.adversary]
    advs = [e for e in world.agents if e.adversary]
    rng = np.random.default_rng(first_seed)  # unused by greedy policies; the Policy API takes one
    returns = {"good": [], "adversary": []}
    per_step: dict[str, list[float]] = {}
    per_episode: dict[str, list[float]] = {}
    try:
        for episode in range(episodes):
            observations, _ = env.reset(seed=first_seed + episode)
            totals = dict.fromkeys(env.possible_agents, 0.0)
            touches = 0
            steps = 0
            while env.agents:
                actions = {}
                for agent in env.agents:
                    action = table[agent].act(np.asarray(observations[agent])[None], None, rng=rng)[0]
                    actions[agent] = action.item() if np.ndim(action) == 0 else action
                observations, rewards, _, _, _ = env.step(actions)
                steps += 1
                for agent, reward in rewards.items():
                    totals[agent] += float(reward)
                if game == "adversary":
                    goal = advs[0].goal_a
                    good_dist = min(_distance(g, goal) for g in goods)
                    adv_dist = min(_distance(a, goal) for a in advs)
                    good_hit = any(_distance(g, goal) < g.size + goal.size for g in goods)
                    adv_hit = any(_distance(a, goal) < a.size + goal.size for a in advs)
                    for key, value in (("good_success", good_hit), ("adversary_success", adv_hit),
                                       ("good_distance", good_dist), ("adversary_distance", adv_dist)):
                        per_step.setdefault(key, []).append(float(value))
                else:
                    touches += sum(bool(scenario.is_collision(a, g)) for a in advs for g in goods)
            if steps != EPISODE_STEPS:
                raise RuntimeError(f"episode {episode} lasted {steps} steps, not {EPISODE_STEPS}")
            if game == "adversary":
                per_episode.setdefault("good_success_final", []).append(per_step["good_success"][-1])
                per_episode.setdefault("adversary_success_final", []).append(per_step["adversary_success"][-1])
            else:
                per_episode.setdefault("touches", []).append(float(touches))
            returns["good"].append(float(np.mean([totals[g.name] for g in goods])))
            returns["adversary"].append(float(np.mean([totals[a.name] for a in advs])))
    finally:
        env.close()
    out: dict[str, float] = {}
    for key, values in {**per_step, **per_episode}.items():
        out[key] = float(np.mean(values))
        if key in per_episode:
            out[f"{key}_stderr"] = float(np.std(values, ddof=1) / np.sqrt(len(values))) if len(values) > 1 else 0.0
    if game == "adversary":
        out["delta_success"] = out["good_success"] - out["adversary_success"]
    for side, values in returns.items():
        out[f"{side}_return"] = float(np.mean(values))
        out[f"{side}_return_stderr"] = float(np.std(values, ddof=1) / np.sqrt(len(values))) if len(values) > 1 else 0.0
    out["episodes"] = episodes
    return out


def evaluate(root: Path, episodes: int, seed: int) -> tuple[Path, str]:
    """Every pairing of both games from the runs of `seed` under `root`; the results file and markdown."""
    first_seed = int(np.random.SeedSequence([seed, _EVAL_STREAM]).generate_state(1)[0]) % (2**31 - episodes)
    results: dict[str, Any] = {
        "protocol": "Lowe et al. 2017 (MADDPG, A13.263) Sec. 5: good agents of one run vs adversaries of the other",
        "episode_steps": EPISODE_STEPS, "episodes": episodes, "first_reset_seed": first_seed,
        "success_definition": "a touch: distance to the goal landmark < agent size + landmark size; good_success / "
                              "adversary_success are fractions of all episode steps, *_final of last steps",
        "touches_definition": "predator-prey pairs with distance < sum of sizes (Scenario.is_collision), "
                              "summed over the 25 steps, mean per episode",
        "training": {}, "tables": {},
    }
    for game in GAMES:
        runs = {algo: load_run(root, game, algo, seed) for algo in ALGOS}
        check_swap(runs)
        results["training"][game] = {algo: run.train_info for algo, run in runs.items()}
        rows = []
        for good_algo in ALGOS:
            for adversary_algo in ALGOS:
                table = pairing_table(runs[good_algo], runs[adversary_algo])
                metrics = play(game, table, episodes, first_seed)
                rows.append({"good": good_algo, "adversary": adversary_algo, **metrics})
                print(f"{GAMES[game]}: {good_algo} agents vs {adversary_algo} adversaries done", file=sys.stderr)
        results["tables"][game] = rows
    results["seed"] = seed
    results["effects"] = effects(results["tables"])
    command = " ".join(["bench/ctde_head_to_head.py", *sys.argv[1:]])
    return write_results(f"ctde_head_to_head_s{seed}", command, [seed], results), markdown(results)


# Per game: (side, metric, sign). A side's success when it switches from DDPG to MADDPG is sign × Δ metric.
EFFECTS: dict[str, tuple[tuple[str, str, int], ...]] = {
    "adversary": (("good", "good_success", 1), ("adversary", "adversary_success", 1)),
    "tag": (("adversary", "touches", 1), ("good", "touches", -1)),
}


def effects(tables: Mapping[str, list[Mapping[str, Any]]]) -> dict[str, dict[str, float]]:
    """Per game and side: sign × (metric with that side MADDPG − with it DDPG), averaged over the other side's algorithm."""
    out: dict[str, dict[str, float]] = {}
    for game, specs in EFFECTS.items():
        rows = {(r["good"], r["adversary"]): r for r in tables[game]}
        out[game] = {}
        for side, metric, sign in specs:
            deltas = []
            for other in ALGOS:
                pair = {algo: (algo, other) if side == "good" else (other, algo) for algo in ALGOS}
                deltas.append(rows[pair["maddpg"]][metric] - rows[pair["ddpg"]][metric])
            out[game][side] = sign * float(np.mean(deltas))
    return out


def combine() -> tuple[Path, str]:
    """bench/results/ctde_head_to_head.json and .png from every per-seed file; the markdown summary."""
    documents = [json.loads(p.read_text()) for p in sorted(RESULTS.glob("ctde_head_to_head_s*.json"))]
    if not documents:
        raise SystemExit(f"no {RESULTS}/ctde_head_to_head_s*.json: run evaluate first")
    per_seed = {int(d["results"]["seed"]): {**d["results"], "command": d["command"], "date": d["date"]} for d in documents}
    seeds = sorted(per_seed)
    summary: dict[str, list[dict[str, Any]]] = {}
    for game in GAMES:
        rows = []
        for good_algo in ALGOS:
            for adversary_algo in ALGOS:
                picked = [next(r for r in per_seed[s]["tables"][game] if r["good"] == good_algo and r["adversary"] == adversary_algo)
                          for s in seeds]
                row: dict[str, Any] = {"good": good_algo, "adversary": adversary_algo}
                for key in picked[0]:
                    if key.endswith("_stderr") or key in ("episodes", "good", "adversary"):
                        continue
                    values = [float(p[key]) for p in picked]
                    row[key] = {"mean": float(np.mean(values)), "std": float(np.std(values, ddof=1)) if len(values) > 1 else 0.0,
                                "per_seed": values}
                rows.append(row)
        summary[game] = rows
    per_seed_effects = {s: effects(per_seed[s]["tables"]) for s in seeds}  # from the tables, not the stored copy
    effect_summary = {game: {side: {"per_seed": [per_seed_effects[s][game][side] for s in seeds]}
                             for side, _, _ in EFFECTS[game]} for game in GAMES}
    for game in effect_summary.values():
        for item in game.values():
            item["mean"] = float(np.mean(item["per_seed"]))
            item["positive_seeds"] = int(sum(v > 0 for v in item["per_seed"]))
    results = {"seeds": seeds, "summary": summary, "effects": effect_summary, "per_seed": per_seed}
    path = write_results("ctde_head_to_head", "bench/ctde_head_to_head.py combine", seeds, results)
    plot(summary, seeds, RESULTS / "ctde_head_to_head.png")
    return path, combined_markdown(summary, effect_summary, seeds)


def plot(summary: Mapping[str, list[Mapping[str, Any]]], seeds: list[int], path: Path) -> None:
    """Bars: each pairing's mean over the seeds; dots: every seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [("adversary", "good_success", "simple_adversary: good agents' success (share of steps)"),
              ("adversary", "adversary_success", "simple_adversary: adversary's success (share of steps)"),
              ("tag", "touches", "simple_tag: touches per episode")]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for ax, (game, metric, title) in zip(axes, panels):
        rows = summary[game]
        labels = [f"{r['good']} agents\nvs {r['adversary']} adv." for r in rows]
        xs = np.arange(len(rows))
        ax.bar(xs, [r[metric]["mean"] for r in rows], color="#9bb7d4")
        for x, r in zip(xs, rows):
            ax.plot([x] * len(r[metric]["per_seed"]), r[metric]["per_seed"], "k.", ms=6)
        ax.set_xticks(xs, labels, fontsize=8)
        ax.set_title(title, fontsize=9)
    fig.suptitle(f"MADDPG vs DDPG head to head, seeds {seeds} (bars: mean, dots: seeds)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def combined_markdown(summary: Mapping[str, list[Mapping[str, Any]]], effect_summary: Mapping[str, Any], seeds: list[int]) -> str:
    """Mean ± std over the seeds per pairing, and the algorithm effects per seed."""
    metrics = {"adversary": [("good_success", 100, "good success %"), ("adversary_success", 100, "adversary success %")],
               "tag": [("touches", 1, "touches / episode")]}
    lines = [f"seeds {seeds}", ""]
    for game, rows in summary.items():
        lines.append(f"### {GAMES[game]}")
        lines.append("| good agents | adversaries | " + " | ".join(name for _, _, name in metrics[game]) + " |")
        lines.append("|---|---|" + "---:|" * len(metrics[game]))
        for r in rows:
            cells = [f"{r[m]['mean'] * k:.3g} ± {r[m]['std'] * k:.2g}" for m, k, _ in metrics[game]]
            lines.append(f"| {r['good']} | {r['adversary']} | " + " | ".join(cells) + " |")
        lines.append("")
    lines.append("| game | side | MADDPG − DDPG per seed | seeds > 0 |")
    lines.append("|---|---|---|---:|")
    for game, sides in effect_summary.items():
        for side, item in sides.items():
            values = ", ".join(f"{v:+.3g}" for v in item["per_seed"])
            lines.append(f"| {game} | {side} | {values} | {item['positive_seeds']} of {len(item['per_seed'])} |")
    return "\n".join(lines)


def markdown(results: Mapping[str, Any]) -> str:
    """The result tables (and the runs' training) in markdown."""
    lines: list[str] = []
    columns = {
        "adversary": [("good_success", "good succ %", 100), ("adversary_success", "adv succ %", 100),
                      ("delta_success", "Δ succ %", 100), ("good_success_final", "good succ final %", 100),
                      ("adversary_success_final", "adv succ final %", 100), ("good_distance", "good dist", 1),
                      ("adversary_distance", "adv dist", 1), ("good_return", "good return", 1),
                      ("adversary_return", "adv return", 1)],
        "tag": [("touches", "touches / episode", 1), ("good_return", "prey return", 1),
                ("adversary_return", "predator return", 1)],
    }
    for game, rows in results["tables"].items():
        cols = columns[game]
        lines.append(f"### {GAMES[game]} ({results['episodes']} episodes of {results['episode_steps']} steps)")
        lines.append("")
        lines.append("| good agents | adversaries | " + " | ".join(c[1] for c in cols) + " |")
        lines.append("|---|---|" + "---:|" * len(cols))
        for row in rows:
            cells = [f"{row[key] * scale:.1f}" if scale == 100 else f"{row[key]:.3g}" for key, _, scale in cols]
            lines.append(f"| {row['good']} | {row['adversary']} | " + " | ".join(cells) + " |")
        lines.append("")
    lines.append("| run | env steps | wall s | CPU s | final eval: good return | adversary return |")
    lines.append("|---|---:|---:|---:|---:|---:|")
    for game, table in results["training"].items():
        for algo, info in table.items():
            def fmt(x: Any, spec: str) -> str:
                return "–" if x is None else format(x, spec)
            lines.append(f"| {game} {algo} | {info['env_steps']} | {fmt(info['wall_seconds'], '.0f')} | "
                         f"{fmt(info['cpu_seconds'], '.0f')} | {fmt(info['final_eval_good_return'], '.3g')} | "
                         f"{fmt(info['final_eval_adversary_return'], '.3g')} |")
    return "\n".join(lines)


def main() -> None:
    """Command line: `train GAME ALGO`, `evaluate` or `combine`."""
    torch.set_num_threads(1)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train one run from its preset")
    t.add_argument("game", choices=sorted(GAMES))
    t.add_argument("algo", choices=ALGOS)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--steps", type=int, default=2_000_000)
    t.add_argument("--out", type=Path, default=Path("/tmp/ctde_head_to_head"))
    t.add_argument("--overwrite", action="store_true", help="delete an existing run directory first")
    e = sub.add_parser("evaluate", help="play every pairing of the four runs of one seed")
    e.add_argument("--runs", type=Path, default=Path("/tmp/ctde_head_to_head"))
    e.add_argument("--episodes", type=int, default=1000)
    e.add_argument("--seed", type=int, default=0, help="training seed of the runs to load; also seeds the episodes")
    sub.add_parser("combine", help="every seed's evaluation in one file, with means over the seeds")
    args = parser.parse_args()
    if args.command == "train":
        print(train_run(args.game, args.algo, args.seed, args.steps, args.out, args.overwrite))
    elif args.command == "combine":
        path, table = combine()
        print(table)
        print(f"\n{path}")
    else:
        if args.episodes < 1:
            parser.error("--episodes must be at least 1")
        path, table = evaluate(args.runs, args.episodes, args.seed)
        print(table)
        print(f"\n{path}")


if __name__ == "__main__":
    main()
