"""``progal metrics cab|retrieval``: the CAB and entity-retrieval metrics of a score file.

Both print one JSON object of numbers (``null`` where a metric is undefined for the input) and
exit 2 with one line naming the file and the fix when the input is unusable. The metric
definitions are those of :mod:`progal.evaluation.metrics`; this module only reads and checks
files. numpy and scikit-learn are imported inside the commands, so the CLI starts fast.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING

from progal.command_registry import command
from progal.config import ConfigError

if TYPE_CHECKING:
    import numpy as np

CAB_COLUMNS = ("score", "is_ambiguous", "correct")

#: (K, N) of the reported Recall@K with candidate sets of N (the paper's retrieval table).
RETRIEVAL_CELLS = ((1, 8), (5, 8), (1, 16), (1, 32))

CAB_DESCRIPTION = """\
Every CAB metric of one agent from a CSV with one row per instruction and the columns
  score         ambiguity score, larger = more ambiguous (e.g. SACA entropy H_t)
  is_ambiguous  1 if the instruction is ambiguous (the positive class), else 0
  correct       1 if acting (not clarifying) would succeed; 0 on every ambiguous row,
                since acting under ambiguity is a failure
Printed as JSON: n, n_ambiguous, prevalence, auroc, aupr, aupr_chance (= the prevalence),
ece_percent, cov_at_95, fpr_at_95, aurc, threshold, clar_at_ambig, unambig_sr, total.
- ECE (15 equal-width bins, top-label, percent) reads the score as p(ambiguous): it is
  null unless every score lies in [0, 1] (a calibrated probability, or H_t / log n).
- Cov@95, AURC: acting on the least ambiguous instructions first, loss = 1 - correct;
  Cov@95 is the largest coverage whose selective risk is <= 5%.
- FPR@95: the false-positive rate at the first threshold whose TPR >= 0.95.
- Clar@Ambig (share of ambiguous rows clarified), Unambig SR (share of unambiguous rows
  correct and not clarified): the agent clarifies when score >= --threshold. Without
  --threshold the threshold is 0.5 if the scores are probabilities (the Bayes decision,
  as the calibrated gate decides), else these and Total are null. Pick a threshold on
  validation data, not on the file being scored.
- Total: the mean of AUROC, AUPR, 1 - ECE/100, Cov@95, 1 - FPR@95, Clar@Ambig and
  Unambig SR (null when any is)."""

RETRIEVAL_DESCRIPTION = """\
Entity-retrieval Recall@K (from SACA logits) with candidate sets of N: Recall@1 and
Recall@5 at N = 8, Recall@1 at N = 16 and N = 32, printed as JSON (recall_at_K_nN;
null where the file has fewer than N candidates).
The file holds a (queries x C) logit matrix, C >= 8, and each query's true candidate:
  FILE.npz  arrays `logits` (queries x C, float) and `target` (queries, int in 0..C-1)
  FILE.csv  a header row; the column `target` holds the 0-based index of the true
            candidate among the other columns (in file order), each of which is one
            candidate's logit
