"""Move the timings out of a results directory's records written before they had timing files.

Training records (``train.json``, ``point.json``, ``pretrain.json``, a sweep's ``best.json``)
and loss logs (``losses.jsonl``) once carried their own seconds, so two runs of the same seed
and config differed in their bytes. They now keep them beside them, in ``<stem>.timing.json``
(:func:`progal.utils.io.write_record`); readers accept both layouts. This rewrites the old
layout into the new one with :func:`progal.utils.io.move_timings_out`: values are moved, never
recomputed, and each file keeps its modification time, so Snakemake reruns nothing.

Usage: python scripts/split_timings.py [PATH ...]   (results directories or single records;
default: results/default)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from progal.utils.io import move_timings_out

#: The records that carried timings.
NAMES = ("train.json", "point.json", "pretrain.json", "best.json", "losses.jsonl")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("paths", nargs="*", type=Path, default=[Path("results/default")])
    args = p.parse_args()
    for root in args.paths:
        if root.is_file() and root.name in NAMES:
            files = [root]
        elif root.is_dir():
            files = sorted(f for name in NAMES for f in root.rglob(name))
        else:
            p.error(f"{root} is neither a results directory nor one of {', '.join(NAMES)}")
        moved = [f for f in files if move_timings_out(f)]
        print(f"[split-timings] {root}: {len(moved)} of {len(files)} records rewritten")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
