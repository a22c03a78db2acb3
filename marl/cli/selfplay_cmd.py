"""`marl league run|resume|status|report` for self-play leagues of RL learners (configs with a ``selfplay:`` section).

`marl.cli.league_cmd` dispatches here when the config has a ``selfplay:`` section or the directory
holds a self-play league (``league.pt``); see `league.selfplay`.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from marl.cli.output import emit, table


def is_selfplay_directory(directory: str) -> bool:
    """Whether `directory` holds a self-play league (its state file)."""
    from league.selfplay import STATE_FILE

    return (Path(directory) / STATE_FILE).exists()


def _by_seat(record: dict[str, Any], digits: int) -> str:
    """The per-seat win rates of a record as ' (as player 0 a, as player 1 b)'; empty without them (team games)."""
    seats = record.get("win_rate_vs_uniform_by_seat")
    if not seats:
        return ""
    return " (" + ", ".join(f"as player {i} {rate:.{digits}f}" for i, rate in enumerate(seats)) + ")"


def _line(entry: dict[str, Any], rounds: int) -> str:
    parts = [f"round {entry['round']:>{len(str(rounds))}}/{rounds}"]
    for learner, record in entry["learners"].items():
        text = f"{learner}: vs {record['opponent']}"
        if "win_rate_vs_uniform" in record:
            text += f", win rate vs uniform {record['win_rate_vs_uniform']:.2f}{_by_seat(record, 2)}"
        if "snapshot" in record:
            text += f", snapshot {record['snapshot']}"
        parts.append(text)
    parts.append(f"members {','.join(map(str, entry['population_sizes']))}  {entry['wall_time']:.1f} s")
    return "  ".join(parts)


def _drive(league: Any, args: argparse.Namespace) -> int:
    from tqdm import tqdm

    total = league.config.rounds
    bar = tqdm(total=total, initial=min(league.round, total), file=sys.stderr, unit="round", desc="league",
               dynamic_ncols=True, leave=False, disable=None)

    def progress(_: Any, entry: dict[str, Any]) -> None:
        bar.update(1)
        if not args.json and (entry["round"] % getattr(args, "every", 1) == 0 or league.finished):
            bar.write(_line(entry, total), file=sys.stdout)

    try:
        league.run(progress)
    except KeyboardInterrupt:
        bar.close()
        sys.stderr.write(f"marl: league stopped at round {league.round}; continue with `marl league resume {league.out}`\n")
        raise
    bar.close()
    summary = league.summary()
    emit({**summary, "history": league.history}, _summary_text(summary), args.json)
    return 0


def _summary_text(summary: dict[str, Any]) -> str:
    lines = [f"{summary['game']}: self-play league of {summary['learner']} learners ({', '.join(f'{k}: {v}' for k, v in summary['roles'].items())})",
             f"status: {summary['status']} at round {summary['round']}/{summary['rounds']} after {summary['wall_time']:.1f} s",
             f"members per population: {', '.join(map(str, summary['population_sizes']))}"]
    for learner, record in summary["last"].items():
        if "win_rate_vs_uniform" in record:
            lines.append(f"{learner}: win rate vs uniform {record['win_rate_vs_uniform']:.3f}{_by_seat(record, 3)} "
                         f"after {record['steps']} env steps")
    if summary["out"]:
        lines.append(f"league directory: {summary['out']}")
    return "\n".join(lines)


def _refuse_remote_executor(args: argparse.Namespace) -> None:
    """Self-play leagues train in this process; an executor flag other than local is an error, not ignored."""
    from league.errors import LeagueError
    from marl.cli.args import executor_overrides

    asked = executor_overrides(args)
    if asked and asked != {"executor.kind": "local"}:
        raise LeagueError(
            "--executor/--ray-address/--num-workers: a self-play league (selfplay: config) trains its learners "
            "in this process; only PSRO leagues (league: config) run their jobs on an executor"
        )


def run(args: argparse.Namespace, data: Any) -> int:
    """`marl league run CONFIG` for a self-play config (`data`: the loaded YAML)."""
    from league.errors import LeagueError
    from league.selfplay import SelfPlayLeague, config_from_dict

    _refuse_remote_executor(args)
    config = config_from_dict(data)
    changes: dict[str, Any] = {}
    if args.generations is not None:
        changes["rounds"] = max(1, args.generations)
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.out is not None:
        changes["out"] = args.out
    config = dataclasses.replace(config, **changes)
    if config.out is None:
        raise LeagueError(f"{args.config}: no output directory; give --out DIR or set selfplay.out")
    return _drive(SelfPlayLeague.create(config, config.out), args)


def resume(args: argparse.Namespace) -> int:
    """`marl league resume DIR` for a self-play league (``--generations`` raises the number of rounds)."""
    from league.errors import LeagueError
    from league.selfplay import SelfPlayLeague

    _refuse_remote_executor(args)
    league = SelfPlayLeague.load(args.directory)
    if args.generations is not None:
        if args.generations < league.round:
            raise LeagueError(f"--generations {args.generations}: the league has run {league.round} rounds already")
        league.config = dataclasses.replace(league.config, rounds=args.generations)
    if not args.json:
        sys.stdout.write(f"{args.directory}: the league is already finished\n" if league.finished
                         else f"resuming {args.directory} after round {league.round}/{league.config.rounds}\n")
    return _drive(league, args)


def _entropy(record: dict) -> float | None:
    """The round's mean policy entropy of a policy-gradient learner (its ``losses/entropy``
    metric), or None. A value near 0 says the learner's policy has collapsed onto single moves."""
    value = record.get("metrics", {}).get("losses/entropy")
    return None if value is None else float(value)


