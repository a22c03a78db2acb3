"""The `marl` command line: the only module that imports games, marl and league.

Subcommands live in one module each (`games_cmd`, `eval_cmd`, ...), each with a
`register(subparsers)` that adds its parser and sets `handler` to a function
`(args) -> int`. Heavy libraries are imported inside handlers so `marl --help` is fast.
Any `games.GameError` (bad input) becomes one line on stderr and exit code 2. Bare `marl`
(no command) prints the full help on stdout and exits 2, like any other usage error.
"""

from __future__ import annotations

import argparse
import sys

EPILOG = """examples:
  marl games list
  marl games play openspiel/kuhn_poker --episodes 100 --seed 0
  marl eval nash --game matrix/battle_of_sexes --all
  marl eval exploitability --game openspiel/kuhn_poker --policy uniform --json
  marl league run configs/league/kuhn_psro_exact.yaml --out runs/kuhn --set league.generations=40
  marl train configs/train/ppo_cartpole.yaml --out runs/ppo_cartpole
  marl demos record runs/ppo_cartpole --episodes 25 --out demos/cartpole.npz
"""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The full parser with every subcommand registered."""
    from marl.cli import demos_cmd, eval_cmd, games_cmd, league_cmd, train_cmd

    parser = _Parser(
        prog="marl",
        description="Multi-agent and game-theoretic RL: games, equilibria, learners and leagues.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    games_cmd.register(sub)
    eval_cmd.register(sub)
    league_cmd.register(sub)
    train_cmd.register(sub)
    demos_cmd.register(sub)
    return parser


def _limit_torch_threads() -> None:
    """One torch thread, and one BLAS thread for numpy, unless MARL_TORCH_THREADS says otherwise.

    The networks here are small: torch's default of one thread per core makes their updates
    several times slower on a machine whose cores are busy, while one intra-op thread is never
    much slower on these sizes. numpy's OpenBLAS starts one spinning thread per core too, which on
    a numpy policy's small matrix products takes the cores from the simulator and torch (2-3x
    slower end to end on the VMAS presets); it reads OPENBLAS_NUM_THREADS once, when numpy is first
    imported, which the CLI has not done yet here. A value the user set is kept; child processes
    (Ray workers, benchmark jobs) inherit it.
    """
    import os

    threads = str(max(1, int(os.environ.get("MARL_TORCH_THREADS", "1"))))
    os.environ.setdefault("OPENBLAS_NUM_THREADS", threads)
    import torch

    torch.set_num_threads(int(threads))


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `marl` console script."""
    parser = build_parser()
    if not (sys.argv[1:] if argv is None else argv):
        parser.print_help()
        return 2
    args = parser.parse_args(argv)
    if args.command == "train" or (args.command == "league" and args.league_command in ("run", "resume")):
        _limit_torch_threads()  # status and report read files and need no torch
    from games.errors import GameError

    try:
        return int(args.handler(args) or 0)
    except GameError as error:
        one_line = " ".join(str(error).splitlines())  # an error is one line, whatever its text held
        sys.stderr.write(f"marl: error: {one_line}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("marl: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
