"""CTDE trainers on MPE: learning curves of MADDPG, MAPPO and QMIX on simple_spread and of MADDPG
against the paper's DDPG baseline on simple_speaker_listener, beside the uniform-random anchor.

Each run is a preset from configs/train/ trained through `marl.train` (the code `marl train`
runs), in chunks: after every chunk the run is resumed with a larger ``num_env_steps`` (resume
is exact), until it reaches ``--steps`` or has used ``--cpu-budget`` seconds of CPU time. Every
chunk ends in a checkpoint, which is an episode boundary (the collector restarts, `marl.train`),
so ``--chunk`` is part of a run's recipe: the same seed with another chunk size is another run
(each results file records the command, chunk size included). The curve is the greedy
evaluation (``eval/mean_return``, the mean per-agent return over 20 episodes) the Trainer logs
every ``eval_every`` steps. Those are the same 20 episodes at every
evaluation (the Trainer's fixed evaluation seed), so one seed's curve can sit a point above or below
its policies' true mean; ``--final-episodes`` evaluates the last policy on that many fresh episodes
(``final_policy``), the figure the targets are judged by (a star at the curve's end in the
figure). ``--checkpoint-episodes`` evaluates every chunk's checkpoint the same way
(``checkpoint_evals``, hollow circles in the figure; the same held-out episodes each time, those
``final_policy`` plays): a less noisy curve for "within 2M env steps" than the 20 episodes, though
its best point, a maximum over 20 checkpoints, is still biased upwards a little. It only reads the
checkpoints, so the run's trajectory is unchanged. The anchor, uniform-random play, is measured in
the same run with the Trainer's own evaluation collector; each panel draws the median of its runs'
anchors.

    bench/ctde_mpe.py run maddpg_spread --seed 0 --steps 2000000 --cpu-budget 600
    bench/ctde_mpe.py run qmix_spread --set trainer_config.gamma=0.95 --tag g095   # a variant
    bench/ctde_mpe.py run maddpg_spread --seed 1 --steps 2000000 --continue   # go on from the run's last chunk
    bench/ctde_mpe.py combine        # bench/results/ctde_mpe.json and ctde_mpe.png from the runs

`--continue` resumes the run directory a stopped run left under ``--out`` (its checkpoint) instead
of starting over; the CPU budget and the recorded CPU / wall seconds count both parts, and the
results file lists every command that made it.

`run` writes bench/results/ctde_mpe_<run>_s<seed>.json; `combine` gathers every such file.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import RESULTS, write_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# run name -> (preset, game, target per-agent return within 2M env steps)
RUNS: dict[str, tuple[str, str, float]] = {
    "maddpg_spread": ("maddpg_simple_spread.yaml", "mpe/simple_spread", -12.0),
    "mappo_spread": ("mappo_simple_spread.yaml", "mpe/simple_spread", -11.0),
    "qmix_spread": ("qmix_simple_spread.yaml", "mpe/simple_spread", -11.0),
    "maddpg_speaker_listener": ("maddpg_speaker_listener.yaml", "mpe/simple_speaker_listener", -13.0),
    "ddpg_speaker_listener": ("ddpg_speaker_listener.yaml", "mpe/simple_speaker_listener", -13.0),
}
RANDOM_ANCHOR_EPISODES = 100
# Labels of the simple_spread runs made with today's presets (a tag whose --set overrides equal the
# preset's settings: maddpg_spread-shared-h128 is maddpg_shared_simple_spread.yaml, qmix_spread-h256
# qmix_simple_spread.yaml); the figure draws them apart from the variants (docs/benchmarks.md lists both).
CURRENT_SPREAD_LABELS = ("maddpg_spread", "maddpg_spread-shared-h128", "qmix_spread-h256")


def random_anchor(config) -> float:
    """Mean per-agent return of uniform-random play over the Trainer's evaluation episodes."""
    from marl.collector import VectorCollector
    from marl.envs import seed_int
    from marl.metrics import EVAL_STREAM
    from marl.play import UniformRandomPolicy
    from marl.train import Trainer

    trainer = Trainer(config, Path("/tmp/ctde_mpe_anchor"))
    table = {a: UniformRandomPolicy(trainer.action_spaces[a]) for a in trainer.agents}
    collector = VectorCollector(trainer.make_env, 10, seed_int(config.seed, EVAL_STREAM))
    try:
        collector.collect_episodes(table, RANDOM_ANCHOR_EPISODES)
        stats = collector.episode_stats()
    finally:
        collector.close()
    return float(np.mean([np.mean(stats.returns[a]) for a in trainer.agents]))


