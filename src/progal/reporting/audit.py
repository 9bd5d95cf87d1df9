"""The paper's numbers checked against each other (no result of ours is read here).

Each check is a function returning one :class:`AuditRow` (or a few): what the paper's own
numbers or definitions lead one to expect, what the paper prints, whether the two agree, and
the tolerance used. :func:`audit_table` runs every check; :func:`write_audit` writes the rows
as CSV and JSON.

Tolerances (stated here, before any check is run):

- A printed number ``x`` stands for the interval ``x +- h``, ``h`` half a unit of its last
  printed digit (:attr:`Reported.half_unit`: "4.6" -> 0.05).
- A sum of printed numbers compared with a printed total agrees when the difference is at
  most the sum of the terms' half units plus the total's (worst-case rounding).
- A mean of printed numbers: the mean of the terms' half units plus the printed total's.
- A function ``f`` of one printed number (1000 / latency): ``|f'(x)| h`` (first order), plus the
  half unit of the number it is compared with.
- Textual checks (definitions compared as written) have no tolerance (``None``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from progal.reporting import reported as R
from progal.utils.io import atomic_write_json, atomic_write_text, csv_text


@dataclass(frozen=True)
class AuditRow:
    check: str
    expected: float | str
    reported: float | str
    agrees: bool
    tolerance: float | None
    note: str = ""


def _close(expected: float, reported: float, tolerance: float) -> bool:
    return abs(expected - reported) <= tolerance + 1e-9


def _r(x: float, digits: int = 4) -> float:
    return round(float(x), digits)


# ---------------------------------------------------------------------------------------------
# CAB Total against its definition
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Term:
    """One CAB column as it enters a Total: its label, the map onto [0, 1] and its slope
    (the factor by which the column's rounding carries into the term)."""

    label: str
    f: Callable[[float], float]
    slope: float = 1.0


def _as_is(column: str) -> Term:
    return Term(column, lambda v: v)


#: The readings of "Total is the macro average of all normalized ambiguity metrics"
#: (tab:cab-ambiguity caption). ECE is printed in percent, so its normalisation is 1 - ECE/100;
#: FPR@95 is a fraction, 1 - FPR@95.
_ECE = Term("1-ECE/100", lambda v: 1 - v / 100, 0.01)
_FPR = Term("1-FPR@95", lambda v: 1 - v)
CAB_READINGS: dict[str, dict[str, Term]] = {
    # A: all seven columns, each mapped onto [0, 1] with 1 best (the evaluator's cab_total).
    "A (all 7 normalized)": {
        c: _ECE if c == "ECE" else _FPR if c == "FPR@95" else _as_is(c) for c in R.CAB_COLUMNS
    },
    # B: the six ambiguity metrics, Unambig SR (a task-success rate) left out.
    "B (6 ambiguity metrics, no Unambig SR)": {
        c: _ECE if c == "ECE" else _FPR if c == "FPR@95" else _as_is(c)
        for c in R.CAB_COLUMNS
        if c != "Unambig SR"
    },
    # C: only the five higher-is-better columns (nothing to normalise).
    "C (5 higher-is-better columns)": {
        c: _as_is(c) for c in R.CAB_COLUMNS if c not in ("ECE", "FPR@95")
    },
}


def cab_total_under(
    values: dict[str, float], half_units: dict[str, float], reading: dict[str, Term]
) -> tuple[float, float]:
    """(Total, its rounding tolerance from the terms) of one CAB row under one reading."""
    total = float(np.mean([t.f(values[c]) for c, t in reading.items()]))
    tol = float(np.mean([t.slope * half_units[c] for c, t in reading.items()]))
    return total, tol


def _cab_row(row: str) -> tuple[dict[str, float], dict[str, float], R.Reported]:
    entries = {c: R.cell(R.CAB, row, c) for c in R.CAB_COLUMNS}
    return (
        {c: e.value for c, e in entries.items()},
        {c: e.half_unit for c, e in entries.items()},
        R.cell(R.CAB, row, R.CAB_TOTAL),
    )


def check_cab_total() -> list[AuditRow]:
    """Every CAB row's Total against each reading of its definition."""
    out = []
    for name, reading in CAB_READINGS.items():
        agreeing = []
        for row in R.rows(R.CAB):
            values, halves, total = _cab_row(row)
            expected, tol = cab_total_under(values, halves, reading)
            tol += total.half_unit
            ok = _close(expected, total.value, tol)
            agreeing += [row] if ok else []
            out.append(
                AuditRow(
                    f"CAB Total, {row}, reading {name}",
                    _r(expected),
                    total.value,
                    ok,
                    _r(tol, 5),
                    f"mean of {', '.join(t.label for t in reading.values())} "
                    f"(tab:cab-ambiguity, line {total.line})",
                )
            )
        out.append(
            AuditRow(
                f"CAB Total, every row, reading {name}",
                f"{len(R.rows(R.CAB))} rows agree",
                f"{len(agreeing)} agree: {', '.join(agreeing) or 'none'}",
                len(agreeing) == len(R.rows(R.CAB)),
                None,
                "",
            )
        )
    return out


def check_cab_total_any_reading() -> AuditRow:
    """Does any mean of any subset of the columns (each either normalised or as printed)
    reproduce all four Totals? An exhaustive search, to show that no reading was missed."""
    rows = R.rows(R.CAB)
    options: dict[str, list[Term]] = {c: [_as_is(c)] for c in R.CAB_COLUMNS}
    options["ECE"] = [_ECE, Term("ECE/100", lambda v: v / 100, 0.01)]
    options["FPR@95"] = [_FPR, _as_is("FPR@95")]
    best: list[tuple[int, str]] = []
    n_readings = 0
    for k in range(1, len(R.CAB_COLUMNS) + 1):
        for subset in itertools.combinations(R.CAB_COLUMNS, k):
            for choice in itertools.product(*(options[c] for c in subset)):
                reading = dict(zip(subset, choice, strict=True))
                n_readings += 1
                hits = 0
                for row in rows:
                    values, halves, total = _cab_row(row)
                    expected, tol = cab_total_under(values, halves, reading)
                    hits += _close(expected, total.value, tol + total.half_unit)
                best.append((hits, ", ".join(t.label for t in choice)))
    top = max(h for h, _ in best)
    winners = sorted(label for h, label in best if h == top)
    return AuditRow(
        "CAB Total, any subset of columns, each normalized or raw",
        f"some reading reproduces all {len(rows)} rows",
        f"best: {top} of {len(rows)} rows",
        top == len(rows),
        None,
        f"{n_readings} readings searched; best ({top}/{len(rows)} rows): "
        + "; ".join(f"mean({w})" for w in winners[:5]),
    )


# ---------------------------------------------------------------------------------------------
# Latency
# ---------------------------------------------------------------------------------------------


def _latency(stat: str, column: str) -> R.Reported:
    where = "text" if stat.startswith("text") else "caption" if column == "FPS" else "table"
    return R.cell(R.LATENCY, stat, column, where)


def check_latency_sum(stat: str = "mean") -> AuditRow:
    """Sum of the four component means (or SDs) against the printed total."""
    parts = [_latency(stat, c) for c in R.LATENCY_COMPONENTS]
    total = _latency(stat, R.LATENCY_TOTAL)
    expected = sum(p.value for p in parts)
    tol = sum(p.half_unit for p in parts) + total.half_unit
    note = "components Detector + GSM + SACA + pi_fast (tab:latency-singlecol)"
    if stat == "sd":
        cv = [_latency("sd", c).value / _latency("mean", c).value for c in R.LATENCY_COMPONENTS]
        note += (
            "; SDs add only when the components are perfectly correlated; every component's "
            f"SD / mean lies in [{min(cv):.3f}, {max(cv):.3f}], as if one per-step factor "
            "scaled them all"
        )
    return AuditRow(
        f"latency: sum of component {stat}s = Total {stat}",
        _r(expected),
        total.value,
        _close(expected, total.value, tol),
        _r(tol),
        note,
    )


def check_latency_sd_independent() -> AuditRow:
    """Root-sum-square of the component SDs (independent components) against the total SD."""
    parts = [_latency("sd", c) for c in R.LATENCY_COMPONENTS]
    total = _latency("sd", R.LATENCY_TOTAL)
    expected = math.sqrt(sum(p.value**2 for p in parts))
    tol = sum(p.value * p.half_unit for p in parts) / expected + total.half_unit
    return AuditRow(
        "latency: total SD if components were independent (root sum of squares)",
        _r(expected),
        total.value,
        _close(expected, total.value, tol),
        _r(tol),
        "SD of a sum of uncorrelated parts; the printed total equals the linear sum instead",
    )


def _fps_check(check: str, mean: R.Reported, fps: R.Reported, note: str) -> AuditRow:
    expected = 1000.0 / mean.value
    tol = 1000.0 / mean.value**2 * mean.half_unit + fps.half_unit
    return AuditRow(check, _r(expected), fps.value, _close(expected, fps.value, tol), _r(tol), note)


def check_latency_fps() -> list[AuditRow]:
    """Both FPS figures against 1000 / mean latency, and the text's total against the table's."""
    table_mean, table_sd = _latency("mean", "Total"), _latency("sd", "Total")
    text_mean, text_sd = _latency("text mean", "Total"), _latency("text sd", "Total")
    caption_fps, text_fps = _latency("throughput", "FPS"), _latency("text throughput", "FPS")
    ratio = f"text / table = {text_mean.value / table_mean.value:.3f} (mean), "
    ratio += f"{text_sd.value / table_sd.value:.3f} (SD)"
    return [
        _fps_check(
            "latency: caption FPS = 1000 / table Total mean",
            table_mean,
            caption_fps,
            f"caption (line {caption_fps.line}) vs table Total (line {table_mean.line}); "
            f"10.31 FPS is 1000/{1000 / caption_fps.value:.1f} ms",
        ),
        _fps_check(
            "latency: text FPS = 1000 / text total mean",
            text_mean,
            text_fps,
            f"results text, line {text_fps.line}",
        ),
        AuditRow(
            "latency: text total mean = table Total mean",
            table_mean.value,
            text_mean.value,
            _close(table_mean.value, text_mean.value, table_mean.half_unit + text_mean.half_unit),
            table_mean.half_unit + text_mean.half_unit,
            f"text line {text_mean.line} says 'approx. 107.5 +- 66.0 ms'; {ratio}",
        ),
        AuditRow(
            "latency: text total SD = table Total SD",
            table_sd.value,
            text_sd.value,
            _close(table_sd.value, text_sd.value, table_sd.half_unit + text_sd.half_unit),
            table_sd.half_unit + text_sd.half_unit,
            "",
        ),
        AuditRow(
            "latency: caption FPS = text FPS",
            caption_fps.value,
            text_fps.value,
            _close(caption_fps.value, text_fps.value, caption_fps.half_unit + text_fps.half_unit),
            caption_fps.half_unit + text_fps.half_unit,
            f"they differ by {caption_fps.value - text_fps.value:.2f} FPS",
        ),
    ]


# ---------------------------------------------------------------------------------------------
# Robustness: breakdown vs columns, total vs dimensions
# ---------------------------------------------------------------------------------------------


def check_breakdown() -> list[AuditRow]:
    """Each Robot / Camera cell against its two sub-dimensions in tab:robustness_breakdown.

    If a column is a weighted average of its sub-dimensions alone, it lies between them
    (bound check, any weights); with equal weights it is their mean (mean check).
    """
    out = []
    for row in R.rows(R.BREAKDOWN):
        for parent in dict.fromkeys(R.BREAKDOWN_PARENT.values()):
            subs = [
                R.cell(R.BREAKDOWN, row, c) for c, p in R.BREAKDOWN_PARENT.items() if p == parent
            ]
            top = R.cell(R.LIBERO, row, parent)
            mean = float(np.mean([s.value for s in subs]))
            tol = float(np.mean([s.half_unit for s in subs])) + top.half_unit
            names = " and ".join(s.column for s in subs)
            out.append(
                AuditRow(
                    f"breakdown: {row} {parent} = mean of {names}",
                    _r(mean),
                    top.value,
                    _close(mean, top.value, tol),
                    _r(tol),
                    f"tab:libero-robustness line {top.line}, tab:robustness_breakdown line "
                    f"{subs[0].line}",
                )
            )
            lo, hi = min(s.value for s in subs), max(s.value for s in subs)
            bound_tol = max(s.half_unit for s in subs) + top.half_unit
            out.append(
                AuditRow(
                    f"breakdown: {row} {parent} within [{names}]",
                    f"[{lo}, {hi}]",
                    top.value,
                    lo - bound_tol <= top.value <= hi + bound_tol,
                    bound_tol,
                    "any weighted average of the sub-dimensions lies between them; outside "
                    "means the column has other sub-dimensions or another protocol",
                )
            )
    return out


def _libero_matrix() -> tuple[list[str], np.ndarray, np.ndarray]:
    rows = R.rows(R.LIBERO)
    x = np.array([[R.value(R.LIBERO, r, c) for c in R.LIBERO_COLUMNS] for r in rows])
    t = np.array([R.value(R.LIBERO, r, R.LIBERO_TOTAL) for r in rows])
    return rows, x, t


def check_libero_total_mean() -> list[AuditRow]:
    """Each row's Total against the plain mean of its seven dimensions."""
    rows, x, t = _libero_matrix()
    tol = 0.05 + 0.05  # mean of seven 1-decimal cells (0.05) + the printed total (0.05)
    out, agreeing = [], []
    for row, xs, total in zip(rows, x, t, strict=True):
        ok = _close(float(xs.mean()), float(total), tol)
        agreeing += [row] if ok else []
        out.append(
            AuditRow(
                f"LIBERO-Plus Total, {row} = mean of the 7 dimensions",
                _r(xs.mean()),
                float(total),
                ok,
                tol,
                "",
            )
        )
    out.append(
        AuditRow(
            "LIBERO-Plus Total = mean of the 7 dimensions, every row",
            f"{len(rows)} rows agree",
            f"{len(agreeing)} agree: {', '.join(agreeing) or 'none'}",
            len(agreeing) == len(rows),
            tol,
            "",
        )
    )
    return out


def check_libero_total_micro() -> AuditRow:
    """Totals as one micro average: one set of per-dimension episode shares, the same for every
    row (the benchmark's episode counts), fitted by non-negative least squares summing to 1."""
    from scipy.optimize import nnls

    rows, x, t = _libero_matrix()
    big = 1e3  # weight of the sum-to-one row
    w, _ = nnls(np.vstack([x, big * np.ones(x.shape[1])]), np.append(t, big))
    resid = x @ w - t
    tol = 0.05 + 0.05
    worst = int(np.argmax(np.abs(resid)))
    shares = ", ".join(f"{c} {s:.3f}" for c, s in zip(R.LIBERO_COLUMNS, w, strict=True))
    return AuditRow(
        "LIBERO-Plus Total = one micro average (common episode shares) for every row",
        f"max |residual| <= {tol}",
        f"max |residual| {abs(resid[worst]):.2f} ({rows[worst]})",
        bool(np.all(np.abs(resid) <= tol + 1e-9)),
        tol,
        f"best shares: {shares}; rows within tolerance: "
        + ", ".join(r for r, e in zip(rows, resid, strict=True) if abs(e) <= tol),
    )


def check_best_columns() -> list[AuditRow]:
    """Bold marks against the column best, and 'best score in six of eight columns'."""
    out = []
    for table, cols in [
        (R.LIBERO, (*R.LIBERO_COLUMNS, R.LIBERO_TOTAL)),
        (R.CAB, (*R.CAB_COLUMNS, R.CAB_TOTAL)),
        (R.CORE, (*R.RETRIEVAL_COLUMNS, *R.LI_COLUMNS)),
        (R.BREAKDOWN, R.BREAKDOWN_COLUMNS),
        (R.FAILURE, R.FAILURE_COLUMNS),
    ]:
        wrong = []
        for c in cols:
            entries = [R.cell(table, r, c) for r in R.rows(table)]
            lower = (
                (table == R.CAB and R.CAB_DIRECTION[c] < 0)
                or c in R.LI_COLUMNS
                or (table == R.FAILURE and c != "Success Rate")
            )
            best = (min if lower else max)(e.value for e in entries)
            bold = {e.row for e in entries if e.bold}
            argbest = {e.row for e in entries if e.value == best}
            if bold != argbest:
                wrong.append(f"{c}: bold {sorted(bold)} best {sorted(argbest)}")
        out.append(
            AuditRow(
                f"bold marks = column best ({table})",
                "bold on the best cell of every column",
                "; ".join(wrong) or "as expected",
                not wrong,
                None,
                "lower is better for ECE, FPR@95, language ignorance and failure rates",
            )
        )
    claim = R.cell(R.LIBERO, R.OURS_LIBERO, "columns with the best score", "text")
    cols = (*R.LIBERO_COLUMNS, R.LIBERO_TOTAL)
    top = {c: max(R.value(R.LIBERO, r, c) for r in R.rows(R.LIBERO)) for c in cols}
    best = [c for c in cols if R.value(R.LIBERO, R.OURS_LIBERO, c) >= top[c]]
    out.append(
        AuditRow(
            "LIBERO-Plus: ProGAL-VLA best in 'six of eight columns'",
            f"{len(best)} ({', '.join(best)})",
            claim.value,
            len(best) == claim.value,
            0.0,
            f"results text, line {claim.line}",
        )
    )
    out.append(
        AuditRow(
            "LIBERO-Plus caption: bottom row reports 'absolute gains over the base OpenVLA'",
            "a gain printed beside each ProGAL-VLA cell",
            "the row prints the 8 scores only",
            False,
            None,
            "caption, line 375; row, line 392",
        )
    )
    return out


# ---------------------------------------------------------------------------------------------
# Language ignorance, retrieval, ablations
# ---------------------------------------------------------------------------------------------


def _ratio_interval(num: R.Reported, den: R.Reported) -> tuple[float, float]:
    return (
        (num.value - num.half_unit) / (den.value + den.half_unit),
        (num.value + num.half_unit) / (den.value - den.half_unit),
    )


def check_li_factor() -> list[AuditRow]:
    """'reduces language ignorance by 3x-4x' against OpenVLA / ProGAL per instruction type."""
    lo_claim = R.cell(R.CORE, "OpenVLA / ProGAL (Ours)", "LI reduction factor (low)", "abstract")
    hi_claim = R.cell(R.CORE, "OpenVLA / ProGAL (Ours)", "LI reduction factor (high)", "abstract")
    out = []
    for c in R.LI_COLUMNS:
        base, ours = R.cell(R.CORE, "OpenVLA", c), R.cell(R.CORE, R.OURS_CORE, c)
        lo, hi = _ratio_interval(base, ours)
        ok = lo <= hi_claim.value and hi >= lo_claim.value
        out.append(
            AuditRow(
                f"language ignorance: OpenVLA / ProGAL ({c}) within 3x-4x",
                f"[{lo_claim.value:g}, {hi_claim.value:g}]",
                _r(base.value / ours.value, 2),
                ok,
                None,
                f"{base.printed} / {ours.printed}; with rounding the ratio lies in "
                f"[{lo:.2f}, {hi:.2f}] (abstract line {lo_claim.line}, table line {ours.line})",
            )
        )
    for row in ("ProGAL (w/o L_GAC)", "ProGAL (L -> pi_fast)"):
        ratios = [R.value(R.CORE, row, c) / R.value(R.CORE, R.OURS_CORE, c) for c in R.LI_COLUMNS]
        out.append(
            AuditRow(
                f"language ignorance: {row} / ProGAL, per type (context for 3x-4x)",
                "[3, 4] if the factor were against the ablations",
                ", ".join(f"{r:.2f}" for r in ratios),
                all(3 - 1e-9 <= r <= 4 + 1e-9 for r in ratios),
                None,
                "the abstract does not name the baseline; the intro (line 59) neither",
            )
        )
    return out


def check_retrieval_monotone() -> AuditRow:
    """Recall@1 cannot grow with the candidate set (at equal quality), and R@5 >= R@1."""
    bad = []
    for row in R.rows(R.CORE):
        r1 = [R.value(R.CORE, row, c) for c in ("N=8 R@1", "N=16 R@1", "N=32 R@1")]
        if not (r1[0] >= r1[1] >= r1[2]) or R.value(R.CORE, row, "N=8 R@5") < r1[0]:
            bad.append(row)
    return AuditRow(
        "retrieval: R@1 non-increasing in N, R@5 >= R@1 (every row)",
        "holds",
        "fails for " + ", ".join(bad) if bad else "holds",
        not bad,
        None,
        "",
    )


def check_retrieval_vs_memory() -> AuditRow:
    n_max = R.cell(R.HYPER, "Graph Memory Size", "N_max")
    return AuditRow(
        "retrieval N=32 candidates vs GSM memory capacity N_max",
        f"N <= {n_max.printed} (SACA attends over the entities in memory)",
        "N = 8, 16, 32",
        False,
        None,
        f"N_max=16 (hyperparameter table, line {n_max.line}); N=32 R@1 (tab core, line 451) "
        "needs 32 candidates, so it cannot be SACA over the memory as specified",
    )


def check_ablations_between() -> list[AuditRow]:
    """'both ablations landing between the extremes' (retrieval and language ignorance)."""
    out = []
    for cols, what in ((R.RETRIEVAL_COLUMNS, "retrieval"), (R.LI_COLUMNS, "language ignorance")):
        bad = []
        for row in ("ProGAL (w/o L_GAC)", "ProGAL (L -> pi_fast)"):
            for c in cols:
                a, b = R.value(R.CORE, "OpenVLA", c), R.value(R.CORE, R.OURS_CORE, c)
                if not min(a, b) <= R.value(R.CORE, row, c) <= max(a, b):
                    bad.append(f"{row} {c}")
        out.append(
            AuditRow(
                f"{what}: both ablations between OpenVLA and ProGAL (every column)",
                "holds",
                ", ".join(bad) or "holds",
                not bad,
                None,
                "results text, lines 491 and 493",
            )
        )
    return out


def check_cab_surpasses() -> AuditRow:
    """'ProGAL-VLA surpasses both OpenVLA and the no-L_GAC variant across all metrics'."""
    bad = []
    for c in (*R.CAB_COLUMNS, R.CAB_TOTAL):
        ours = R.value(R.CAB, R.OURS_CAB, c) * R.CAB_DIRECTION[c]
        for row in ("OpenVLA", "ProGAL (w/o L_GAC)"):
            if not ours > R.value(R.CAB, row, c) * R.CAB_DIRECTION[c]:
                bad.append(f"{row} {c}")
    return AuditRow(
        "CAB: ProGAL-VLA better than OpenVLA and w/o L_GAC on every metric",
        "holds",
        ", ".join(bad) or "holds",
        not bad,
        None,
        "results text, line 488",
    )


def check_ablations_reported() -> AuditRow:
    """The ablations of the ablation section against the rows the tables print."""
    rows = {t: set(R.rows(t)) for t in (R.LIBERO, R.CAB, R.CORE, R.BREAKDOWN, R.FAILURE)}
    described = {
        "w/o pi_slow": "ProGAL (w/o pi_slow)",
        "w/o GSM": "ProGAL (w/o GSM)",
        "w/o L_GAC": "ProGAL (w/o L_GAC)",
        "non-LLM template extractor": "ProGAL (template extractor)",
    }
    found = {k: sorted(t for t, rs in rows.items() if v in rs) for k, v in described.items()}
    missing = [k for k, v in found.items() if not v]
    return AuditRow(
        "ablations described (section 5.3) have rows in the tables",
        "each described ablation in some table",
        "; ".join(f"{k}: {', '.join(v) or 'no table'}" for k, v in found.items()),
        not missing,
        None,
        "line 353 says most gains remain with a non-LLM template extractor, line 371 that the "
        "full model outperforms all ablations 'across LIBERO-Plus, robustness tests, and CAB'; "
        "tab:libero-robustness has no ablation row",
    )


# ---------------------------------------------------------------------------------------------
# Definitions compared as written
# ---------------------------------------------------------------------------------------------


def check_pi_fast_inputs() -> AuditRow:
    return AuditRow(
        "pi_fast inputs: section 3, Assumption 1 and the supplement",
        "one definition",
        "three",
        False,
        None,
        "(1) section 3 (lines 120-122, 186): 'a_t ~ pi_fast(g_t, O_t, q_t)'; "
        "(2) Assumption 1 (line 193): 'a_t indep. of (L, O_t, M_{t-1}) given (g_t, q_t)', so "
        "the action may not depend on O_t beyond g_t, while Prop. 1 and the supplement's "
        "bottleneck (lines 857, 1243) condition on O_t: 'a_t indep. of L given (g_t, O_t, q_t)'; "
        "(3) supplement, verified goal conditioning (lines 1279-1284): 'x_t = h(g_t), "
        "a_t ~ pi_fast(x_t)', g_t alone",
    )


def check_g_t_definition() -> AuditRow:
    return AuditRow(
        "g_t: soft SACA attention (section 3) vs one selected entity (supplement)",
        "one definition",
        "two",
        False,
        None,
        "section 3 (line 114): 'g_t = Softmax(QK^T / sqrt d) V', a mixture over entities whose "
        "entropy is the ambiguity signal; supplement (lines 1235, 1307): "
        "'g_t in {e^(1), ..., e^(K_t)}', 'g_t = argmax_{e in Gamma(s_t)} conf(e)'; line 1277 "
        "says g_t is 'produced by the GSM'",
    )


def check_template_resolution_vs_clarify() -> list[AuditRow]:
    return [
        AuditRow(
            "template resolution (supplement) vs CAB's clarify rule",
            ">= 2 matching entities -> [CLARIFY]",
            ">= 2 matching entities -> act on argmax conf(e)",
            False,
            None,
            "tab:cab-stats (lines 337-342): ambiguous = attributes dropped until >= 2 entities "
            "match, success = 'clarify issued before pick'; supplement (lines 1302-1307): "
            "'If multiple entities satisfy the template, ... the entity with largest detection "
            "confidence is used'. Compatible only if the entropy gate (line 344) runs before "
            "resolution, which the paper does not say",
        ),
        AuditRow(
            "template resolution tie-break, as worded",
            "one rule",
            "'nearest-in-view' and 'largest detection confidence'",
            False,
            None,
            "supplement, lines 1302-1303: the two are different rules",
        ),
    ]


def check_planner_frequency() -> AuditRow:
    return AuditRow(
        "pi_slow invocation frequency",
        "one statement",
        "three",
        False,
        None,
        "section 5.1 (line 285): 'invoked only once per episode'; hyperparameter table "
        "(line 1109): 'Once per episode (or when grounding fails)'; section 3 and the "
        "supplement (lines 90, 1227): 's_t = pi_slow(L, O_t, M_{t-1})' 'at each timestep t'",
    )


def check_duplicate_label() -> AuditRow:
    return AuditRow(
        "LaTeX label sec:results defined once",
        "1 definition",
        "2 definitions (lines 478 and 1137)",
        False,
        None,
        "'Sec. results' references (lines 177, 207, 232) resolve to one of them only",
    )


# ---------------------------------------------------------------------------------------------
# CAB statistics, failure modes, text vs tables
# ---------------------------------------------------------------------------------------------


def _stat(row: str, column: str) -> R.Reported:
    return R.cell(R.CAB_STATS, row, column)


def check_cab_stats() -> list[AuditRow]:
    scenes = [_stat("Scenes", s) for s in ("train", "val", "test")]
    n_scenes = int(sum(s.value for s in scenes))
    total = _stat("Instructions", "total")
    unamb, amb = _stat("Unambig / Ambig", "unambiguous"), _stat("Unambig / Ambig", "ambiguous")
    lo, mean, hi = (_stat("Objects per scene", c) for c in ("min", "mean", "max"))
    per_scene = total.value / n_scenes
    # integer object totals over the scenes that round to the printed mean
    sums = [
        n
        for n in range(int(lo.value) * n_scenes, int(hi.value) * n_scenes + 1)
        if abs(n / n_scenes - mean.value) <= mean.half_unit + 1e-9
    ]
    colors, cshare = _stat("Attributes", "colors"), _stat("Attributes", "color share")
    sizes, sshare = _stat("Attributes", "sizes"), _stat("Attributes", "size share")
    return [
        AuditRow(
            "CAB: instructions = scenes x instructions per scene (integer)",
            f"{n_scenes} scenes x integer",
            f"{total.value:g} = {n_scenes} x {per_scene:g}",
            per_scene.is_integer(),
            0.0,
            f"32 + 8 + 8 scenes; if uniform, the test split holds "
            f"{int(scenes[2].value * per_scene)} instructions (the paper does not say)",
        ),
        AuditRow(
            "CAB: unambiguous + ambiguous = total, 50/50",
            total.value,
            unamb.value + amb.value,
            unamb.value + amb.value == total.value and unamb.value == amb.value,
            0.0,
            "tab:cab-stats lines 333, 335",
        ),
        AuditRow(
            "CAB: mean objects per scene within [min, max] and reachable over the scenes",
            f"[{lo.value:g}, {hi.value:g}], n x {n_scenes} integer",
            mean.value,
            lo.value <= mean.value <= hi.value and bool(sums),
            mean.half_unit,
            f"object totals over {n_scenes} scenes that round to {mean.printed}: "
            f"{sums[0]}-{sums[-1]}"
            if sums
            else "no integer total rounds to the mean",
        ),
        AuditRow(
            "CAB: attribute shares sum to 100% (colors, sizes)",
            "100, 100",
            f"{colors.value * cshare.value:g}, {sizes.value * sshare.value:g}",
            colors.value * cshare.value == 100 and sizes.value * sshare.value == 100,
            None,
            "shares are printed as approximate",
        ),
        AuditRow(
            "CAB: ambiguity rule satisfiable in every scene (min objects >= 2)",
            f">= {_stat('Ambiguity rule', 'min matching entities').value:g}",
            lo.value,
            lo.value >= _stat("Ambiguity rule", "min matching entities").value,
            None,
            "",
        ),
    ]


def check_failure_sums() -> list[AuditRow]:
    out = []
    for row in R.rows(R.FAILURE):
        entries = [R.cell(R.FAILURE, row, c) for c in R.FAILURE_COLUMNS]
        s = sum(e.value for e in entries)
        tol = sum(e.half_unit for e in entries)
        out.append(
            AuditRow(
                f"failure modes: {row} fails + success = 100%",
                100.0,
                _r(s, 2),
                _close(100.0, s, tol),
                _r(tol),
                "'percentages of total episodes' (caption, line 1210)",
            )
        )
    return out


def check_text_quotes() -> list[AuditRow]:
    """Every number the abstract and text quote against the table cell it quotes."""
    bad, n = [], 0
    for q in (r for r in R.ALL if r.where in ("text", "abstract")):
        try:
            table_cell = R.cell(q.table, q.row, q.column)
        except KeyError:
            continue  # a claim in words, checked elsewhere
        n += 1
        if q.value != table_cell.value:
            bad.append(
                AuditRow(
                    f"text quote, line {q.line}: {q.table} {q.row} {q.column}",
                    table_cell.value,
                    q.value,
                    False,
                    0.0,
                    f"table line {table_cell.line}",
                )
            )
    summary = AuditRow(
        "numbers quoted in the abstract and text = their table cells",
        f"{n} equal",
        f"{n - len(bad)} equal",
        not bad,
        0.0,
        "abstract's robot baseline (30.3) is OpenVLA-OFT+, not the base OpenVLA (3.5)",
    )
    return [summary, *bad]


CHECKS: tuple[Callable[[], AuditRow | list[AuditRow]], ...] = (
    check_cab_total,
    check_cab_total_any_reading,
    lambda: check_latency_sum("mean"),
    lambda: check_latency_sum("sd"),
    check_latency_sd_independent,
    check_latency_fps,
    check_breakdown,
    check_libero_total_mean,
    check_libero_total_micro,
    check_best_columns,
    check_li_factor,
    check_retrieval_monotone,
    check_retrieval_vs_memory,
    check_ablations_between,
    check_cab_surpasses,
    check_ablations_reported,
    check_pi_fast_inputs,
    check_g_t_definition,
    check_template_resolution_vs_clarify,
    check_planner_frequency,
    check_duplicate_label,
    check_cab_stats,
    check_failure_sums,
    check_text_quotes,
)


Check = Callable[[], AuditRow | list[AuditRow]]


def audit_table(checks: Iterable[Check] = CHECKS) -> list[AuditRow]:
    """Run every check; one row per comparison."""
    out: list[AuditRow] = []
    for check in checks:
        result = check()
        out.extend(result if isinstance(result, list) else [result])
    return out


FIELDS = ("check", "expected", "reported", "agrees", "tolerance", "note")


def to_csv(rows: Sequence[AuditRow]) -> str:
    return csv_text((asdict(row) for row in rows), FIELDS)


def write_audit(out_dir: str | Path, rows: Sequence[AuditRow] | None = None) -> tuple[Path, Path]:
    """Write ``audit.csv`` and ``audit.json`` under ``out_dir``; return their paths."""
    rows = audit_table() if rows is None else rows
    out_dir = Path(out_dir)
    csv_path = atomic_write_text(out_dir / "audit.csv", to_csv(rows))
    json_path = atomic_write_json(
        out_dir / "audit.json",
        {
            "status": "the paper's reported numbers checked against each other",
            "n_checks": len(rows),
            "n_disagree": sum(not r.agrees for r in rows),
            "rows": [asdict(r) for r in rows],
        },
    )
    return csv_path, json_path
