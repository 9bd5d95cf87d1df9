"""How far a reproduction agrees with the committed results, table by table and cell by cell.

``./reproduce.sh`` on a profile whose results are committed writes its run under ``runs/``
(``PROGAL_RESULTS_ROOT``, :func:`progal.config.results_root`) and ends with
``progal agreement``: every table (the notebooks' CSV files) present in the committed tree is
read from both and compared cell by cell.

Tolerances (:data:`RTOL`, :data:`ATOL`): the same seed and config give the same result files
(rollouts, metrics, checkpoints are byte-deterministic on one machine), so a number must agree
to within float printing, ``|run - committed| <= ATOL + RTOL * |committed|``; a text cell must
be equal. Columns of time (seconds, milliseconds, latency, steps per second) depend on the
machine and its load and are not compared (:func:`is_timing`); they are listed. A run on
another device (a GPU's kernels round differently) can differ in trained numbers, and then
says so cell by cell rather than passing.

The command's exit status is the verdict: 0 only when every committed table is in the run and
agrees, :data:`DISAGREES` otherwise (a table that differs, has another shape or is missing, or
no committed table to compare), so that ``./reproduce.sh`` never reports a reproduction that
does not match as a success.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path
from typing import Any

from progal.command_registry import command
from progal.config import REPO_ROOT, ConfigError, load_profile, repo_relative
from progal.utils.io import atomic_write_json
from progal.utils.tables import print_table

RTOL = 1e-6
ATOL = 1e-9
#: A column whose name says it is a time (machine-dependent, never compared).
TIMING = re.compile(
    r"(^|_|\b)(s|sec|secs|seconds|ms|wall|latency|hz|fps|time|duration)(_|\b|$)", re.IGNORECASE
)
#: Folders of the results tree that hold no table of the report.
SKIPPED_DIRS = ("history", "notebooks", "benchmarks", "cache", "checkpoints", "demos", "logs")
#: The exit status of ``progal agreement`` when the run does not agree (as ``progal
#: data-check`` exits when the demos differ; 2 stays a user error).
DISAGREES = 1


def is_timing(column: str) -> bool:
    return bool(TIMING.search(str(column).replace(" ", "_").replace("/", "_")))


def _number(value: Any) -> float | None:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x


def compare_cells(run: Any, committed: Any) -> bool:
    """One cell: numbers within the tolerance (NaN equals NaN), text equal."""
    a, b = _number(run), _number(committed)
    if a is not None and b is not None:
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return abs(a - b) <= ATOL + RTOL * abs(b)
    return str(run).strip() == str(committed).strip()


def compare_table(run_csv: Path, committed_csv: Path) -> dict[str, Any]:
    """Cell-by-cell agreement of two CSV tables: counts, the timing columns left out and up
    to five differing cells (row, column, run, committed)."""
    import pandas as pd

    run = pd.read_csv(run_csv, dtype=str, keep_default_na=False)
    ref = pd.read_csv(committed_csv, dtype=str, keep_default_na=False)
    timing = [c for c in ref.columns if is_timing(c)]
    if list(run.columns) != list(ref.columns) or len(run) != len(ref):
        return {
            "cells": 0,
            "agree": 0,
            "differ": None,
            "timing_columns": timing,
            "shape": f"run {run.shape} {list(run.columns)} vs committed {ref.shape} "
            f"{list(ref.columns)}",
            "examples": [],
        }
    cols = [c for c in ref.columns if c not in timing]
    cells = agree = 0
    examples = []
    for i in range(len(ref)):
        for c in cols:
            cells += 1
            if compare_cells(run.at[i, c], ref.at[i, c]):
                agree += 1
            elif len(examples) < 5:
                examples.append(
                    {"row": i, "column": c, "run": run.at[i, c], "committed": ref.at[i, c]}
                )
    return {
        "cells": cells,
        "agree": agree,
        "differ": cells - agree,
        "timing_columns": timing,
        "shape": "same",
        "examples": examples,
    }


def agreement(run_dir: Path, committed_dir: Path) -> list[dict[str, Any]]:
    """One row per committed table: agreement with the run's table at the same path, or
    ``missing in the run``."""
    rows = []
    for ref in sorted(committed_dir.rglob("*.csv")):
        rel = ref.relative_to(committed_dir)
        if rel.parts[0] in SKIPPED_DIRS:
            continue
        run = run_dir / rel
        if not run.exists():
            rows.append(
                {
                    "table": str(rel),
                    "status": "missing in the run",
                    "cells": 0,
                    "agree": 0,
                    "differ": None,
                }
            )
            continue
        res = compare_table(run, ref)
        status = "agrees" if res["differ"] == 0 else "differs" if res["differ"] else "another shape"
        rows.append({"table": str(rel), "status": status, **res})
    return rows


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("--run", help="the run's results folder (default: runs/<profile name>)")
    p.add_argument("--committed", help="the committed results (default: results/<profile name>)")


@command(
    "agreement",
    "compare a reproduction's tables with the committed ones, cell by cell "
    "within stated tolerances",
    _configure,
    table=True,
    profile=True,
)
def agreement_cmd(args: argparse.Namespace) -> int:
    profile = load_profile(args.profile)
    run = Path(args.run) if args.run else REPO_ROOT / "runs" / profile.name
    committed = Path(args.committed) if args.committed else REPO_ROOT / "results" / profile.name
    for where, what in ((run, "--run"), (committed, "--committed")):
        if not where.is_dir():
            hint = f"run './reproduce.sh --profile {profile.name}' first, or name one"
            raise ConfigError(f"{what} {where} is not a folder of results: {hint}")
    rows = agreement(run, committed)
    tables = len(rows)
    ok = sum(r["status"] == "agrees" for r in rows)
    cells = sum(r["cells"] for r in rows)
    agree = sum(r["agree"] for r in rows)
    summary = {
        "run": repo_relative(run),
        "committed": repo_relative(committed),
        "rtol": RTOL,
        "atol": ATOL,
        "tables": tables,
        "tables_agreeing": ok,
        "cells": cells,
        "cells_agreeing": agree,
        "rows": rows,
    }
    atomic_write_json(run / "agreement.json", summary)
    shown = [
        {
            "table": r["table"],
            "status": r["status"],
            "cells": r["cells"],
            "agree": r["agree"],
            "first difference": (r.get("examples") or [{}])[0] or "-",
        }
        for r in rows
    ]
    print_table(
        shown,
        as_json=args.json,
        title=(
            f"agreement of {repo_relative(run)} with {repo_relative(committed)}: {ok}/{tables} "
            f"tables, {agree}/{cells} cells (numbers within {ATOL:g} + {RTOL:g} x |committed|; "
            f"timing columns left out)"
        ),
    )
    if tables == 0 or ok < tables:
        print(
            f"progal agreement: {tables - ok} of {tables} tables do not agree with "
            f"{repo_relative(committed)} ({agree}/{cells} cells): see "
            f"{repo_relative(run / 'agreement.json')}",
            file=sys.stderr,
        )
        return DISAGREES
    return 0