def apply_sets(train: dict, assignments: list[str]) -> None:
    """`--set KEY=VALUE` overrides of the preset's `train:` section (dotted keys, YAML values)."""
    import yaml

    for assignment in assignments:
        key, sep, text = assignment.partition("=")
        if not sep:
            raise SystemExit(f"--set {assignment!r}: expected KEY=VALUE")
        *parents, leaf = key.split(".")
        node = train
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = yaml.safe_load(text)


def run(name: str, seed: int, steps: int, cpu_budget: float, chunk: int, out_root: Path,
        sets: list[str] | None = None, tag: str | None = None, final_episodes: int = 0,
        continue_run: bool = False, checkpoint_episodes: int = 0) -> Path:
    """Train run `name` with `seed` in chunks to `steps` or `cpu_budget` CPU seconds; write its JSON.

    `sets` override keys of the preset's train section (recorded in the JSON); `tag` names the
    variant (results file ctde_mpe_<name>-<tag>_s<seed>.json). With `final_episodes`, the last
    checkpoint is evaluated greedily once more on that many fresh episodes (``final_policy``).
    With `checkpoint_episodes`, every chunk's checkpoint is evaluated likewise on that many episodes
    (``checkpoint_evals``; the episodes ``final_policy`` plays, or its first ones), which measures
    "within 2M env steps" on held-out episodes; it reads the checkpoint only, so training is unchanged.
    `continue_run` resumes the run directory and results file an earlier (stopped) call left.
    """
    import yaml

    from marl.config import train_config_from_dict
    from marl.train import resume, train

    torch.set_num_threads(1)
    preset, game, target = RUNS[name]
    data = yaml.safe_load((ROOT / "configs" / "train" / preset).read_text(encoding="utf-8"))
    data["train"].update({"seed": seed, "num_env_steps": min(chunk, steps), "checkpoint_every": 0})
    apply_sets(data["train"], sets or [])
    label = name if tag is None else f"{name}-{tag}"
    out = out_root / f"{label}_s{seed}"
    command = " ".join(["bench/ctde_mpe.py", *sys.argv[1:]])
    extra = {"label": label, "overrides": list(sets or [])}
    if checkpoint_episodes:
        extra["checkpoint_evals"] = []
    if continue_run:
        previous_file = RESULTS / f"ctde_mpe_{label}_s{seed}.json"
        if not (out / "checkpoint.pt").is_file() or not previous_file.is_file():
            raise SystemExit(f"--continue: need {out}/checkpoint.pt and {previous_file} from an earlier run")
        previous = json.loads(previous_file.read_text())
        if previous["results"].get("overrides", []) != extra["overrides"]:
            raise SystemExit(f"--continue: the earlier run used --set {previous['results'].get('overrides')}, "
                             f"not {extra['overrides']}")
        anchor = previous["results"]["random_anchor"]
        # Clocks start as far back as the earlier part ran, so budget and totals cover both parts.
        cpu0 = time.process_time() - previous["results"]["cpu_seconds"]
        wall0 = time.perf_counter() - previous["results"]["wall_seconds"]
        extra["commands"] = [*previous["results"].get("commands", [previous["command"]]), command]
        if checkpoint_episodes:
            extra["checkpoint_evals"] = previous["results"].get("checkpoint_evals", [])
        command = " && ".join(extra["commands"])
        summary = json.loads((out / "summary.json").read_text())
    else:
        if out.exists():
            shutil.rmtree(out)
        config = train_config_from_dict(data)
        anchor = random_anchor(config)
        cpu0, wall0 = time.process_time(), time.perf_counter()
        summary = train(config, out, progress=False)
        _evaluate_checkpoint(out, checkpoint_episodes, extra)
    # The file is rewritten after every chunk, so a run stopped from outside keeps what it reached.
    path = _write(name, seed, preset, game, target, anchor, steps, summary, out, cpu0, wall0, command, "running", extra)
    while summary["env_steps"] < steps and time.process_time() - cpu0 < cpu_budget:
        summary = resume(out, [f"num_env_steps={min(summary['env_steps'] + chunk, steps)}"], progress=False)
        _evaluate_checkpoint(out, checkpoint_episodes, extra)
        path = _write(name, seed, preset, game, target, anchor, steps, summary, out, cpu0, wall0, command, "running", extra)
    status = "finished" if summary["env_steps"] >= steps else "stopped at the CPU budget"
    if final_episodes:
        from bench.ippo_simple_spread import final_evaluation

        last = (extra.get("checkpoint_evals") or [None])[-1]
        # the last chunk's checkpoint evaluation already played these episodes on this checkpoint
        same = last is not None and last["episodes"] == final_episodes and last["env_steps"] == summary["env_steps"]
        extra["final_policy"] = last if same else final_evaluation(out, final_episodes)
    return _write(name, seed, preset, game, target, anchor, steps, summary, out, cpu0, wall0, command, status, extra)


