"""Training-step cost of the swept variants on this checkout's training arrays, as a record.

Runs ``progal train-bench --variants V --steps N --json`` at one thread (``OMP_NUM_THREADS=1``,
the thread count every policy training runs at, ``progal.training.runs.TRAIN_THREADS``) and at
two, each on the batches every variant trains on and on plain shuffled ones
(``--plain-batches``: what the baselines' length grouping saves), and writes the rows with the
command, the commit, the arrays' data key and the shape of their batches (entity slots and
instruction tokens: a step's cost grows with the longest set and the longest instruction of its
batch) to ``--out``:

    python scripts/diagnostics/train_bench_build.py \
        --out results/default/diagnostics/baselines/train_bench_<data key>.json

Nothing is typed: the numbers are the command's output.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from progal.config import git_commit, load_profile
from progal.utils.io import atomic_write_json


def batch_shape(profile_name: str) -> dict:
    """Entity slots and instruction tokens per row of the learned detector's arrays."""
    import torch

    from progal.models.vision import instruction_tokens
    from progal.training.data import arrays_path, data_key_of

    arrays = torch.load(
        arrays_path(load_profile(profile_name)), mmap=True, weights_only=False, map_location="cpu"
    )
    per_row = arrays["entity_mask"].sum(1)
    _, mask = instruction_tokens(list(arrays["instructions"]))
    tokens = mask.sum(1)
    return {
        "data_key": data_key_of(arrays.get("source")),
        "rows": int(per_row.numel()),
        "entities_mean": round(float(per_row.float().mean()), 3),
        "entities_max": int(per_row.max()),
        "entities_hist": [int(x) for x in torch.bincount(per_row)],
        "instruction_tokens_mean": round(float(tokens.float().mean()), 3),
        "instruction_tokens_max": int(tokens.max()),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="base_oft,base_vla,progal")
    ap.add_argument("--steps", type=int, default=100)  # two mega-batches of grouped batches
    ap.add_argument("--profile", default="default")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    runs = {}
    for threads, plain in ((1, False), (1, True), (2, False), (2, True)):
        cmd = ["progal", "train-bench", "--variants", args.variants, "--steps", str(args.steps),
               "--profile", args.profile, "--json"]  # fmt: skip
        cmd += ["--plain-batches"] if plain else []
        env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
        done = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
        if done.returncode != 0:
            print(done.stderr, file=sys.stderr)
            return done.returncode
        label = f"{threads} thread{'s' if threads > 1 else ''}{', plain batches' if plain else ''}"
        runs[label] = {
            "command": f"OMP_NUM_THREADS={threads} " + " ".join(cmd),
            "rows": json.loads(done.stdout),
        }
    atomic_write_json(
        Path(args.out),
        {
            "script": "scripts/diagnostics/train_bench_build.py",
            "commit": git_commit(),
            "arrays": batch_shape(args.profile),
            "runs": runs,
        },
    )
    print(json.dumps(runs, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