The C - 1 other candidates of a row are its pool of negatives (draw them from the marginal
of test entities). A candidate set of N is the true candidate and N - 1 negatives drawn
uniformly from the pool; ties are broken at random. Both are averaged exactly, so the
numbers are deterministic."""


def _configure(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="metric", metavar="METRIC", required=True, help="what to score")
    raw = argparse.RawDescriptionHelpFormatter
    cab = sub.add_parser(
        "cab", help="CAB ambiguity metrics", description=CAB_DESCRIPTION, formatter_class=raw
    )
    cab.add_argument("--scores", required=True, metavar="FILE.csv", help="the score CSV")
    cab.add_argument(
        "--threshold",
        type=float,
        default=None,
        help="clarify when score >= THRESHOLD (default: 0.5 for probabilities, else none)",
    )
    cab.add_argument(
        "--curve",
        action="store_true",
        help="add the risk-coverage curve: risk_coverage.coverage and .risk, one point per "
        "distinct score (tied scores enter together)",
    )
    retrieval = sub.add_parser(
        "retrieval",
        help="entity-retrieval Recall@K",
        description=RETRIEVAL_DESCRIPTION,
        formatter_class=raw,
    )
    retrieval.add_argument("--logits", required=True, metavar="FILE", help=".npz or .csv")
    for parser in (cab, retrieval):  # the flag every table command takes (it used to refuse)
        parser.add_argument(
            "--json", action="store_true", help="print as JSON (the only form it prints)"
        )


@command("metrics", "CAB or retrieval metrics of a score file, printed as JSON", _configure)
def metrics(args: argparse.Namespace) -> int:
    from progal.evaluation import metrics as M

    if args.metric == "cab":
        if args.threshold is not None and not math.isfinite(args.threshold):
            raise ConfigError(f"--threshold {args.threshold}: pass a finite number")
        score, y, correct = read_cab_scores(args.scores)
        out: dict = M.cab_metrics(score, y, correct, threshold=args.threshold)
        if args.curve:
            coverage, risk = M.risk_coverage(-score, 1 - correct)
            out["risk_coverage"] = {"coverage": coverage.tolist(), "risk": risk.tolist()}
    else:
        logits, target = read_retrieval_logits(args.logits)
        out = {"n_queries": len(target), "n_candidates": logits.shape[1]}
        for k, n in RETRIEVAL_CELLS:
            fits = n <= logits.shape[1]
            out[f"recall_at_{k}_n{n}"] = M.recall_at_k(logits, target, k, n) if fits else None
    print(json.dumps(out, indent=2))
    return 0


def _read_csv(
    path: Path, needed: tuple[str, ...], what: str, unit: str
) -> tuple[list[str], list[list[str]]]:
    """Header and rows (values stripped, blank lines skipped) of ``what``, one row per ``unit``;
    ConfigError when it is missing, unreadable, lacks a column or has no data."""
    if not path.is_file():
        raise ConfigError(f"{path}: no such file; pass the path of {what}")
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:
            lines = [[v.strip() for v in r] for r in csv.reader(f) if any(v.strip() for v in r)]
    except (UnicodeDecodeError, csv.Error) as err:
        raise ConfigError(
            f"{path}: not a readable CSV ({err}); write {what} as UTF-8 text"
        ) from err
    if not lines:
        raise ConfigError(f"{path}: empty file; write a header row ({', '.join(needed)}) and data")
    header, rows = lines[0], lines[1:]
    twice = sorted({c for c in header if header.count(c) > 1})
    if twice:  # it used to be scored on the first copy, silently
        raise ConfigError(
            f"{path}: column {', '.join(map(repr, twice))} appears twice in the header; "
            "give every column its own name"
        )
    missing = [c for c in needed if c not in header]
    if missing:
        raise ConfigError(
            f"{path}: no column {', '.join(map(repr, missing))} (header: {', '.join(header)}); "
            f"the header needs {', '.join(needed)}"
        )
    if not rows:
        raise ConfigError(f"{path}: a header but no data rows; write one row per {unit}")
    for i, row in enumerate(rows):
        if len(row) != len(header):
            raise ConfigError(
                f"{path}: line {i + 2} has {len(row)} values for {len(header)} columns; "
                "give every row one value per column"
            )
    return header, rows


def _numbers(path: Path, header: list[str], rows: list[list[str]], column: str) -> list[float]:
    j = header.index(column)
    values = []
    for i, row in enumerate(rows):
        try:
            v = float(row[j])
        except ValueError:
            v = math.nan
        if not math.isfinite(v):
            raise ConfigError(
                f"{path}: line {i + 2}: {column} is {row[j]!r}, not a finite number; "
                "give every row a finite value (drop or rescore that row)"
            )
        values.append(v)
    return values


def _binary(path: Path, header: list[str], rows: list[list[str]], column: str) -> list[int]:
    values = _numbers(path, header, rows, column)
    for i, v in enumerate(values):
        if v not in (0, 1):
            raise ConfigError(
                f"{path}: line {i + 2}: {column} is {rows[i][header.index(column)]!r}, "
                f"not 0 or 1; write {column} as 0 or 1"
            )
    return [int(v) for v in values]


def read_cab_scores(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(score, is_ambiguous, correct) of a CAB score CSV (``progal metrics cab --help``)."""
    import numpy as np

    path = Path(path)
    header, rows = _read_csv(path, CAB_COLUMNS, "a CAB score CSV", "instruction")
    score = np.array(_numbers(path, header, rows, "score"))
    y = np.array(_binary(path, header, rows, "is_ambiguous"))
    correct = np.array(_binary(path, header, rows, "correct"))
    bad = np.flatnonzero((y == 1) & (correct == 1))
    if len(bad):
        raise ConfigError(
            f"{path}: line {bad[0] + 2}: correct is 1 on an ambiguous instruction; acting "
            "under ambiguity is never correct, so write correct = 0 on ambiguous rows"
        )
    if y.min() == y.max():
        kind = "ambiguous" if y[0] else "unambiguous"
        raise ConfigError(
            f"{path}: all {len(y)} instructions are {kind}; AUROC and the clarify rates need "
            "both ambiguous and unambiguous rows"
        )
    return score, y, correct


