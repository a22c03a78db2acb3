"""`marl league`: run a PSRO / fictitious self-play league, resume a killed one, show its status, report it.

    marl league run configs/league/kuhn_psro_exact.yaml --out runs/kuhn
    marl league resume runs/kuhn
    marl league status runs/kuhn --json
    marl league report runs/kuhn

A run prints the meta-strategy's exploitability after every generation (and shows it on a
progress bar on stderr); the state is saved atomically after every generation, so a run that
is killed loses at most the generation in progress and `resume` finishes it exactly as an
uninterrupted run would have. Bad input (a config key, a directory that is not a league, a
corrupt state file) is one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from marl.cli.args import add_executor_arguments, executor_overrides, non_negative_int, positive_int
from marl.cli.output import emit, table




def register(sub: Any) -> None:
    """Add `marl league run|resume|status|report`."""
    league_parser = sub.add_parser(
        "league",
        help="run, resume and inspect PSRO / fictitious self-play leagues",
        description="Population-based training with exact meta-game payoffs. "
        "Example: marl league run configs/league/kuhn_psro_exact.yaml --out runs/kuhn",
    )
    league_sub = league_parser.add_subparsers(
        dest="league_command", metavar="SUBCOMMAND", parser_class=type(league_parser)
    )
    league_sub.required = True

    p = league_sub.add_parser(
        "run",
        help="start a league from a YAML config",
        description="Start a league and run it to the end, saving its state after every generation. "
        "Example: marl league run configs/league/rps_fsp.yaml --out runs/rps --seed 1",
    )
    p.add_argument("config", metavar="CONFIG", help="YAML file of overrides (see league.config)")
    p.add_argument("--out", metavar="DIR", help="output directory (default: league.out of the config)")
    p.add_argument("--generations", type=non_negative_int, metavar="N", help="number of generations (overrides the config)")
    p.add_argument("--seed", type=non_negative_int, metavar="S", help="random seed (overrides the config)")
    p.add_argument("--every", type=positive_int, default=1, metavar="K", help="print every K-th generation (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON document at the end instead of text")
    add_executor_arguments(p)
    p.set_defaults(handler=_run)

    p = league_sub.add_parser(
        "resume",
        help="continue a league that was stopped or killed",
        description="Continue the league in DIR from its last saved generation; with a fixed seed the "
        "result is identical to an uninterrupted run. Example: marl league resume runs/kuhn --generations 40",
    )
    p.add_argument("directory", metavar="DIR")
    p.add_argument("--generations", type=non_negative_int, metavar="N", help="raise the total number of generations")
    p.add_argument("--every", type=positive_int, default=1, metavar="K", help="print every K-th generation (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON document at the end instead of text")
    add_executor_arguments(p)
    p.set_defaults(handler=_resume)

    p = league_sub.add_parser(
        "status",
        help="show where a league stands",
        description="Generation, exploitability, populations and payoff table of the league in DIR "
        "(reads and checks the state; writes nothing). Example: marl league status runs/kuhn --json",
    )
    p.add_argument("directory", metavar="DIR")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(handler=_status)

    p = league_sub.add_parser(
        "report",
        help="plot a league's exploitability and write a markdown page",
        description="Write exploitability-vs-generation and exploitability-vs-time PNGs and report.md "
        "into DIR/report (or --out). Example: marl league report runs/kuhn",
    )
    p.add_argument("directory", metavar="DIR")
    p.add_argument("--out", metavar="REPORT_DIR", help="where to write the report (default DIR/report)")
    p.add_argument("--json", action="store_true", help="print the written files as JSON")
    p.set_defaults(handler=_report)


# --- printing ---------------------------------------------------------------------------------------


def _line(entry: dict[str, Any], generations: int) -> str:
    sizes = ",".join(str(s) for s in entry["population_sizes"])
    return (
        f"generation {entry['generation']:>{len(str(generations))}}/{generations}  "
        f"exploitability {entry['exploitability']:.6e}  NashConv {entry['nash_conv']:.6e}  "
        f"members {sizes}  {entry['wall_time']:.3f} s"
    )


def _drive(league: Any, args: argparse.Namespace) -> int:
    """Run `league` to the end with per-generation lines and a progress bar; print the summary."""
    from tqdm import tqdm

    total = league.config.league.generations
    quiet = args.json
    every = getattr(args, "every", 1)
    if not quiet and league.history and not league.finished:
        sys.stdout.write(_line(league.history[-1], total) + "\n")
    # disable=None: the bar is drawn on a terminal only, so logs and pipes get the lines alone.
    bar = tqdm(total=total, initial=min(league.generation, total), file=sys.stderr, unit="gen",
               desc="league", dynamic_ncols=True, leave=False, disable=None)
    if league.history:
        bar.set_postfix_str(f"exploitability={league.history[-1]['exploitability']:.3e}")

    def progress(_: Any, entry: dict[str, Any]) -> None:
        bar.update(1)
        bar.set_postfix_str(f"exploitability={entry['exploitability']:.3e}")
        if not quiet and (entry["generation"] % every == 0 or league.finished):
            bar.write(_line(entry, total), file=sys.stdout)

    try:
        league.run(progress)
    except KeyboardInterrupt:
        bar.close()
        where = f"; continue with `marl league resume {league.path}`" if league.path is not None else ""
        sys.stderr.write(f"marl: league stopped at generation {league.generation}{where}\n")
        raise
    bar.close()
    summary = league.summary()
    document = {**summary, "history": [_brief(e) for e in league.history]}
    emit(document, _summary_text(summary), args.json)
    return 0


def _brief(entry: dict[str, Any]) -> dict[str, Any]:
    keys = ("generation", "wall_time", "exploitability", "nash_conv", "population_sizes")
    return {k: entry[k] for k in keys}


def _summary_text(summary: dict[str, Any]) -> str:
    sizes = ", ".join(str(s) for s in summary["population_sizes"])
    reason = {"generations": "ran all generations", "target_exploitability": "reached the target exploitability",
              None: "not finished"}.get(summary["stop_reason"], summary["stop_reason"])
    lines = [
        f"{summary['game']}: {summary['meta_solver']} meta-solver, {summary['oracle']} oracle, seed {summary['seed']}",
        f"status: {summary['status']} ({reason}) at generation {summary['generation']}/{summary['generations']}",
        f"exploitability {summary['exploitability']:.6e} (NashConv {summary['nash_conv']:.6e}) "
        f"after {summary['wall_time']:.3f} s",
        f"members per population: {sizes}",
    ]
    if summary["out"]:
        lines.append(f"league directory: {summary['out']}")
    return "\n".join(lines)


# --- handlers ------------------------------------------------------------------------------------------


def _run(args: argparse.Namespace) -> int:
    from league.config import config_from_dict, with_overrides
    from league.errors import LeagueConfigError, LeagueError
    from league.loop import League
    from league.selfplay import is_selfplay_config
    from marl.schema import load_yaml
    from marl.errors import ConfigError

    try:
        data = load_yaml(args.config)
    except ConfigError as error:
        raise LeagueConfigError(str(error)) from None
    if is_selfplay_config(data):
        from marl.cli import selfplay_cmd

        return selfplay_cmd.run(args, data)
    config = config_from_dict(data)
    overrides: dict[str, Any] = {}
    if args.generations is not None:
        overrides["league.generations"] = args.generations
    if args.seed is not None:
        overrides["league.seed"] = args.seed
    if args.out is not None:
        overrides["league.out"] = args.out
    overrides.update(executor_overrides(args))
    if overrides:
        config = with_overrides(config, overrides)
    if config.league.out is None:
        raise LeagueError(f"{args.config}: no output directory; give --out DIR or set league.out")
    from marl.executors import make_executor

    league = League.create(config, config.league.out, make_executor(config.executor))
    return _drive(league, args)


def _resume(args: argparse.Namespace) -> int:
    from marl.cli import selfplay_cmd

    if selfplay_cmd.is_selfplay_directory(args.directory):
        return selfplay_cmd.resume(args)
    from league.config import with_overrides
    from league.loop import League, load
    from marl.executors import make_executor

    stored = load(args.directory).config  # checks the directory before anything starts
    executor_config = with_overrides(stored, executor_overrides(args)).executor
    league = League.resume(args.directory, make_executor(executor_config), generations=args.generations)
    if not args.json:
        if league.finished:
            sys.stdout.write(f"{args.directory}: the league is already finished\n")
        else:
            sys.stdout.write(
                f"resuming {args.directory} after generation {league.generation}/{league.config.league.generations}\n"
            )
    return _drive(league, args)


def _status(args: argparse.Namespace) -> int:
    from marl.cli import selfplay_cmd

    if selfplay_cmd.is_selfplay_directory(args.directory):
        return selfplay_cmd.status(args)
    from league.loop import load

    league = load(args.directory)
    summary = league.summary()
    document = {**summary, "history_length": len(league.history), "history": [_brief(e) for e in league.history]}
    rows = [
        (e["generation"], e["exploitability"], e["nash_conv"], ",".join(map(str, e["population_sizes"])), e["wall_time"])
        for e in league.history[-10:]
    ]
    text = _summary_text(summary) + "\n\nlast generations:\n" + table(
        ["generation", "exploitability", "NashConv", "members", "wall time (s)"], rows
    )
    emit(document, text, args.json)
    return 0


def _report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from marl.cli import selfplay_cmd

    if selfplay_cmd.is_selfplay_directory(args.directory):
        return selfplay_cmd.report(args)

    from league.loop import load

    league = load(args.directory)
    out = Path(args.out) if args.out else Path(args.directory) / "report"
    written = write_report(league, out)
    emit({"directory": str(args.directory), "files": [str(p) for p in written]},
         "\n".join(f"wrote {p}" for p in written), args.json)
    return 0


def write_report(league: Any, out: Any) -> list[Any]:
    """Write the report's PNGs (exploitability, payoff heatmap, meta-strategy) and report.md; returns the paths."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from games.io import atomic_write_bytes, atomic_write_text

    out = Path(out)
    history = league.history
    generations = np.array([e["generation"] for e in history], dtype=float)
    times = np.array([e["wall_time"] for e in history], dtype=float)
    exploitability = np.array([e["exploitability"] for e in history], dtype=float)
    # Exact equilibria come out at +-1e-17; a log axis needs a floor, which the caption states.
    floor = 1e-12
    shown = np.maximum(exploitability, floor)
    summary = league.summary()
    title = f"{summary['game']} - {summary['meta_solver']} meta-solver, {summary['oracle']} oracle"
    written = []
    for name, x, label in (
        ("exploitability_generation.png", generations, "generation"),
        ("exploitability_time.png", times, "wall time (s)"),
    ):
        figure, axis = plt.subplots(figsize=(6.4, 4.0))
        axis.plot(x, shown, marker="." if len(x) < 200 else None, linewidth=1.2)
        axis.set_yscale("log")
        axis.set_xlabel(label)
        axis.set_ylabel(f"exploitability (NashConv / N), floor {floor:g}")
        axis.set_title(title, fontsize=9)
        axis.grid(True, which="both", alpha=0.3)
        written.append(_save(figure, plt, out / name, atomic_write_bytes))

    # Payoff heatmap: seat 0's mean return for every pair of members (two-seat leagues).
    means = np.asarray(league.payoffs.mean, dtype=float)
    has_heatmap = means.ndim == 3 and means.shape[0] == 2
    if has_heatmap:
        figure, axis = plt.subplots(figsize=(6.4, 5.2))
        limit = float(np.nanmax(np.abs(means[0]))) or 1.0  # centre the colour scale on 0
        image = axis.imshow(means[0], cmap="RdBu", vmin=-limit, vmax=limit, aspect="auto", interpolation="nearest")
        figure.colorbar(image, ax=axis, label="mean return of seat 0")
        axis.set_xlabel("seat-1 member (join order)")
        axis.set_ylabel("seat-0 member (join order)")
        axis.set_title(f"payoff table: {title}", fontsize=9)
        written.append(_save(figure, plt, out / "payoff_heatmap.png", atomic_write_bytes))

    # Elo of every member (from the payoff table's expected scores), in join order per population.
    from league.elo import member_elo

    elo = member_elo(league.payoffs, league.populations, league.seat_population)
    if elo is not None:
        figure, axis = plt.subplots(figsize=(6.4, 3.6))
        population_of = [int(name.split("-")[0][1:]) for name in elo["names"]]
        colours = [f"C{p}" for p in population_of]
        axis.bar(range(len(elo["names"])), elo["ratings"], color=colours)
        axis.set_xticks(range(len(elo["names"])), elo["names"], rotation=90, fontsize=6)
        axis.set_ylabel("Elo (mean 0)")
        axis.set_title(f"member Elo from the payoff table: {title}", fontsize=9)
        axis.grid(True, axis="y", alpha=0.3)
        written.append(_save(figure, plt, out / "elo.png", atomic_write_bytes))

    # Meta-strategy weights of every member over the generations, one panel per population.
    panels = len(league.populations)
    figure, axes = plt.subplots(panels, 1, figsize=(6.4, 2.6 * panels), squeeze=False)
    for index, axis in enumerate(axes[:, 0]):
        size = len(league.populations[index])
        weights = np.zeros((len(history), size))
        for row, entry in enumerate(history):
            strategy = entry["meta_strategy"][index]
            weights[row, : len(strategy)] = strategy
        axis.stackplot(generations, weights.T, linewidth=0.3)
        axis.set_xlim(generations[0], generations[-1] if len(generations) > 1 else generations[0] + 1)
        axis.set_ylim(0, 1)
        axis.set_ylabel(f"population {index}\nweight")
    axes[-1, 0].set_xlabel("generation (bands: members in join order)")
    axes[0, 0].set_title(f"meta-strategy: {title}", fontsize=9)
    written.append(_save(figure, plt, out / "meta_strategy.png", atomic_write_bytes))

    step = max(1, len(history) // 25)
    rows = [history[i] for i in range(0, len(history), step)]
    if rows and rows[-1] is not history[-1]:
        rows.append(history[-1])
    lines = [
        f"# League report: {summary['game']}",
        "",
        f"- meta-solver: `{summary['meta_solver']}`, oracle: `{summary['oracle']}`, seed {summary['seed']}",
        f"- status: {summary['status']} ({summary['stop_reason']}), generation {summary['generation']}"
        f"/{summary['generations']}",
        f"- final exploitability: {summary['exploitability']:.6e} (NashConv {summary['nash_conv']:.6e}) "
        f"after {summary['wall_time']:.3f} s",
        f"- members per population: {', '.join(map(str, summary['population_sizes']))}",
        f"- payoff table: {summary['payoffs']['exact']} exact entries, {summary['payoffs']['sampled']} sampled",
        "",
        "Exploitability is exact (the meta-strategy mixed by reach probability, best responses by "
        f"OpenSpiel's C++ or the payoff tensor); values below {floor:g} are drawn at {floor:g}.",
        "",
        "![exploitability vs generation](exploitability_generation.png)",
        "",
        "![exploitability vs wall time](exploitability_time.png)",
        "",
        *(["![payoff table](payoff_heatmap.png)", ""] if has_heatmap else []),
        "![meta-strategy weights](meta_strategy.png)",
        "",
        *(["![member Elo](elo.png)", "",
           "Elo: a Bradley-Terry fit (Elo scale, mean 0) to each pair's expected score, the mean return "
           "mapped from [-M, M] to [0, 1] with M the largest |mean return| in the table (`league.elo`).", ""]
          if elo is not None else []),
        "| generation | exploitability | NashConv | members | wall time (s) |",
        "|---:|---:|---:|---|---:|",
    ]
    for e in rows:
        lines.append(
            f"| {e['generation']} | {e['exploitability']:.4e} | {e['nash_conv']:.4e} | "
            f"{', '.join(map(str, e['population_sizes']))} | {e['wall_time']:.3f} |"
        )
    if elo is not None:
        order = np.argsort(elo["ratings"])[::-1]
        lines += ["", "| member | Elo |", "|---|---:|"]
        lines += [f"| {elo['names'][i]} | {elo['ratings'][i]:.0f} |" for i in order]
    lines += ["", "Final meta-strategy (weight per member):", ""]
    for index, (members, weights) in enumerate(zip(summary["members"], summary["meta_strategy"])):
        support = [f"{m} {w:.4f}" for m, w in zip(members, weights) if w > 1e-9]
        lines.append(f"- population {index}: " + ", ".join(support))
    atomic_write_text(out / "report.md", "\n".join(lines) + "\n")
    written.append(out / "report.md")
    return written


def _save(figure: Any, plt: Any, path: Any, write: Any) -> Any:
    """Render `figure` to PNG bytes, write them atomically to `path`, close the figure."""
    import io

    buffer = io.BytesIO()
    figure.tight_layout()
    figure.savefig(buffer, format="png", dpi=110)
    plt.close(figure)
    write(path, buffer.getvalue())
    return path
