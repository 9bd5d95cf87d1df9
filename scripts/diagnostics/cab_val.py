"""A baseline's CAB ambiguity gate on the CAB val split, from one checkpoint, as a record.

Runs ``progal cab-eval --variant V --checkpoint CKPT --no-rollout --limit N --json`` (the first
frame's signals of N val instructions, evenly spaced over both classes: the gates fitted and
scored on val, which is the gates' own fitting split, so this is the signal's quality, not a
held-out score) and writes its rows with the command and the commit to ``--out``:

    python scripts/diagnostics/cab_val.py --variant base_oft \
        --checkpoint results/default/sweep/base_oft/lr0.001_w64_c8/s3000/policy.pt \
        --out results/default/diagnostics/baselines/cab_val/base_oft_lr0.001_w64_c8_s3000.json

Nothing is typed: the numbers are the command's output.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from progal.config import git_commit
from progal.utils.io import atomic_write_json


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", required=True)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--limit", type=int, default=60)
    ap.add_argument("--profile", default="default")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    cmd = [
        "progal", "cab-eval", "--variant", args.variant, "--checkpoint", args.checkpoint,
        "--no-rollout", "--limit", str(args.limit), "--profile", args.profile, "--json",
    ]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        print(done.stderr, file=sys.stderr)
        return done.returncode
    atomic_write_json(
        Path(args.out),
        {
            "command": " ".join(cmd),
            "commit": git_commit(),
            "what": f"CAB val split, first-frame signals only ({args.limit} instructions, evenly "
            "spaced): the gates fitted and scored on val",
            "rows": json.loads(done.stdout),
        },
    )
    print(done.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
