"""A baseline's sweep point trained on plain shuffled batches instead of length-grouped ones.

The object-token baselines train on length-grouped batches (``MonolithicConfig.group_by_length``),
which cut a training step by about a third. A grouped batch shares its rows' entity count and
spans few instruction lengths, so its rows are less mixed than a shuffled batch's; this runs the
same point (profile, lr, width, chunk, dropout, seed, validation scenes) with
``group_by_length=False`` so the two learning curves can be compared at equal steps:

    python scripts/diagnostics/ungrouped_point.py --variant base_oft --point lr0.001_w64_c8 \
        --out results/default/diagnostics/baselines/ungrouped/base_oft/lr0.001_w64_c8

It writes what ``progal sweep-point`` writes (``point.json``, the snapshots' rollout files, the
training record) into ``--out``; every rollout file's checkpoint config says
``group_by_length: false``. Nothing is typed: the numbers are the rollouts'.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from progal.config import load_profile
from progal.training import sweep


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="default")
    ap.add_argument("--variant", required=True, choices=("base_vla", "base_oft"))
    ap.add_argument("--point", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    profile = load_profile(args.profile)
    pt = sweep.parse_point(profile, args.variant, args.point)
    rows = sweep.learning_curve(
        profile, args.variant, args.point, pt, Path(args.out), overrides={"group_by_length": False}
    )
    for row in rows:
        print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
