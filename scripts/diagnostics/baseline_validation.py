"""The object-token baselines' recorded sweeps on validation scenes, beside ProGAL's, as one file.

Reads every sweep point's ``point.json`` (its learning curve: validation success per suite at
each snapshot, 40 validation episodes a snapshot) and ``train.json`` / ``train.timing.json``
(its data key and training seconds) under ``results/<profile>/sweep/<variant>/``, and the same
records of a ProGAL point trained on the same demos (``--progal DIR``: a sweep point of the full
model run in a development copy of the profile, so that every row of the table trained on one
data key). Writes ``--out`` (JSON) with one row per (variant, point, steps), the same rows as a
Markdown table beside it (``.md``, which ``paper/baselines.md`` links), and prints them.

    python scripts/diagnostics/baseline_validation.py \
        --progal results/dev38/sweep/progal/lr0.001_w128_c8 \
        [--extra 'base_oft, plain batches=results/default/diagnostics/baselines/ungrouped/...'] \
        --out results/default/diagnostics/baselines/validation_sweeps.json

Nothing here trains or rolls out: the numbers are the sweep's own records.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from progal.config import git_commit, repo_relative
from progal.utils.io import atomic_write_json, read_json, read_record
from progal.utils.tables import print_table

VARIANTS = ("base_vla", "base_oft")


def point_rows(variant: str, folder: Path, selected: dict | None) -> list[dict]:
    """One row per snapshot of the sweep point in ``folder``."""
    point = read_json(folder / "point.json")
    train = read_record(folder / "train.json")
    timing = folder / "train.timing.json"  # where the seconds went once they left train.json
    seconds = train.get("train_seconds")
    if seconds is None and timing.exists():
        seconds = read_json(timing).get("train_seconds")
    rows = []
    for snap in point["curve"]:
        chosen = bool(
            selected and selected["point"] == folder.name and selected["steps"] == snap["steps"]
        )
        rows.append(
            {
                "variant": variant,
                "point": folder.name,
                "steps": snap["steps"],
                "success": f"{snap['validation_successes']}/{snap['validation_episodes']}",
                "rate": snap["validation_rate"],
                **{s: snap["per_suite"][s] for s in ("spatial", "object", "goal", "long")},
                "train_s (to the cap)": seconds,
                "data_key": train.get("data_key"),
                "selected": "yes" if chosen else "",
                "folder": repo_relative(folder),
            }
        )
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile-dir", type=Path, default=Path("results/default"))
    ap.add_argument("--progal", type=Path, help="a ProGAL sweep point on the same demos")
    ap.add_argument(
        "--extra",
        action="append",
        default=[],
        metavar="LABEL=DIR",
        help="a diagnostic point on the same demos (e.g. base_oft, plain batches=DIR), repeatable",
    )
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    rows: list[dict] = []
    for variant in VARIANTS:
        root = args.profile_dir / "sweep" / variant
        best = read_json(root / "best.json") if (root / "best.json").exists() else None
        for folder in sorted(p for p in root.glob("lr*") if (p / "point.json").exists()):
            rows += point_rows(variant, folder, best)
    if args.progal is not None:
        rows += point_rows("progal", args.progal, None)
    for extra in args.extra:
        label, sep, folder = extra.partition("=")
        if not sep:
            ap.error(f"--extra {extra!r}: give LABEL=DIR")
        rows += point_rows(label, Path(folder), None)
    atomic_write_json(
        args.out,
        {
            "what": "validation success of every sweep point (40 validation episodes a snapshot)",
            "command": "python scripts/diagnostics/baseline_validation.py "
            + " ".join(
                f"--{k.replace('_', '-')} {v}"
                for k, v in vars(args).items()
                if v is not None and k != "extra"
            )
            + "".join(f" --extra '{e}'" for e in args.extra),
            "commit": git_commit(),
            "rows": rows,
        },
    )
    from tabulate import tabulate

    shown = [{k: v for k, v in r.items() if k != "folder"} for r in rows]
    md = args.out.with_suffix(".md")
    md.write_text(
        "Validation success of every sweep point (40 validation episodes a snapshot, 10 a "
        f"suite), written by `{' '.join(['python', *sys.argv])}` at "
        f"{git_commit().get('commit', '?')[:12]}.\n\n"
        + tabulate(shown, headers="keys", tablefmt="github")
        + "\n"
    )
    print_table(rows, title="validation sweeps (success per suite of 10 episodes each)")
    print(json.dumps({"written": str(args.out)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
