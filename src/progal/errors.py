"""The errors a person running ``progal`` can cause and fix, and how the CLI reports them.

Every such error derives from :class:`UserError`; :func:`progal.cli.main` prints its message
as one line (``progal <command>: error: ...``) and exits with status 2, without a traceback.
The message names the input that is wrong and what to do about it, so that a mistake never
looks like a crash and a crash (any other exception) never looks like a mistake.
"""

from __future__ import annotations


class UserError(Exception):
    """A bad input (argument, profile, checkpoint, results or demo file): the message names it
    and the fix. Subclasses also derive from the builtin type they used to be (``ValueError``,
    ``RuntimeError``), so that existing ``except`` clauses keep working."""
