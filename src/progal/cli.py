"""The ``progal`` command line: one subcommand per stage.

Subcommands are contributed by the stage modules listed in ``COMMAND_MODULES``; each
module calls :func:`command` to register a function and its argument setup, so a new
stage adds its command without touching this file's logic. Every command that prints a
table takes ``--json`` and prints the same rows as JSON.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable
from dataclasses import dataclass

COMMAND_MODULES = [
    "progal.doctor",
    "progal.workflow.commands",
    "progal.envs.commands",
    "progal.planning.commands",
    "progal.evaluation.planner_commands",
    "progal.training.commands",
    "progal.training.sweep",
    "progal.envs.perturbation_commands",
    "progal.perception.commands",
    "progal.models.commands",
    "progal.evaluation.commands",
    "progal.evaluation.eval_commands",
    "progal.theory.commands",
]


@dataclass(frozen=True)
class Command:
    name: str
    help: str
    run: Callable[[argparse.Namespace], int | None]
    configure: Callable[[argparse.ArgumentParser], None] | None
    table: bool


COMMANDS: dict[str, Command] = {}


def command(
    name: str,
    help: str,
    configure: Callable[[argparse.ArgumentParser], None] | None = None,
    *,
    table: bool = False,
) -> Callable[[Callable[[argparse.Namespace], int | None]], Callable]:
    """Register ``fn(args) -> exit code`` as ``progal <name>``; ``table=True`` adds ``--json``."""

    def decorate(fn: Callable[[argparse.Namespace], int | None]) -> Callable:
        if name in COMMANDS:
            raise ValueError(f"command {name!r} registered twice")
        COMMANDS[name] = Command(name, help, fn, configure, table)
        return fn

    return decorate


def build_parser() -> argparse.ArgumentParser:
    for module in COMMAND_MODULES:
        importlib.import_module(module)
    parser = argparse.ArgumentParser(prog="progal", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for cmd in COMMANDS.values():
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        if cmd.configure:
            cmd.configure(p)
        if cmd.table:
            p.add_argument("--json", action="store_true", help="print the table as JSON")
        p.set_defaults(_command=cmd)
    return parser


def main(argv: list[str] | None = None) -> int:
    from progal.config import ConfigError
    from progal.utils.io import CorruptResultError

    args = build_parser().parse_args(argv)
    try:
        code = args._command.run(args)
    except (ConfigError, CorruptResultError, FileNotFoundError, KeyError) as err:
        print(f"progal {args.command}: error: {err}", file=sys.stderr)
        return 2
    return int(code or 0)
