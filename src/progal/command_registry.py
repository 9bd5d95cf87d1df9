"""The registry of ``progal`` subcommands, and the argument types they share.

A stage module registers ``progal <name>`` with the :func:`command` decorator; the CLI
(:mod:`progal.cli`) imports the stage modules listed in its ``COMMAND_MODULES`` and builds one
subparser per entry of :data:`COMMANDS`. The registry has a module of its own, on the floor of
the import layers (it imports nothing of ``progal``), so that a stage module never imports the
CLI that imports it.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Command:
    name: str
    help: str
    run: Callable[[argparse.Namespace], int | None]
    configure: Callable[[argparse.ArgumentParser], None] | None
    table: bool


COMMANDS: dict[str, Command] = {}


def positive_int(text: str) -> int:
    """``argparse`` type of every count (episodes, steps, rows): an integer >= 1.

    A zero or negative count used to run and write an empty or untrained result (0/0 and
    NaN rates, an untrained ``policy.pt``), or silently fall back to the profile's count."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer: give a count >= 1") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not a positive count: give a count >= 1")
    return value


def non_negative_int(text: str) -> int:
    """``argparse`` type of a seed or an index: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer: give one >= 0") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} is negative: give an integer >= 0")
    return value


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
