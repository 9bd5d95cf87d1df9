"""What a killed workflow leaves behind, found and cleared before the next run starts.

``./reproduce.sh`` starts Snakemake as the leader of its own process group and writes that
group's id to ``.snakemake/progal-run.pgid``. A Snakemake stopped by SIGINT or SIGTERM stops
its jobs itself; one stopped by SIGKILL cannot, and its jobs run on as orphans (still in the
group) while its lock stays in ``.snakemake/locks``, so the next run would meet a
LockException. :func:`reap` stops such orphans (SIGTERM, then SIGKILL after a grace period)
once the group's leader is gone, and :func:`stale_lock` says whether a lock is left with no
live Snakemake in this checkout, which ``reproduce.sh`` then clears (``snakemake --unlock``:
finished jobs are kept, interrupted ones rerun, their outputs having been written
atomically).

Linux only (it reads ``/proc``); elsewhere both report nothing and the run says, as before,
the one command that unlocks.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import time
from pathlib import Path

from progal.command_registry import command
from progal.config import REPO_ROOT

RUN_FILE = Path(".snakemake") / "progal-run.pgid"
#: What an orphan of the workflow looks like on its command line (anything else in a
#: recycled group id is left alone).
WORKFLOW_WORDS = ("snakemake", "progal", "papermill")
#: The process table this module reads (Linux).
PROC = Path("/proc")


def _stat(pid: int) -> tuple[int, str] | None:
    """(process group, command line) of ``pid``, None when it is gone."""
    try:
        stat = (PROC / str(pid) / "stat").read_text()
        cmd = (
            (PROC / str(pid) / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        )
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2 :].split()  # after "pid (comm) ": state ppid pgrp ...
    if fields[0] == "Z":  # a zombie is already dead
        return None
    return int(fields[2]), cmd


def group_members(pgid: int) -> dict[int, str]:
    """The live processes of process group ``pgid`` and their command lines."""
    proc = PROC
    if not proc.is_dir():
        return {}
    members = {}
    for entry in proc.iterdir():
        if entry.name.isdigit() and (st := _stat(int(entry.name))) and st[0] == pgid:
            members[int(entry.name)] = st[1]
    return members


def reap(root: Path = REPO_ROOT, grace_s: float = 5.0) -> list[int]:
    """Stop the orphans of a killed workflow run of checkout ``root``; return their pids.

    Nothing is touched while the run's leader (Snakemake) is alive, nor a process whose
    command line is not the workflow's (the group id may have been recycled)."""
    run_file = root / RUN_FILE
    try:
        pgid = int(run_file.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return []
    members = group_members(pgid)
    if pgid in members:  # the run is alive: not ours to stop
        return []
    orphans = [p for p, cmd in members.items() if any(w in cmd for w in WORKFLOW_WORDS)]
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in orphans:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline and any(_stat(p) for p in orphans):
            time.sleep(0.1)
        if not any(_stat(p) for p in orphans):
            break
    run_file.unlink(missing_ok=True)
    return orphans


def live_snakemake(root: Path = REPO_ROOT) -> list[int]:
    """Snakemake processes running in checkout ``root`` (by their working directory)."""
    proc = PROC
    if not proc.is_dir():
        return []
    found = []
    for entry in proc.iterdir():
        if not entry.name.isdigit() or not (st := _stat(int(entry.name))):
            continue
        if "snakemake" not in st[1]:
            continue
        try:
            if Path(os.readlink(entry / "cwd")).resolve() == root.resolve():
                found.append(int(entry.name))
        except OSError:
            continue
    return found


def stale_lock(root: Path = REPO_ROOT) -> bool:
    """True when ``.snakemake/locks`` holds a lock and no Snakemake runs in ``root``."""
    locks = root / ".snakemake" / "locks"
    return locks.is_dir() and any(locks.iterdir()) and not live_snakemake(root)


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--grace", type=float, default=5.0, help="seconds between SIGTERM and SIGKILL")


@command(
    "workflow-reap",
    "stop the jobs a killed workflow run left running; print 'unlock' when its lock is stale",
    _configure,
)
def workflow_reap(args: argparse.Namespace) -> int:
    import sys

    stopped = reap(REPO_ROOT, args.grace)
    if stopped:
        print(
            f"[progal] a killed workflow run left {len(stopped)} job process(es) running: "
            f"stopped {', '.join(map(str, stopped))}",
            file=sys.stderr,
        )
    if stale_lock(REPO_ROOT):
        print("unlock")
    return 0
