"""The registry of ``progal`` subcommands, and the argument types they share.

A stage module registers ``progal <name>`` with the :func:`command` decorator; the CLI
(:mod:`progal.cli`) imports the stage modules listed in its ``COMMAND_MODULES`` and builds one
subparser per entry of :data:`COMMANDS`, whose flags shared by many commands (``--profile``,
``--json``) come from one parent parser, :func:`shared_flags`, so that each is defined once.
The registry has a module of its own, on the floor of the import layers (it imports nothing of
``progal``), so that a stage module never imports the CLI that imports it.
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
    #: the help of the command's ``--profile``; None when it reads no profile
    profile: str | None = None


COMMANDS: dict[str, Command] = {}

#: The help of ``--profile`` (``configs/<name>.yaml``, or a YAML file of its own).
PROFILE_HELP = "profile name or YAML path"


def shared_flags(cmd: Command) -> argparse.ArgumentParser:
    """The parent parser of ``cmd``'s subparser: the flags that many commands share, defined
    here once: ``--profile`` (default ``default``) where the command reads a profile, and
    ``--json`` where it prints a table."""
    parent = argparse.ArgumentParser(add_help=False)
    if cmd.profile is not None:
        parent.add_argument("--profile", default="default", help=cmd.profile)
    if cmd.table:
        parent.add_argument("--json", action="store_true", help="print the table as JSON")
    return parent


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


def variant_name(text: str) -> str:
    """``argparse`` type of ``--variant``: a registered variant
    (:data:`progal.models.configuration.VARIANTS`, a light module). An unknown name used to be
    answered as a missing checkpoint (``results/.../progl/seed0/policy.pt does not exist``)."""
    from progal.models.configuration import VARIANTS

    if text not in VARIANTS:
        raise argparse.ArgumentTypeError(
            f"unknown variant {text!r}: give one of {', '.join(VARIANTS)} (progal variants)"
        )
    return text


def variant_or_all(text: str) -> str:
    """``argparse`` type of a ``--variant`` that also takes ``all`` (the profile's)."""
    return text if text == "all" else variant_name(text)


def command(
    name: str,
    help: str,
    configure: Callable[[argparse.ArgumentParser], None] | None = None,
    *,
    table: bool = False,
    profile: bool | str = False,
) -> Callable[[Callable[[argparse.Namespace], int | None]], Callable]:
    """Register ``fn(args) -> exit code`` as ``progal <name>``; ``table=True`` adds ``--json``,
    ``profile=True`` adds ``--profile`` (:data:`PROFILE_HELP`; a string is a help of its own,
    for a command that reads one part of the profile)."""

    def decorate(fn: Callable[[argparse.Namespace], int | None]) -> Callable:
        if name in COMMANDS:
            raise ValueError(f"command {name!r} registered twice")
        profile_help = PROFILE_HELP if profile is True else (profile or None)
        COMMANDS[name] = Command(name, help, fn, configure, table, profile_help)
        return fn

    return decorate
