"""The ``progal`` command line: one subcommand per stage.

Subcommands are contributed by the stage modules listed in ``COMMAND_MODULES``; each
module calls :func:`progal.command_registry.command` to register a function and its argument
setup, so a new stage adds its command without touching this file's logic. Every command that
prints a table takes ``--json`` and prints the same rows as typed JSON (numbers as numbers, a
rate as its count, rate and interval fields: :mod:`progal.utils.tables`). This module is the
top of the import layers: it imports the stage modules (by name, when it builds the parser),
and they import only the registry, never this module.

Errors have one exit path (:func:`main`): a bad argument or a bad input file is one line on
stderr naming the input and the fix, exit status 2, no traceback, and nothing written.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from progal.command_registry import COMMANDS, shared_flags
from progal.errors import Terminated

COMMAND_MODULES = [
    "progal.doctor",
    "progal.workflow.commands",
    "progal.workflow.reap",
    "progal.workflow.cache",
    "progal.workflow.agreement",
    "progal.envs.commands",
    "progal.planning.commands",
    "progal.evaluation.planner_commands",
    "progal.training.commands",
    "progal.training.sweep",
    "progal.training.plateau",
    "progal.envs.perturbation_commands",
    "progal.perception.commands",
    "progal.models.commands",
    "progal.evaluation.commands",
    "progal.evaluation.eval_commands",
    "progal.evaluation.verify",
    "progal.theory.commands",
    "progal.reporting.paper",
    "progal.reporting.readme",
]


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (the usage block is in ``--help``), in
    the same form as every other user error of :func:`main`."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    for module in COMMAND_MODULES:
        importlib.import_module(module)
    parser = _Parser(prog="progal", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", required=True, help="a stage (COMMAND --help: its flags)"
    )
    for cmd in COMMANDS.values():
        p = sub.add_parser(
            cmd.name, help=cmd.help, description=cmd.help, parents=[shared_flags(cmd)]
        )
        if cmd.configure:
            cmd.configure(p)
        p.set_defaults(_command=cmd)
    return parser


def _user_errors() -> tuple[type[BaseException], ...]:
    """The exception types that mean "the input is wrong", not "the code is wrong"."""
    from progal.errors import UserError

    # FileNotFoundError: a named input is missing; KeyError: an unknown id (targets, tables).
    return (UserError, FileNotFoundError, KeyError)


def _silence_stdout() -> None:
    """After the reader of our stdout went away (``progal targets --json | head``): point
    stdout at /dev/null, so that the interpreter's final flush raises nothing either."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout is not a real file (captured): nothing to flush
        pass
    finally:
        os.close(devnull)


def main(argv: list[str] | None = None) -> int:
    """Run one command and return its exit status: 0 done, 2 a user error (one line on
    stderr), 141 (128 + SIGPIPE, as a shell reports it) when the reader of stdout closed it,
    143 (128 + SIGTERM) when a command that saves its work on SIGTERM was terminated, 130
    (128 + SIGINT) on Ctrl-C, with one line and no traceback."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as done:  # --help (0) or a bad argument (2, its one line printed)
        return done.code if isinstance(done.code, int) else (0 if done.code is None else 2)
    try:
        code = args._command.run(args)
        sys.stdout.flush()  # a closed pipe shows up here, not at interpreter exit
    except BrokenPipeError:
        _silence_stdout()
        return 141
    except Terminated:  # SIGTERM where the command saved its work first (training)
        print(f"progal {args.command}: terminated (SIGTERM); work so far saved", file=sys.stderr)
        return 143
    except KeyboardInterrupt:  # Ctrl-C: what was finished is on disk (atomic writes), no trace
        print(
            f"progal {args.command}: interrupted (Ctrl-C); finished files are kept: rerun the "
            "same command to go on",
            file=sys.stderr,
        )
        return 130
    except _user_errors() as err:
        print(f"progal {args.command}: error: {err}", file=sys.stderr)
        return 2
    return int(code or 0)