def read_retrieval_logits(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(logits (queries, C), target (queries,)) of a retrieval file (``--help`` for formats)."""
    import numpy as np

    path = Path(path)
    if path.suffix == ".csv":
        header, rows = _read_csv(path, ("target",), "a retrieval logit CSV", "query")
        target = np.array(_numbers(path, header, rows, "target"))
        columns = [c for c in header if c != "target"]
        logits = np.array([_numbers(path, header, rows, c) for c in columns]).T
    elif path.suffix == ".npz":
        if not path.is_file():
            raise ConfigError(f"{path}: no such file; pass the path of a retrieval logit .npz")
        try:
            with np.load(path) as data:
                arrays = {k: data[k] for k in ("logits", "target") if k in data.files}
                found = ", ".join(data.files) or "none"
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:  # cut off, foreign
            raise ConfigError(
                f"{path}: not a readable .npz ({err}); save it with np.savez"
            ) from err
        missing = [k for k in ("logits", "target") if k not in arrays]
        if missing:
            raise ConfigError(
                f"{path}: no array {', '.join(map(repr, missing))} (arrays: {found}); "
                "save it with np.savez(path, logits=..., target=...)"
            )
        logits = np.asarray(arrays["logits"], dtype=float)
        target = np.asarray(arrays["target"], dtype=float).ravel()
        if logits.ndim != 2 or logits.shape[0] != len(target) or not len(target):
            raise ConfigError(
                f"{path}: logits {logits.shape} and target {target.shape}; need logits of "
                "shape (queries, candidates) and one target per query"
            )
        if not np.isfinite(logits).all():
            raise ConfigError(f"{path}: logits hold NaN or inf; give every candidate a logit")
    else:
        raise ConfigError(f"{path}: unknown format {path.suffix!r}; write a .npz or a .csv")
    c = logits.shape[1]
    smallest = RETRIEVAL_CELLS[0][1]
    if c < smallest:
        raise ConfigError(
            f"{path}: {c} candidates a query; Recall@K is reported at N >= {smallest}, so give "
            f"each query at least {smallest} candidates"
        )
    bad = np.flatnonzero((target != np.round(target)) | (target < 0) | (target >= c))
    if len(bad):
        raise ConfigError(
            f"{path}: query {bad[0]}: target {target[bad[0]]:g} is not a candidate index; "
            f"write the 0-based index of the true candidate (0..{c - 1})"
        )
    return logits, target.astype(int)


def _configure_calib_eval(p: argparse.ArgumentParser) -> None:
    from progal.evaluation.calib_eval import SHIFTS

    p.add_argument("--suite", default="spatial", help="a suite, a comma list, or 'all'")
    p.add_argument("--episodes", type=int, default=3, help="validation scenes per suite and shift")
    p.add_argument("--frames", type=int, default=3, help="frames per episode fed to the fit")
    p.add_argument("--stride", type=int, default=12, help="expert steps between frames")
    p.add_argument(
        "--shifts", default=",".join(SHIFTS), help="comma list: nominal and dev/camera:<shape>"
    )
    p.add_argument("--no-focal", action="store_true", help="fit the extrinsics only")
    p.add_argument(
        "--out",
        default="results/default/diagnostics/calibration/calib_eval.json",
        help="write the rows and per-episode records here (JSON, atomically)",
    )


@command(
    "calib-eval",
    "the GSM's self-calibration on validation scenes: rotation/translation error, fallback "
    "rate, centroid error, nominal and under each development camera shift",
    _configure_calib_eval,
    table=True,
    profile=True,
)
def calib_eval_cmd(args: argparse.Namespace) -> int:
    import sys

    from progal.config import git_commit, load_profile
    from progal.envs.commands import _suites
    from progal.evaluation.calib_eval import run_calibration, summarise
    from progal.seeds import VALIDATION_SEED_BASE
    from progal.utils.io import atomic_write_json
    from progal.utils.tables import print_table

    profile = load_profile(args.profile)
    shifts = tuple(s.strip() for s in args.shifts.split(",") if s.strip())
    records = run_calibration(
        _suites(args.suite),
        args.episodes,
        args.frames,
        args.stride,
        profile.render.resolution,
        shifts,
        fit_focal=not args.no_focal,
    )
    rows = summarise(records)
    if args.out:
        atomic_write_json(
            args.out,
            {
                "command": "progal " + " ".join(sys.argv[1:]),
                "commit": git_commit(),
                "split": "validation",
                "seeds": list(range(VALIDATION_SEED_BASE, VALIDATION_SEED_BASE + args.episodes)),
                "suite": args.suite,
                "frames": args.frames,
                "stride": args.stride,
                "robot_pixels": "oracle (segmentation link ids)",
                "rows": rows,
                "episodes": records,
            },
        )
    title = (
        f"self-calibration on validation scenes ({args.suite}, {args.episodes} scenes x "
        f"{args.frames} frames per shift)"
    )
    print_table(rows, as_json=args.json, title=title)
    return 0
