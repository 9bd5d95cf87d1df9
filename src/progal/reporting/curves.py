"""Learning curves, collected from result files for the learning-curves notebook.

- :func:`validation_curves`: a row per snapshot of every ``point.json`` of a profile (the
  sweep's points, ``sweep/<variant>/<point>/``, and the ablations' own curves at the full
  model's point, ``ablations/<variant>/<point>/``; the superseded runs under ``history/`` are
  one level deeper and left out), and the plateau records, ``plateau/<variant>/<run>/``
  (``progal plateau-curve``: past the cap, or on a fraction of the demos; a record, never a
  selection), with the Wilson 95% interval of its validation success.
- :func:`loss_curves`: a row per (logged step, loss term) of every ``losses.jsonl``
  (:class:`progal.training.trainer.LossLog`) beside those points and the checkpoints.

Both only read files; a missing file is no row.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: Where the points lie under a profile's results directory: (source, glob).
POINT_GLOBS = (
    ("sweep", "sweep/*/*/point.json"),
    ("ablation", "ablations/*/*/point.json"),
    ("plateau", "plateau/*/*/point.json"),
)
#: The superseded runs kept for the record (``history/README.md``), not drawn.
HISTORY_GLOBS = ("sweep/history/*/*/point.json", "ablations/history/*/*/point.json")
#: Where the loss logs lie: the sweep's and ablations' points, the seeds, the backbone.
LOSS_GLOBS = (
    "sweep/*/*/losses.jsonl",
    "ablations/*/*/losses.jsonl",
    "plateau/*/*/losses.jsonl",
    "checkpoints/*/*/losses.jsonl",
    "checkpoints/*/losses.jsonl",
)


def point_files(results_dir: str | Path) -> list[tuple[str, Path]]:
    """(source, path) of every ``point.json`` of the results directory, sorted."""
    root = Path(results_dir)
    return [(source, p) for source, pattern in POINT_GLOBS for p in sorted(root.glob(pattern))]


def superseded_files(results_dir: str | Path) -> list[str]:
    """The superseded points under ``history/``, relative to ``results_dir``, sorted."""
    root = Path(results_dir)
    return [p.relative_to(root).as_posix() for g in HISTORY_GLOBS for p in sorted(root.glob(g))]


def validation_curves(results_dir: str | Path) -> list[dict[str, Any]]:
    """One row per (point file, snapshot): which run (source, variant, point, lr, width,
    chunk), its steps, validation successes of episodes with the Wilson 95% interval, the
    successes per suite, and the file it came from (relative to ``results_dir``)."""
    from progal.evaluation.metrics import wilson
    from progal.utils.io import read_json

    rows = []
    for source, path in point_files(results_dir):
        point = read_json(path)
        for snap in point["curve"]:
            rate = wilson(snap["validation_successes"], snap["validation_episodes"])
            rows.append(
                {
                    # a plateau run is named by its folder (point, demos fraction, cap)
                    "source": source,
                    "variant": point["variant"],
                    "point": path.parent.name if source == "plateau" else point["point"],
                    "demos_fraction": point.get("demos_fraction", 1.0),
                    "lr": point["lr"],
                    "width": point["width"],
                    "chunk": point["chunk"],
                    "steps": snap["steps"],
                    "successes": rate.successes,
                    "episodes": rate.n,
                    "rate": snap["validation_rate"],
                    "wilson_low": rate.low,
                    "wilson_high": rate.high,
                    **{f"{suite} successes": n for suite, n in sorted(snap["per_suite"].items())},
                    "file": path.relative_to(results_dir).as_posix(),
                }
            )
    return rows


def loss_files(results_dir: str | Path) -> list[Path]:
    root = Path(results_dir)
    return sorted({p for pattern in LOSS_GLOBS for p in root.glob(pattern)})


def loss_curves(results_dir: str | Path) -> list[dict[str, Any]]:
    """One row per (run, logged step, loss term): the run (the log's folder relative to
    ``results_dir``), step, term, the term's mean over the window, the window's length, the
    learning rate and the training seconds so far."""
    from progal.utils.io import read_timed_jsonl

    rows = []
    for path in loss_files(results_dir):
        run = path.parent.relative_to(results_dir).as_posix()
        for row in sorted(read_timed_jsonl(path), key=lambda r: r["step"]):
            rows += [
                {
                    "run": run,
                    "step": row["step"],
                    "term": term,
                    "value": value,
                    "window": row["window"],
                    "lr": row["lr"],
                    "seconds": row.get("seconds"),  # losses.timing.jsonl's
                }
                for term, value in sorted(row["losses"].items())
            ]
    return rows
