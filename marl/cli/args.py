"""Argument types and parser builders shared by the CLI's subcommands (argparse turns their errors into one line, exit 2)."""

from __future__ import annotations

import argparse
from typing import Any, Callable


def _integer(text: str, what: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = _integer(text, "a positive integer")
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    value = _integer(text, "a non-negative integer")
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {value}")
    return value


def add_executor_arguments(parser: Any) -> None:
    """``--executor local|ray``, ``--ray-address ADDR``, ``--num-workers K`` (override the config's executor block)."""
    parser.add_argument("--executor", choices=("local", "ray"), help="where jobs run (default: the config's executor.kind, local)")
    parser.add_argument("--ray-address", metavar="ADDR", help="Ray cluster to join, e.g. auto (with --executor ray)")
    parser.add_argument("--num-workers", type=positive_int, metavar="K", help="CPUs of a local Ray started here (with --executor ray)")


def executor_overrides(args: Any) -> dict[str, Any]:
    """The ``executor.*`` overrides the executor arguments ask for (empty when none was given)."""
    out: dict[str, Any] = {}
    if getattr(args, "executor", None) is not None:
        out["executor.kind"] = args.executor
    if getattr(args, "ray_address", None) is not None:
        out["executor.address"] = args.ray_address
    if getattr(args, "num_workers", None) is not None:
        out["executor.num_workers"] = args.num_workers
    return out


def add_command_group(sub: Any, name: str, help: str, description: str) -> Any:
    """Add `marl NAME SUBCOMMAND ...` to `sub`; returns the subparsers that its subcommands join."""
    parser = sub.add_parser(name, help=help, description=description)
    group = parser.add_subparsers(dest=f"{name}_command", metavar="SUBCOMMAND", parser_class=type(parser))
    group.required = True
    return group


def add_command(group: Any, name: str, help: str, description: str, handler: Callable[[argparse.Namespace], int]) -> Any:
    """Add a subcommand with a `--json` flag that runs `handler`; returns its parser for its own arguments."""
    parser = group.add_parser(name, help=help, description=description)
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.set_defaults(handler=handler)
    return parser
