"""The perturbation benchmark's tables and figure, collected from its row files.

``progal eval --benchmark perturbations --variant V --split evaluation --final`` (the workflow's
``eval_perturbations``) writes one row per episode to
``<results>/eval/perturbations/<split>/<V>/seed<k>.jsonl`` (:class:`progal.evaluation.evaluator.
RowFile`: the perturbation ``dimension/sub:level``, the suite, ``success``, the outcome label,
the training seed) and its summary to ``table.json`` beside them. The nominal rollouts
(``rollout_nominal``) are ``<results>/rollouts/<V>/seed<k>/<suite>.json``. From those files:

- :func:`robustness`: tab:libero-robustness, success per dimension, the two totals of
  :func:`progal.evaluation.evaluator.summarise` (``micro``, LIBERO-Plus's Total, and the mean of
  the dimensions) and the nominal success;
- :func:`breakdown` / :func:`breakdown_levels`: tab:robustness_breakdown, joint drift, joint
  jitter, viewpoint shift and FOV change (one sub-dimension each), and the same per level;
- :func:`failure_modes`: tab:failure_modes, the share of each outcome label, over the
  perturbation episodes and over the nominal ones;
- :func:`suites`: fig:libero_robustness, success per suite and dimension.

Every record is one table cell: its n, the Wilson 95% interval
(:func:`progal.evaluation.metrics.wilson`) over the episodes pooled across training seeds and,
where two or more seeds have episodes, a stratified bootstrap over seeds (:func:`seed_bootstrap`,
rliable's). A variant without row files, or a dimension without rows, is a record with
``status == "not evaluated"`` and no number. Which variants a table compares comes from
:data:`progal.evaluation.plan.EVALUATIONS` (and the paper's own rows, :data:`PAPER_ROWS`); the
oracle-perception controls are labelled :data:`ORACLE`. :func:`wide` lays the records out as
the printed table beside the paper's rows (:mod:`progal.reporting.reported`, labelled
:data:`REPORTED`). Everything here only reads files.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from progal.reporting import reported as R

BENCHMARK = "perturbations"
SPLIT = "evaluation"  # the final evaluation's scenes (the workflow's eval_perturbations)
NOT_EVALUATED = "not evaluated"
EVALUATED = "evaluated"
OURS = "ours"
ORACLE = "ours, oracle perception (control)"
REPORTED = "reported (paper)"
#: Bootstrap replications of :func:`seed_bootstrap` (its interval is reproducible: seed 0).
BOOT_REPS = 2000

#: The column of tab:libero-robustness each dimension of the registry fills (the paper's
#: "Noise" is the sensor dimension).
COLUMN_OF_DIMENSION: dict[str, str] = {
    "camera": "Camera",
    "robot": "Robot",
    "language": "Language",
    "light": "Light",
    "background": "Background",
    "sensor": "Noise",
    "layout": "Layout",
}
#: The two totals of ``summarise`` and their columns: ``micro`` weighs every episode alike
#: (LIBERO-Plus's Total); the mean of the dimensions weighs each dimension alike.
TOTAL_COLUMNS: dict[str, str] = {"micro": R.LIBERO_TOTAL, "mean of dimensions": "Mean of dims"}
NOMINAL_COLUMN = "Nominal"
#: The columns of our tab:libero-robustness (and of fig:libero_robustness's groups).
TABLE_COLUMNS: tuple[str, ...] = (*R.LIBERO_COLUMNS, *TOTAL_COLUMNS.values(), NOMINAL_COLUMN)
#: The Camera dimension's second, labelled mode: the GSM is given each perturbed camera's true
#: calibration (``progal eval --recalibrated``; rows under ``eval/perturbations_recalibrated``),
#: where the Camera column keeps the nominal one, as a fixed calibration would in the paper's
#: setting. Only the variants that lift detections to 3-D read a calibration
#: (``plan.EVALUATIONS["camera_recalibrated"]``); the image baselines' cell says so.
RECALIBRATED = "perturbations_recalibrated"
RECALIBRATED_COLUMN = "Camera (recalibrated)"
NOT_APPLICABLE = "not applicable: reads no camera calibration"
#: The sub-dimension (``dimension/sub``) behind each column of tab:robustness_breakdown.
BREAKDOWN_SUBS: dict[str, str] = {
    "Joint Drift": "robot/drift",
    "Joint Jitter": "robot/jitter",
    "Viewpoint Shift": "camera/viewpoint",
    "FOV Change": "camera/fov",
}
#: The outcome labels (:data:`progal.envs.tasks.OUTCOMES`, and the agent's clarify) and their
#: columns in tab:failure_modes; the paper has no clarify column.
OUTCOME_COLUMNS: dict[str, str] = {
    "grounding_fail": "Grounding Fail",
    "grasp_fail": "Grasp Fail",
    "planning_fail": "Planning Fail",
    "success": "Success Rate",
    "clarify": "Clarify",
}
#: Which printed row of each paper table a variant stands for (models.configuration's
#: VARIANT_INFO in words): the reported rows are shown beside ours, never merged into them.
PAPER_ROWS: dict[str, dict[str, str]] = {
    R.LIBERO: {"progal": R.OURS_LIBERO, "base_vla": "OpenVLA", "base_oft": "OpenVLA-OFT+"},
    R.BREAKDOWN: {"progal": R.OURS_LIBERO, "base_vla": "OpenVLA", "base_oft": "OpenVLA-OFT+"},
    R.FAILURE: {"progal": "ProGAL-VLA", "no_gac": "ProGAL (w/o L_GAC)", "base_vla": "OpenVLA"},
}

_ROW_FILE = re.compile(r"seed(\d+)\.jsonl")


# --- which variants, and their files ---------------------------------------------------------


def compared_variants(
    table: str = R.LIBERO, results_dir: str | Path | None = None, split: str = SPLIT
) -> list[str]:
    """The variants of the perturbation evaluation (``plan.EVALUATIONS``, in its order), then
    any variant standing for a row of the paper's ``table`` that the plan does not evaluate
    (tab:failure_modes' w/o L_GAC): it appears as a "not evaluated" row unless rows exist.
    The paper profile's extra variants (``plan.EXTRA``: the pixel stand-ins) are listed only
    where ``results_dir`` holds their rows, so a profile without them has no row for them."""
    from progal.evaluation.plan import EVALUATIONS, EXTRA

    planned = [
        v
        for v in EVALUATIONS[BENCHMARK]
        if v not in EXTRA or (results_dir is not None and row_dir(results_dir, v, split).is_dir())
    ]
    return planned + [v for v in PAPER_ROWS.get(table, {}) if v not in planned]


def oracle_perception(variant: str) -> bool:
    """Whether the variant perceives through the simulator's segmentation (the controls)."""
    from progal.models.configuration import VARIANTS

    if variant not in VARIANTS:
        return False
    config = VARIANTS[variant]()
    return getattr(config, "detector", None) == "oracle" or bool(getattr(config, "oracle_maps", 0))


def label(variant: str) -> str:
    return ORACLE if oracle_perception(variant) else OURS


def row_dir(
    results_dir: str | Path, variant: str, split: str = SPLIT, benchmark: str = BENCHMARK
) -> Path:
    return Path(results_dir) / "eval" / benchmark / split / variant


def row_files(
    results_dir: str | Path, variant: str, split: str = SPLIT, benchmark: str = BENCHMARK
) -> list[Path]:
    """The per-seed row files ``seed<k>.jsonl`` of a variant (timing files left out)."""
    folder = row_dir(results_dir, variant, split, benchmark)
    found = [p for p in folder.glob("seed*.jsonl") if _ROW_FILE.fullmatch(p.name)]
    return sorted(found, key=lambda p: int(_ROW_FILE.fullmatch(p.name).group(1)))


def load_rows(
    results_dir: str | Path, variant: str, split: str = SPLIT, benchmark: str = BENCHMARK
) -> list[dict]:
    """Every episode row of the variant's row files (none when there are no files);
    ``benchmark`` :data:`RECALIBRATED` reads the Camera dimension's recalibrated mode."""
    from progal.builds import one_build
    from progal.utils.io import read_jsonl

    files = row_files(results_dir, variant, split, benchmark)
    rows = [(path, i, row) for path in files for i, row in enumerate(read_jsonl(path))]
    one_build(
        {f"{path.name} row {i + 1}": row.get("data_key") for path, i, row in rows},
        f"{row_dir(results_dir, variant, split, benchmark)}",
    )
    return [row for _, _, row in rows]


def table_build(rows: Mapping[str, Sequence[dict]], what: str) -> None:
    """Refuse a perturbation table whose variants' rows (``variant -> its rows``, as
    :func:`load_rows` read them: each variant's own rows are checked there) come from two demo
    builds (:func:`progal.builds.one_build`)."""
    from progal.builds import one_build

    one_build({v: r[0].get("data_key") for v, r in rows.items() if r}, what)


def recalibrated_record(results_dir: str | Path, variant: str, split: str = SPLIT) -> dict:
    """The :data:`RECALIBRATED_COLUMN` cell of tab:libero-robustness for one variant."""
    from progal.evaluation.plan import EVALUATIONS

    rows = load_rows(results_dir, variant, split, RECALIBRATED)
    extra = {
        "levels": _levels(rows),
        "source": row_dir(".", variant, split, RECALIBRATED).as_posix(),
    }
    if variant not in EVALUATIONS["camera_recalibrated"]:
        return {
            **_record(R.LIBERO, variant, RECALIBRATED_COLUMN, None, **extra),
            "status": NOT_APPLICABLE,
        }
    cells = {e["dimension"]: e for e in summary_cells(rows)}
    return _record(R.LIBERO, variant, RECALIBRATED_COLUMN, cells.get("camera"), **extra)


def nominal_rows(results_dir: str | Path, variant: str, split: str = SPLIT) -> list[dict]:
    """The nominal rollouts' episodes of the split as rows like the benchmark's: training
    seed, suite, success, outcome, ``dimension = "nominal"`` (rollout files of another split
    are left out)."""
    from progal.envs.episode import SUITE_NAMES
    from progal.evaluation.nominal import read_suite_file

    rows = []
    for folder in sorted((Path(results_dir) / "rollouts" / variant).glob("seed*")):
        for suite in SUITE_NAMES:
            path = folder / f"{suite}.json"
            if not path.exists():
                continue
            doc = read_suite_file(path, needs=("episodes",))
            if doc.get("split") != split:
                continue
            rows += [
                {
                    "seed": int(doc["seed"]),
                    "suite": suite,
                    "dimension": "nominal",
                    "success": bool(e["success"]),
                    "outcome": e["outcome"],
                }
                for e in doc["episodes"]
            ]
    return rows


def other_variants(results_dir: str | Path, split: str = SPLIT) -> list[str]:
    """Row folders of the benchmark that no table here compares (listed, not drawn)."""
    root = Path(results_dir) / "eval" / BENCHMARK / split
    known = set(compared_variants(R.FAILURE, results_dir, split))
    return sorted(p.name for p in root.glob("*") if p.is_dir() and p.name not in known)


def table_json_check(results_dir: str | Path, variant: str, split: str = SPLIT) -> str:
    """Does ``table.json`` (the command's printed summary) agree with ``summarise`` of the row
    files now? A difference means rows were added or replaced after the table was written."""
    from progal.evaluation.evaluator import summarise
    from progal.utils.io import read_json

    path = row_dir(results_dir, variant, split) / "table.json"
    rows = load_rows(results_dir, variant, split)
    if not path.exists():
        return "no table.json" if rows else NOT_EVALUATED
    keep = ("dimension", "n", "success")
    ours = [{k: e[k] for k in keep} for e in summarise(rows)]
    theirs = [{k: e.get(k) for k in keep} for e in read_json(path)]
    return "table.json matches the rows" if ours == theirs else "table.json differs from the rows"


# --- cells -----------------------------------------------------------------------------------


def seed_bootstrap(
    counts: Mapping[int, Mapping[str, tuple[int, int]]],
    *,
    weighted: bool = True,
    reps: int = BOOT_REPS,
    seed: int = 0,
) -> tuple[float, float] | None:
    """95% percentile interval of a success rate from a stratified bootstrap over training
    seeds (rliable's ``get_interval_estimates``: each task's seeds resampled with replacement,
    independently per task).

    ``counts`` maps each training seed to ``{task: (successes, episodes)}``. The statistic is
    the mean over tasks of each task's mean per-seed rate, weighted by the tasks' episode
    counts (``weighted``: the episode-weighted micro rate when every seed has the same episodes
    per task) or equally (the mean of dimensions). ``None`` with fewer than two seeds, or when
    some seed lacks a task (a partial run): no interval is better than a wrong one.
    """
    from rliable.library import get_interval_estimates

    seeds = sorted(counts)
    tasks = sorted({t for c in counts.values() for t in c})
    if len(seeds) < 2 or not tasks or any(set(counts[s]) != set(tasks) for s in seeds):
        return None
    rates = np.array([[counts[s][t][0] / counts[s][t][1] for t in tasks] for s in seeds])
    n = np.array([sum(counts[s][t][1] for s in seeds) for t in tasks], dtype=float)
    weights = n / n.sum() if weighted else np.full(len(tasks), 1 / len(tasks))

    def statistic(x: np.ndarray) -> np.ndarray:
        return np.array([x.mean(axis=0) @ weights])

    # rliable 1.2's StratifiedBootstrap.update_indices draws its resamples from NumPy's global
    # generator (np.random.choice) and ignores ``random_state``: without a seeded global state
    # the interval changed from one call to the next (0.4847-0.5236, then 0.4861-0.5236, for
    # the same rows). The global state is seeded for the call and put back afterwards.
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():  # arch's RandomState deprecation, not ours
            warnings.simplefilter("ignore", FutureWarning)
            _, interval = get_interval_estimates(
                {"x": rates}, statistic, reps=reps, random_state=np.random.RandomState(seed)
            )
    finally:
        np.random.set_state(saved)
    low, high = interval["x"][:, 0]
    return float(low), float(high)


def across_seeds(pooled: Mapping[str, Mapping]) -> dict[str, Any]:
    """The seed-level summaries beside the pooled Wilson cells of
    :func:`progal.evaluation.nominal.pool_rollouts` (Agarwal et al. 2021's reporting, with
    rliable): ``seeds 95%``, the stratified bootstrap interval of the episode-weighted success
    over the four suites (each suite's seeds resampled; :func:`seed_bootstrap`), and ``IQM``,
    the interquartile mean of the per-(seed, suite) rates. Both ``None`` with fewer than two
    seeds or a seed missing a suite."""
    from rliable.metrics import aggregate_iqm

    from progal.utils.tables import Interval

    counts: dict[int, dict[str, tuple[int, int]]] = {}
    for suite, cell in pooled.items():
        for seed, c in cell.get("per_seed", {}).items():
            counts.setdefault(int(seed), {})[suite] = (c.successes, c.n)
    ci = seed_bootstrap(counts)
    if ci is None:
        return {"seeds 95%": None, "IQM": None}
    rates = [c[0] / c[1] for per in counts.values() for c in per.values()]
    return {"seeds 95%": Interval(*ci), "IQM": float(aggregate_iqm(rates))}


def _per_seed(rows: Iterable[dict], hit: Callable[[dict], bool]) -> dict[int, dict[str, list]]:
    counts: dict[int, dict[str, list]] = {}
    for r in rows:
        cell = counts.setdefault(int(r["seed"]), {}).setdefault(r["dimension"], [0, 0])
        cell[0] += bool(hit(r))
        cell[1] += 1
    return counts


def summary_cells(rows: Sequence[dict], key: Callable[[dict], str] | None = None) -> list[dict]:
    """``summarise`` of the rows grouped by ``key`` (default: the dimension), each entry with
    the number of training seeds behind it and the seed bootstrap (``seed_low``/``seed_high``,
    ``None`` where :func:`seed_bootstrap` gives none)."""
    from progal.evaluation.evaluator import summarise

    keyed = [
        {
            "dimension": key(r) if key else r["dimension"],
            "success": bool(r["success"]),
            "seed": r["seed"],
        }
        for r in rows
    ]
    counts = _per_seed(keyed, lambda r: r["success"])
    out = []
    for entry in summarise(keyed):
        dim = entry["dimension"]
        if dim in ("micro", "mean of dimensions"):
            tasks = {
                s: {t: c for t, c in d.items() if dim == "micro" or t != "nominal"}
                for s, d in counts.items()
            }
            ci = seed_bootstrap(tasks, weighted=dim == "micro")
        else:
            tasks = {s: {dim: d[dim]} for s, d in counts.items() if dim in d}
            ci = seed_bootstrap(tasks)
        out.append(
            {
                **entry,
                "seeds": sum(1 for d in tasks.values() if d),
                "seed_low": ci[0] if ci else None,
                "seed_high": ci[1] if ci else None,
            }
        )
    return out


def _record(table: str, variant: str, column: str, cell: dict | None, **extra: Any) -> dict:
    """One table cell as a record: who, which column, and the numbers (or "not evaluated")."""
    base = {
        "table": table,
        "variant": variant,
        "label": label(variant),
        "paper_row": PAPER_ROWS.get(table, {}).get(variant, ""),
        **extra,
        "column": column,
    }
    if cell is None:
        return {
            **base,
            "status": NOT_EVALUATED,
            "n": 0,
            "successes": None,
            "rate": None,
            "wilson_low": None,
            "wilson_high": None,
            "seeds": 0,
            "seed_low": None,
            "seed_high": None,
        }
    return {
        **base,
        "status": cell.get("status", EVALUATED),
        "n": cell["n"],
        "successes": cell["success"],
        "rate": cell["rate"],
        "wilson_low": cell["low"],
        "wilson_high": cell["high"],
        "seeds": cell["seeds"],
        "seed_low": cell["seed_low"],
        "seed_high": cell["seed_high"],
    }


def _levels(rows: Iterable[dict]) -> str:
    return ",".join(str(v) for v in sorted({int(r["level"]) for r in rows})) or "-"


# --- the tables ------------------------------------------------------------------------------


def robustness(results_dir: str | Path, split: str = SPLIT) -> list[dict]:
    """tab:libero-robustness: per compared variant, a record per dimension column, the two
    totals (status ``partial: k of 7 dimensions`` when some dimension has no rows; with one
    dimension ``summarise`` gives none: ``not computed: 1 of 7 dimensions``, no number) and the
    nominal success (from the rollouts); ``levels`` says which perturbation levels the rates
    average over."""
    out = []
    variants = compared_variants(R.LIBERO, results_dir, split)
    loaded = {v: load_rows(results_dir, v, split) for v in variants}
    table_build(loaded, f"the perturbation table of {results_dir}")
    for variant in variants:
        rows = loaded[variant]
        cells = {e["dimension"]: e for e in summary_cells(rows)}
        have = [d for d in COLUMN_OF_DIMENSION if d in cells]
        extra = {"levels": _levels(rows), "source": row_dir(".", variant, split).as_posix()}
        for dim, column in COLUMN_OF_DIMENSION.items():
            out.append(_record(R.LIBERO, variant, column, cells.get(dim), **extra))
        for total, column in TOTAL_COLUMNS.items():
            cell = cells.get(total)
            if cell is None and have:  # summarise totals two or more dimensions only
                missing = f"not computed: {len(have)} of {len(COLUMN_OF_DIMENSION)} dimensions"
                out.append({**_record(R.LIBERO, variant, column, None, **extra), "status": missing})
                continue
            if cell is not None and len(have) < len(COLUMN_OF_DIMENSION):
                cell = {
                    **cell,
                    "status": f"partial: {len(have)} of {len(COLUMN_OF_DIMENSION)} dimensions",
                }
            out.append(_record(R.LIBERO, variant, column, cell, **extra))
        nominal = summary_cells(nominal_rows(results_dir, variant, split))
        source = f"rollouts/{variant}/seed*/<suite>.json"
        out.append(
            _record(
                R.LIBERO,
                variant,
                NOMINAL_COLUMN,
                nominal[0] if nominal else None,
                levels="-",
                source=source,
            )
        )
        out.append(recalibrated_record(results_dir, variant, split))
    return out


def _sub(row: dict) -> str:
    return f"{row['dimension']}/{row['sub']}"


def breakdown(results_dir: str | Path, split: str = SPLIT) -> list[dict]:
    """tab:robustness_breakdown: per compared variant, a record per breakdown column (its one
    sub-dimension, every level evaluated)."""
    column_of = {sub: column for column, sub in BREAKDOWN_SUBS.items()}
    out = []
    for variant in compared_variants(R.BREAKDOWN, results_dir, split):
        rows = [r for r in load_rows(results_dir, variant, split) if _sub(r) in column_of]
        cells = {e["dimension"]: e for e in summary_cells(rows, key=lambda r: column_of[_sub(r)])}
        for column, sub in BREAKDOWN_SUBS.items():
            picked = [r for r in rows if _sub(r) == sub]
            out.append(
                _record(
                    R.BREAKDOWN, variant, column, cells.get(column), sub=sub, levels=_levels(picked)
                )
            )
    return out


def breakdown_levels(results_dir: str | Path, split: str = SPLIT) -> list[dict]:
    """The breakdown's sub-dimensions level by level: a record per (variant, column, level)
    that has rows (a variant without any is one "not evaluated" record per column)."""
    column_of = {sub: column for column, sub in BREAKDOWN_SUBS.items()}
    out = []
    for variant in compared_variants(R.BREAKDOWN, results_dir, split):
        rows = [r for r in load_rows(results_dir, variant, split) if _sub(r) in column_of]
        levels = sorted({int(r["level"]) for r in rows})
        for column, sub in BREAKDOWN_SUBS.items():
            if not levels:
                out.append(_record(R.BREAKDOWN, variant, column, None, sub=sub, level=None))
            for level in levels:
                picked = [r for r in rows if _sub(r) == sub and int(r["level"]) == level]
                cells = summary_cells(picked, key=lambda r: column)
                out.append(
                    _record(
                        R.BREAKDOWN,
                        variant,
                        column,
                        cells[0] if cells else None,
                        sub=sub,
                        level=level,
                    )
                )
    return out


def _outcome_cells(rows: Sequence[dict]) -> dict[str, dict]:
    """The share of each outcome label among the rows (Wilson, seed bootstrap): the labels of
    :data:`OUTCOME_COLUMNS` always, and any other label found (so the shares sum to one)."""
    from progal.evaluation.metrics import wilson

    labels = list(OUTCOME_COLUMNS) + sorted({r["outcome"] for r in rows} - set(OUTCOME_COLUMNS))
    pooled = [{**r, "dimension": "all"} for r in rows]
    cells = {}
    for outcome in labels:
        rate = wilson(sum(r["outcome"] == outcome for r in rows), len(rows))
        ci = seed_bootstrap(_per_seed(pooled, lambda r, o=outcome: r["outcome"] == o))
        cells[outcome] = {
            "n": rate.n,
            "success": rate.successes,
            "rate": rate.rate,
            "low": rate.low,
            "high": rate.high,
            "seeds": len({r["seed"] for r in rows}),
            "seed_low": ci[0] if ci else None,
            "seed_high": ci[1] if ci else None,
        }
    return cells


def failure_modes(
    results_dir: str | Path, split: str = SPLIT, by_dimension: bool = False
) -> list[dict]:
    """tab:failure_modes: per compared variant and episode set (the perturbation episodes,
    the nominal rollouts' episodes), a record per outcome label with its share of the
    episodes (``successes`` counts the episodes with that label). ``by_dimension``: the
    perturbation episodes dimension by dimension instead (a ``dimension`` field)."""
    out = []
    for variant in compared_variants(R.FAILURE, results_dir, split):
        rows = load_rows(results_dir, variant, split)
        if by_dimension:
            groups = [
                ("perturbations", d, [r for r in rows if r["dimension"] == d])
                for d in COLUMN_OF_DIMENSION
            ]
        else:
            groups = [
                ("perturbations", "all", rows),
                ("nominal", "nominal", nominal_rows(results_dir, variant, split)),
            ]
        for episodes, dimension, part in groups:
            cells = _outcome_cells(part) if part else {}
            for outcome in cells or OUTCOME_COLUMNS:
                column = OUTCOME_COLUMNS.get(outcome, outcome)
                out.append(
                    _record(
                        R.FAILURE,
                        variant,
                        column,
                        cells.get(outcome),
                        episodes=episodes,
                        dimension=dimension,
                        outcome=outcome,
                    )
                )
    return out


def suites(results_dir: str | Path, split: str = SPLIT) -> list[dict]:
    """fig:libero_robustness: per compared variant and suite, a record per dimension column,
    the suite's two totals and its nominal success (from the rollouts)."""
    from progal.envs.episode import SUITE_NAMES

    out = []
    columns = {**COLUMN_OF_DIMENSION, **TOTAL_COLUMNS, "nominal": NOMINAL_COLUMN}
    for variant in compared_variants(R.LIBERO, results_dir, split):
        rows = load_rows(results_dir, variant, split) + nominal_rows(results_dir, variant, split)
        for suite in SUITE_NAMES:
            part = [r for r in rows if r["suite"] == suite]
            perturbed = summary_cells([r for r in part if r["dimension"] != "nominal"])
            nominal = summary_cells([r for r in part if r["dimension"] == "nominal"])
            cells = {e["dimension"]: e for e in perturbed + nominal}
            for dim, column in columns.items():
                out.append(
                    _record("fig:libero_robustness", variant, column, cells.get(dim), suite=suite)
                )
    return out


# --- layout ----------------------------------------------------------------------------------


def percent(rate: float | None) -> str:
    return "-" if rate is None or rate != rate else f"{100 * rate:.1f}"


def wilson_text(record: Mapping[str, Any]) -> str:
    """``rate [low, high] k/n`` in percent (Wilson 95%), or the record's status."""
    if record["rate"] is None:  # "not evaluated", or a total that is not computed
        return record["status"]
    if record["wilson_low"] is None:  # the mean of dimensions: no binomial interval
        text = f"{percent(record['rate'])} (n={record['n']})"
    else:
        text = (
            f"{percent(record['rate'])} [{percent(record['wilson_low'])}, "
            f"{percent(record['wilson_high'])}] {record['successes']}/{record['n']}"
        )
    return text if record["status"] == EVALUATED else f"{text} ({record['status']})"


def seed_text(record: Mapping[str, Any]) -> str:
    """The seed bootstrap's interval in percent, or why there is none."""
    if record["rate"] is None:
        return record["status"]
    if record["seed_low"] is None:
        return f"{record['seeds']} seed{'s' if record['seeds'] != 1 else ''}: no bootstrap"
    return (
        f"{percent(record['rate'])} [{percent(record['seed_low'])}, "
        f"{percent(record['seed_high'])}] over {record['seeds']} seeds"
    )


def wide(
    records: Sequence[Mapping[str, Any]],
    columns: Sequence[str],
    *,
    reported_table: str | None = None,
    keys: Sequence[str] = (),
    text: Callable[[Mapping[str, Any]], str] = wilson_text,
) -> list[dict]:
    """The records as the printed table: a row per (label, variant, paper row, ``keys``...)
    with ``text(record)`` in each column, then, with ``reported_table``, each row of the
    paper's table as printed, labelled :data:`REPORTED` (columns it does not print: "-")."""
    rows: dict[tuple, dict] = {}
    for rec in records:
        ident = (rec["label"], rec["variant"], rec["paper_row"], *(rec[k] for k in keys))
        row = rows.setdefault(
            ident,
            {
                "row": rec["label"],
                "variant": rec["variant"],
                "paper row": rec["paper_row"] or "-",
                **{k: rec[k] for k in keys},
            },
        )
        row[rec["column"]] = text(rec)
    out = [{**row, **{c: row.get(c, "-") for c in columns}} for row in rows.values()]
    if reported_table:
        printed = {(r.row, r.column): r.printed for r in R.cells(reported_table)}
        for name in R.rows(reported_table):
            out.append(
                {
                    "row": REPORTED,
                    "variant": "-",
                    "paper row": name,
                    **{k: "-" for k in keys},
                    **{c: printed.get((name, c), "-") for c in columns},
                }
            )
    return out


def reported_values(table: str) -> dict[tuple[str, str], float]:
    """(paper row, column) -> the paper's value in percent, for drawing beside ours."""
    return {(r.row, r.column): r.value for r in R.cells(table)}


# --- output ----------------------------------------------------------------------------------


def evaluated_variants(records: Iterable[Mapping[str, Any]]) -> list[str]:
    """The variants with at least one evaluated cell, in the records' order."""
    seen = (r["variant"] for r in records if r["rate"] is not None)
    return list(dict.fromkeys(seen))


def output_dir(out_dir: str | Path) -> Path:
    """The notebook's output folder, made if missing."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return out


def write_table(rows: Sequence[Mapping[str, Any]], out_dir: str | Path, name: str):
    """The rows as ``<name>.csv`` and ``<name>.tex`` under ``out_dir``; returns the frame."""
    import pandas as pd

    frame = pd.DataFrame(list(rows))
    out = output_dir(out_dir)
    frame.to_csv(out / f"{name}.csv", index=False)
    frame.to_latex(out / f"{name}.tex", index=False, escape=True, float_format="%.4f")
    return frame


def save_figure(fig, out_dir: str | Path, name: str) -> None:
    """``<name>.png`` and ``<name>.pdf`` (the same PDF bytes for the same figure)."""
    out = Path(out_dir)
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=150)
    fig.savefig(out / f"{name}.pdf", metadata={"CreationDate": None})


def draw_bars(
    ax,
    records: Sequence[Mapping[str, Any]],
    columns: Sequence[str],
    reported: Mapping[str, Mapping[str, float]] | None = None,
    variants: Sequence[str] | None = None,
) -> None:
    """Grouped bars in percent: a group per column, a bar per variant (default: the evaluated
    ones; each keeps its colour ``C<i>`` across panels) with its Wilson 95% interval (a "not
    evaluated" cell draws no bar); ``reported`` maps a variant to the paper's values of its
    row (percent by column), drawn as black markers on its bar."""
    variants = list(variants or evaluated_variants(records))
    width = 0.8 / max(len(variants), 1)
    cells = {(r["variant"], r["column"]): r for r in records}
    for i, variant in enumerate(variants):
        xs, ys, err, marks = [], [], [[], []], []
        for j, column in enumerate(columns):
            rec = cells.get((variant, column))
            x = j + (i - (len(variants) - 1) / 2) * width
            if rec is not None and rec["rate"] is not None:
                low, high = rec["wilson_low"], rec["wilson_high"]
                low = rec["rate"] if low is None else low  # the mean of dimensions: no bar
                high = rec["rate"] if high is None else high
                xs.append(x)
                ys.append(100 * rec["rate"])
                err[0].append(100 * max(rec["rate"] - low, 0.0))  # Wilson's 0/n: low ~ 1e-17
                err[1].append(100 * max(high - rec["rate"], 0.0))
            value = (reported or {}).get(variant, {}).get(column)
            if value is not None:
                marks.append((x, value))
        name = variant if label(variant) == OURS else f"{variant} (oracle perception)"
        ax.bar(xs, ys, width, yerr=err, capsize=2, label=name, color=f"C{i}")
        ax.plot(xs, ys, "o", ms=3, color=f"C{i}", mec="black", mew=0.5, zorder=4)  # 0% shows
        if marks:
            ax.scatter(*zip(*marks, strict=True), marker="_", s=120, color="black", zorder=3)
    if reported:
        ax.scatter([], [], marker="_", s=120, color="black", label="reported (paper), same row")
    ax.set_xticks(range(len(columns)), columns, rotation=30, ha="right")
    ax.set_ylim(-3, 103)  # 0% stays visible
    ax.set_ylabel("success % (Wilson 95%)")


def reported_by_variant(table: str) -> dict[str, dict[str, float]]:
    """For each variant that stands for a row of the paper's ``table``: that row's values."""
    values = reported_values(table)
    return {
        v: {c: x for (row, c), x in values.items() if row == name}
        for v, name in PAPER_ROWS.get(table, {}).items()
    }
