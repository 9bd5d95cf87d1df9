"""One writer per output folder: an advisory lock that a second writer meets and is refused by.

Two ``progal train`` into one run folder at once used to interleave: both resumed from the same
state and each appended its rows to ``losses.jsonl``, so every loss row was written twice; two
evaluations into one folder did the same work twice. Every command that writes a training run
or an evaluation folder holds :func:`folder_lock` on it while it writes: the lock is
``fcntl.flock`` on ``<folder>/.progal.lock`` (ignored by git), which the kernel releases when its
holder exits, however it exits, so a killed run never leaves a stale lock. The file records the
holder's pid and command line, which the refusal names.
"""

from __future__ import annotations

import fcntl
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from progal.errors import UserError

#: The lock file's name inside the folder it guards.
LOCK_NAME = ".progal.lock"


class FolderBusyError(UserError, RuntimeError):
    """Another process is writing the folder (it holds the folder's lock)."""


@contextmanager
def folder_lock(folder: str | os.PathLike[str], what: str = "output folder") -> Iterator[Path]:
    """Hold the write lock of ``folder`` (made if absent) for the ``with`` block; raise
    :class:`FolderBusyError` at once, naming the holder, when another process holds it.

    Re-entrant within one process (a command that locks a folder may call a stage that locks
    it again): the inner call sees the lock is this process's and passes."""
    folder = Path(folder)
    key = str(folder.resolve())
    if key in _HELD:
        yield folder
        return
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode(errors="replace").strip() or "another process"
            raise FolderBusyError(
                f"{what} {folder} is being written by {holder}: wait for it to finish "
                f"(or stop it), or write elsewhere; two writers of one folder would interleave"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} ({' '.join(sys.argv[:8])})\n".encode(), 0)
        _HELD.add(key)
        try:
            yield folder
        finally:
            _HELD.discard(key)
            os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


#: The folders this process holds the lock of (resolved paths).
_HELD: set[str] = set()