def _evaluate_checkpoint(out: Path, episodes: int, extra: dict) -> None:
    """Append the greedy evaluation of `out`'s checkpoint on `episodes` fresh episodes (if any)."""
    if episodes:
        from bench.ippo_simple_spread import final_evaluation

        extra["checkpoint_evals"].append(final_evaluation(out, episodes))


def _write(name, seed, preset, game, target, anchor, steps, summary, out, cpu0, wall0, command, status, extra) -> Path:
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    curve = []
    for line in (out / "metrics.jsonl").read_text().splitlines():
        row = json.loads(line)
        if "eval/mean_return" in row:
            point = {"env_steps": row["env_steps"], "eval_mean_return": row["eval/mean_return"]}
            point.update({k.split("/")[1]: v for k, v in row.items() if k.startswith("eval/") and k.count("/") == 2 and k.endswith("/mean_return")})
            curve.append(point)
    best = max(curve, key=lambda p: p["eval_mean_return"]) if curve else None
    first_hit = next((p["env_steps"] for p in curve if p["eval_mean_return"] >= target), None)
    result = {
        "run": name, "preset": f"configs/train/{preset}", "game": game, "seed": seed, "status": status,
        "target_within_2M": target, "random_anchor": anchor,
        "env_steps": summary["env_steps"], "requested_steps": steps, "cpu_seconds": cpu, "wall_seconds": wall,
        "final_eval_mean_return": curve[-1]["eval_mean_return"] if curve else None,
        "best_eval_mean_return": best["eval_mean_return"] if best else None,
        "best_at_env_steps": best["env_steps"] if best else None,
        "target_reached_at_env_steps": first_hit, "curve": curve, **extra,
    }
    if extra.get("checkpoint_evals"):
        evals = extra["checkpoint_evals"]
        result["best_checkpoint_eval"] = max(evals, key=lambda e: e["mean_return"])
        result["target_reached_on_checkpoint_evals_at"] = next(
            (e["env_steps"] for e in evals if e["mean_return"] >= target), None)
    return write_results(f"ctde_mpe_{extra['label']}_s{seed}", command, [seed], result)


