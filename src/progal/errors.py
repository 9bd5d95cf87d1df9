"""The errors a person running ``progal`` can cause and fix, and how the CLI reports them.

Every such error derives from :class:`UserError`; :func:`progal.cli.main` prints its message
as one line (``progal <command>: error: ...``) and exits with status 2, without a traceback.
The message names the input that is wrong and what to do about it, so that a mistake never
looks like a crash and a crash (any other exception) never looks like a mistake.

This module imports nothing of ``progal``: it is the floor of the import layers, so that any
module (the profile, the variant registry, the backbone, checkpoints, demos) can raise these
without importing the module that usually raises them. The classes stay importable from where
they were defined before (``progal.config.ConfigError``, ``progal.models.checkpoint.
CheckpointError``, ``progal.envs.demos.DemoError``, ``progal.utils.io.CorruptResultError``).
"""

from __future__ import annotations


class UserError(Exception):
    """A bad input (argument, profile, checkpoint, results or demo file): the message names it
    and the fix. Subclasses also derive from the builtin type they used to be (``ValueError``,
    ``RuntimeError``), so that existing ``except`` clauses keep working."""


class ConfigError(UserError, ValueError):
    """A profile or model config is invalid; the message says which key and why."""


class CheckpointError(UserError, RuntimeError):
    """A checkpoint is missing or unusable; the message says how to remake it."""


class DemoError(UserError, OSError):
    """A demonstration file is truncated or unreadable; the message names it and the fix."""


class CorruptResultError(UserError, RuntimeError):
    """A results file exists but cannot be parsed."""


class Terminated(KeyboardInterrupt):
    """SIGTERM received where a command saves its work first (training: a scheduler's time
    limit, ``kill``, Snakemake stopping its jobs on Ctrl-C). Handled as Ctrl-C is; the command
    line then exits 143 (128 + SIGTERM, as a shell reports a terminated process)."""