def _cell(value: float | None) -> str:
    """A rate or entropy for a table cell: three decimals, blank when not measured."""
    return "" if value is None else f"{value:.3f}"


def status(args: argparse.Namespace) -> int:
    """`marl league status DIR` for a self-play league."""
    from league.selfplay import SelfPlayLeague

    league = SelfPlayLeague.load(args.directory)
    summary = league.summary()
    rows = [(e["round"], learner, r["opponent"], _cell(r.get("win_rate_vs_uniform")), _cell(_entropy(r)), r.get("snapshot", ""))
            for e in league.history[-5:] for learner, r in e["learners"].items()]
    headers = ["round", "learner", "opponent", "win rate vs uniform", "policy entropy", "snapshot"]
    text = _summary_text(summary) + "\n\nlast rounds:\n" + table(headers, rows)
    emit({**summary, "history_length": len(league.history)}, text, args.json)
    return 0


def report(args: argparse.Namespace) -> int:
    """`marl league report DIR` for a self-play league: win rates, member Elo, payoff heatmap, report.md."""
    from league.selfplay import SelfPlayLeague

    league = SelfPlayLeague.load(args.directory)
    out = Path(args.out) if args.out else Path(args.directory) / "report"
    written = write_report(league, out)
    emit({"directory": str(args.directory), "files": [str(p) for p in written]},
         "\n".join(f"wrote {p}" for p in written), args.json)
    return 0