def combine() -> Path:
    """bench/results/ctde_mpe.json and ctde_mpe.png from every per-run file."""
    runs = []
    for path in sorted(RESULTS.glob("ctde_mpe_*_s*.json")):
        document = json.loads(path.read_text())
        runs.append({**document["results"], "command": document["command"], "date": document["date"]})
    results: dict[str, list] = {}
    for r in runs:
        results.setdefault(r.get("label", r["run"]), []).append(r)
    seeds = sorted({r["seed"] for r in runs})
    path = write_results("ctde_mpe", "bench/ctde_mpe.py combine", seeds, results)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(18, 4.8))
    panels = (("mpe/simple_spread", True, "mpe/simple_spread: the MADDPG and QMIX presets"),
              ("mpe/simple_spread", False, "mpe/simple_spread: variants and short runs"),
              ("mpe/simple_speaker_listener", None, "mpe/simple_speaker_listener"))
    for ax, (game, current, title) in zip(axes, panels):
        # The variants panel draws more curves than the default 10-colour cycle has colours.
        ax.set_prop_cycle(color=plt.get_cmap("tab20").colors)
        anchors = []
        for name, items in results.items():
            if current is not None and (name in CURRENT_SPREAD_LABELS) != current:
                continue
            for r in items:
                if r["game"] != game:
                    continue
                anchors.append(r["random_anchor"])
                xs = [p["env_steps"] for p in r["curve"]]
                ys = [p["eval_mean_return"] for p in r["curve"]]
                ax.plot(xs, ys, marker=".", label=f"{name} seed {r['seed']}")
                colour = ax.lines[-1].get_color()
                ax.axhline(r["target_within_2M"], ls=":", lw=0.8, color=colour)
                final = r.get("final_policy")
                if final and xs:  # the judged figure: the last policy on fresh episodes
                    ax.plot([xs[-1]], [final["mean_return"]], marker="*", ms=11, color=colour, mec="black", mew=0.5)
                evals = r.get("checkpoint_evals") or []
                if evals:
                    ax.plot([e["env_steps"] for e in evals], [e["mean_return"] for e in evals], ls="none",
                            marker="o", ms=5, mfc="none", color=colour)
        if anchors:
            # every run measures its own uniform-random anchor; draw their median
            anchor = float(np.median(anchors))
            ax.axhline(anchor, color="grey", ls="--", label=f"uniform random (median of {len(anchors)} runs, {anchor:.1f})")
        ax.set_title(title)
        ax.set_xlabel("env steps")
        ax.set_ylabel("greedy eval return per agent")
        ax.legend(fontsize=7 if current is False else 8)
    fig.tight_layout()
    fig.savefig(RESULTS / "ctde_mpe.png", dpi=110)
    return path


def main() -> None:
    """Command line: `run NAME` or `combine`."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run")
    r.add_argument("name", choices=sorted(RUNS))
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--steps", type=int, default=2_000_000)
    r.add_argument("--cpu-budget", type=float, default=600.0, help="stop after the chunk that passes this many CPU seconds")
    r.add_argument("--chunk", type=int, default=50_000)
    r.add_argument("--out", type=Path, default=Path("/tmp/ctde_mpe_runs"))
    r.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key of the preset's train section, e.g. trainer_config.gamma=0.95")
    r.add_argument("--tag", help="variant name for the results file (with --set)")
    r.add_argument("--final-episodes", type=int, default=500,
                   help="evaluate the last checkpoint on this many fresh greedy episodes (0: skip)")
    r.add_argument("--checkpoint-episodes", type=int, default=0,
                   help="also evaluate every chunk's checkpoint on this many fresh greedy episodes (0: skip)")
    r.add_argument("--continue", dest="continue_run", action="store_true",
                   help="resume the run directory an earlier, stopped run left under --out")
    sub.add_parser("combine")
    args = parser.parse_args()
    if args.command == "run":
        print(run(args.name, args.seed, args.steps, args.cpu_budget, args.chunk, args.out, args.sets, args.tag, args.final_episodes,
                  args.continue_run, args.checkpoint_episodes))
    else:
        print(combine())


if __name__ == "__main__":
    main()