def write_report(league: Any, out: Path) -> list[Path]:
    """PNGs (win rate vs uniform per round, Elo of members and of each learner's snapshots, payoffs) and report.md."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from games.io import atomic_write_bytes, atomic_write_text
    from league.elo import member_elo
    from marl.cli.league_cmd import _save

    history = league.history
    algorithms = sorted({name for name, _ in league.algorithms.values()})
    title = f"{league.config.game} - self-play league ({', '.join(algorithms)})"
    written: list[Path] = []

    figure, axis = plt.subplots(figsize=(6.4, 4.0))
    for learner in league.learners:
        points = [(e["round"], e["learners"][learner]["win_rate_vs_uniform"]) for e in history
                  if "win_rate_vs_uniform" in e["learners"].get(learner, {})]
        if points:
            axis.plot(*zip(*points), marker=".", label=learner)
    axis.set_xlabel("round")
    axis.set_ylabel("greedy win rate vs uniform random")
    axis.set_ylim(0, 1.02)
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=8)
    axis.set_title(title, fontsize=9)
    written.append(_save(figure, plt, out / "win_rate_vs_uniform.png", atomic_write_bytes))

    elo = member_elo(league.payoffs, league.populations, league.seat_population)
    snapshots: dict[str, list[tuple[int, float, str]]] = {}
    if elo is not None:
        rating = dict(zip(elo["names"], elo["ratings"]))
        members = [m for p in league.populations for m in p]
        figure, axis = plt.subplots(figsize=(6.4, 3.6))
        axis.bar(range(len(members)), [rating[m.id] for m in members],
                 color=[f"C{list(league.learners).index(m.info['learner']) if m.info.get('learner') in league.learners else 7}"
                        for m in members])
        axis.set_xticks(range(len(members)), [m.id for m in members], rotation=90, fontsize=6)
        axis.set_ylabel("Elo (mean 0)")
        axis.set_title(f"member Elo (colour: learner; grey: initial) - {title}", fontsize=9)
        written.append(_save(figure, plt, out / "elo.png", atomic_write_bytes))
        for m in members:
            owner = m.info.get("learner")
            if owner is not None:
                snapshots.setdefault(owner, []).append((m.generation, rating[m.id], m.id))
        figure, axis = plt.subplots(figsize=(6.4, 4.0))
        for learner, points in snapshots.items():
            axis.plot([p[0] for p in points], [p[1] for p in points], marker="o", label=learner)
        axis.set_xlabel("round of the snapshot")
        axis.set_ylabel("Elo of the snapshot")
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=8)
        axis.set_title(f"successive snapshots - {title}", fontsize=9)
        written.append(_save(figure, plt, out / "snapshot_elo.png", atomic_write_bytes))

    means = np.asarray(league.payoffs.mean, dtype=float)
    figure, axis = plt.subplots(figsize=(6.4, 5.2))
    limit = float(np.nanmax(np.abs(means[0]))) if np.isfinite(means[0]).any() else 1.0
    image = axis.imshow(means[0], cmap="RdBu", vmin=-(limit or 1.0), vmax=limit or 1.0, aspect="auto", interpolation="nearest")
    figure.colorbar(image, ax=axis, label="mean return of seat 0 (sampled)")
    axis.set_xlabel("seat-1 member (join order)")
    axis.set_ylabel("seat-0 member (join order)")
    axis.set_title(f"payoff table - {title}", fontsize=9)
    written.append(_save(figure, plt, out / "payoff_heatmap.png", atomic_write_bytes))

    summary = league.summary()
    lines = [f"# Self-play league report: {league.config.game}", "",
             "- learners: " + ", ".join(f"{k} `{league.algorithms[k][0]}` ({v})" for k, v in summary["roles"].items()),
             f"- status: {summary['status']}, round {summary['round']}/{summary['rounds']}, {summary['wall_time']:.1f} s",
             f"- members per population: {', '.join(map(str, summary['population_sizes']))}; payoffs sampled, "
             f"{league.config.eval_episodes} episodes per pair (both seat orders)", "",
             "![win rate vs uniform](win_rate_vs_uniform.png)", ""]
    if elo is not None:
        lines += ["![member Elo](elo.png)", "", "![snapshot Elo](snapshot_elo.png)", "",
                  "Elo: Bradley-Terry fit to the sampled payoff table's expected scores (`league.elo`).", ""]
    lines += ["![payoff table](payoff_heatmap.png)", "",
              "| round | learner | opponent | win rate vs uniform | as player 0 / 1 | policy entropy | snapshot |",
              "|---:|---|---|---:|---:|---:|---|"]
    for e in history:
        for learner, r in e["learners"].items():
            rate, seats = r.get("win_rate_vs_uniform"), r.get("win_rate_vs_uniform_by_seat")
            seat_text = "" if not seats else " / ".join(f"{x:.3f}" for x in seats)
            lines.append(f"| {e['round']} | {learner} | {r['opponent']} | {_cell(rate)} | "
                         f"{seat_text} | {_cell(_entropy(r))} | {r.get('snapshot', '')} |")
    for learner, points in snapshots.items():
        lines += ["", f"Snapshots of {learner} (round, Elo): " + ", ".join(f"{p[2]} ({p[0]}, {p[1]:.0f})" for p in points)]
    atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
    written.append(out / "report.md")
    return written
