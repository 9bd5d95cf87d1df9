"""Each quantitative claim of the abstract and the results, and the rule that judges ours.

A :class:`Claim` is one comparison the paper makes (ProGAL-VLA against a baseline or an
ablation, on one metric), or one absolute level it reports for ProGAL-VLA, with the paper's
value computed from its reported cells (:mod:`progal.reporting.reported`), never retyped. Our
numbers come in from outside (:func:`claims_table` takes a mapping ``claim id -> Ours``:
value, interval and, for a comparison, the reference model's nominal success); a claim
without one is "not testable here".

The verdict rule is fixed here (issue 42), before any of our numbers are read. In order:

1. *not testable here*: the claim is marked untestable (latency measured on other
   hardware), or we have no value or no interval.
2. *not testable: the baseline fails nominally*: the comparison's reference is a model
   whose nominal success (final rollouts, every suite and seed pooled) is below
   :data:`NOMINAL_FLOOR` (half). Beating a policy that does not do the task says nothing
   about the paper's comparison, whatever the interval. Levels and the chance reference have
   no reference model; a reference whose nominal success is unknown is not gated.
3. **difference** and **ratio** claims (the effect is ``ours - reference``, for ratios
   ``log(ratio)``, so "half" and "twice" the effect are on the log scale):

   - *replicates*: our interval excludes zero and holds the paper's value, or it excludes
     zero and our effect has the paper's sign and lies within [:data:`REPLICATE_FRACTION`,
     :data:`EXCEED_FACTOR`] times the paper's;
   - *exceeds*: the paper's sign, interval excluding zero and the paper's value, and our
     effect more than :data:`EXCEED_FACTOR` (twice) the paper's: not a replication;
   - *direction only*: the paper's sign, interval excluding zero, effect below half;
   - *inconclusive at this n*: our interval holds both zero and the paper's value: the data
     cannot tell the paper's effect from none;
   - *does not replicate*: the opposite sign with an interval excluding zero, or an interval
     that holds zero but excludes the paper's value (an effect as large as the paper's is
     ruled out).

   **direction** claims (the paper prints no number, ``fig:success_LI``): *replicates* when
   our interval excludes zero on the paper's side, *does not replicate* when it excludes
   zero on the other side, *inconclusive at this n* when it holds zero.
4. **non-inferiority** claims ("without harming unambiguous success"): *replicates* when
   our interval's lower end is above ``-margin`` (:data:`NON_INFERIORITY_MARGIN`, in the
   metric's unit), *does not replicate* when its upper end is below ``-margin``,
   *inconclusive at this n* otherwise.
5. **level** claims (an absolute number the paper reports for ProGAL-VLA: Total 85.5,
   AUROC, Lambda, Recall@1): *replicates* when our interval holds the paper's value,
   *exceeds* when the whole interval lies on the metric's better side of it, *does not
   replicate* when it lies on the worse side.

One interval per comparison: every verdict on a claim's comparison, in the claims table or
beside another table (the Lambda ordering of ``50_theory``), is :func:`decide` on the same
value and interval (:func:`progal.reporting.ours.claim_value`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

from progal.reporting import reported as R
from progal.utils.io import atomic_write_json, atomic_write_text, csv_text

Kind = Literal["difference", "ratio", "non_inferiority", "direction", "level"]
Verdict = Literal[
    "replicates",
    "exceeds",
    "direction only",
    "inconclusive at this n",
    "does not replicate",
    "not testable: the baseline fails nominally",
    "not testable here",
]
BASELINE_FAILS: Verdict = "not testable: the baseline fails nominally"
VERDICTS: tuple[Verdict, ...] = (
    "replicates",
    "exceeds",
    "direction only",
    "inconclusive at this n",
    "does not replicate",
    BASELINE_FAILS,
    "not testable here",
)
#: The claims' groups, for the tally: comparisons within ProGAL (its ablations, conditioning
#: variants, chance), comparisons with the baselines, and ProGAL-VLA's absolute levels.
GROUPS = ("within ProGAL", "against baselines", "absolute level")
#: The paper's baseline rows (every other reference is a ProGAL variant or chance).
BASELINE_ROWS = ("OpenVLA", "OpenVLA-OFT+")

#: Our effect must reach this fraction of the paper's (same sign, interval excluding zero).
REPLICATE_FRACTION = 0.5
#: Beyond this multiple of the paper's effect (interval excluding the paper's value) a
#: result "exceeds" the paper's rather than replicating it.
EXCEED_FACTOR = 2.0
#: A reference model with nominal success below this fraction fails nominally: no comparison
#: against it is testable.
NOMINAL_FLOOR = 0.5
#: Largest harm still "not harming", for non-inferiority claims on a [0, 1] success rate.
NON_INFERIORITY_MARGIN = 0.05


@dataclass(frozen=True)
class Claim:
    id: str
    source: str  # where the paper makes the claim (abstract / section, LaTeX line)
    text: str  # short quote
    table: str
    metric: str
    subject: str  # the row whose advantage is claimed (ProGAL-VLA)
    reference: str  # the row it is compared with
    paper_value: float | None  # the paper's effect: difference, ratio, or None (direction)
    kind: Kind = "difference"
    direction: int = 1  # +1: the claim says subject > reference; -1: subject < reference
    unit: str = ""
    testable: bool = True
    margin: float = NON_INFERIORITY_MARGIN
    note: str = ""
    stated: str = ""  # the comparison in words, where the generic wording does not fit

    @property
    def group(self) -> str:
        """One of :data:`GROUPS`."""
        if self.kind == "level":
            return "absolute level"
        return "against baselines" if self.reference in BASELINE_ROWS else "within ProGAL"

    @property
    def comparison(self) -> str:
        if self.stated:
            return self.stated
        sign = ">" if self.direction > 0 else "<"
        if self.kind == "level":
            unit = f" {self.unit}" if self.unit else ""
            return f"{self.subject} {self.metric} = {self.paper_value:g}{unit} (the paper's)"
        if self.kind == "direction":
            return f"{self.subject} {sign} {self.reference} on {self.metric}"
        if self.kind == "non_inferiority":
            return (
                f"{self.subject} >= {self.reference} - {self.margin:g} on {self.metric} "
                f"(paper: {self.paper_value:+g})"
            )
        if self.kind == "ratio":
            return f"{self.reference} / {self.subject} on {self.metric} = {self.paper_value:.2f}x"
        return (
            f"{self.subject} {sign} {self.reference} on {self.metric} by "
            f"{abs(self.paper_value or 0):.4g}{(' ' + self.unit) if self.unit else ''}"
        )


@dataclass(frozen=True)
class Ours:
    """Our number for one claim: the same quantity as the paper's value, with an interval,
    and for a comparison the reference model's nominal success (``{"variant", "successes",
    "n", "rate"}``; None where there is no reference model or it is unknown)."""

    value: float | None
    interval: tuple[float, float] | None = None
    source: str = ""
    reference_nominal: Mapping[str, Any] | None = None


def _effect(claim: Claim, x: float) -> float:
    return math.log(x) if claim.kind == "ratio" else x


def decide(
    claim: Claim,
    ours_value: float | None,
    ours_interval: tuple[float, float] | None,
    reference_nominal: Mapping[str, Any] | None = None,
) -> tuple[Verdict, str]:
    """(verdict, the reason in words) by the rule in the module docstring."""
    if not claim.testable:
        return "not testable here", claim.note or "marked untestable"
    if ours_value is None or (isinstance(ours_value, float) and math.isnan(ours_value)):
        return "not testable here", "no result of ours"
    if ours_interval is None:
        return "not testable here", "no interval for our value"
    lo, hi = sorted(float(v) for v in ours_interval)
    if not lo - 1e-12 <= ours_value <= hi + 1e-12:
        raise ValueError(f"{claim.id}: our value {ours_value} is outside its interval {lo, hi}")
    if claim.kind == "ratio" and lo <= 0:
        raise ValueError(f"{claim.id}: a ratio interval must be positive, got {lo, hi}")
    rate = None if reference_nominal is None else reference_nominal.get("rate")
    if claim.kind != "level" and rate is not None and float(rate) < NOMINAL_FLOOR:
        who = reference_nominal.get("variant", claim.reference)
        count = ""
        if reference_nominal.get("n"):
            count = f" ({reference_nominal.get('successes')}/{reference_nominal['n']})"
        return BASELINE_FAILS, (
            f"{who}'s nominal success {float(rate):.0%}{count} is below {NOMINAL_FLOOR:.0%}"
        )

    d = claim.direction
    if claim.kind == "level":
        paper = float(claim.paper_value)
        if lo <= paper <= hi:
            return "replicates", "our interval holds the paper's level"
        if min(d * (lo - paper), d * (hi - paper)) > 0:
            return "exceeds", "our whole interval is on the better side of the paper's level"
        return "does not replicate", "our whole interval is on the worse side of the paper's level"

    if claim.kind == "non_inferiority":
        worst, best = sorted((d * lo, d * hi))
        if worst >= -claim.margin:
            return "replicates", f"interval excludes a harm larger than {claim.margin:g}"
        if best < -claim.margin:
            return "does not replicate", f"interval is all a harm larger than {claim.margin:g}"
        return "inconclusive at this n", f"interval holds harms on both sides of {claim.margin:g}"

    e, elo, ehi = _effect(claim, ours_value), _effect(claim, lo), _effect(claim, hi)
    excludes_zero = elo > 0 or ehi < 0
    if claim.kind == "direction" or claim.paper_value is None:
        if not excludes_zero:
            return "inconclusive at this n", "our interval holds zero"
        if e * d > 0:
            return "replicates", "interval excludes zero on the paper's side"
        return "does not replicate", "interval excludes zero on the other side (opposite sign)"

    paper = _effect(claim, claim.paper_value)
    contains_paper = lo <= claim.paper_value <= hi
    if contains_paper and excludes_zero:
        return "replicates", "our interval holds the paper's value and excludes zero"
    if contains_paper:
        return "inconclusive at this n", "our interval holds the paper's value and zero"
    if not excludes_zero:
        return "does not replicate", "our interval holds zero and excludes the paper's value"
    if e * paper < 0:
        return "does not replicate", "opposite sign, interval excluding zero"
    if abs(e) > EXCEED_FACTOR * abs(paper):
        return "exceeds", f"same sign, more than {EXCEED_FACTOR:g}x the paper's effect"
    if abs(e) >= REPLICATE_FRACTION * abs(paper):
        return (
            "replicates",
            f"same sign, {REPLICATE_FRACTION:g}-{EXCEED_FACTOR:g}x the paper's effect",
        )
    return "direction only", f"same sign, below {REPLICATE_FRACTION:g} of the paper's effect"


def verdict(
    claim: Claim,
    ours_value: float | None,
    ours_interval: tuple[float, float] | None,
    reference_nominal: Mapping[str, Any] | None = None,
) -> Verdict:
    """One of :data:`VERDICTS` (:func:`decide` without the reason)."""
    return decide(claim, ours_value, ours_interval, reference_nominal)[0]


# ---------------------------------------------------------------------------------------------
# The claims, with the paper's effects computed from its reported cells
# ---------------------------------------------------------------------------------------------


def _diff(table: str, subject: str, reference: str, column: str) -> float:
    return round(R.value(table, subject, column) - R.value(table, reference, column), 6)


def _ratio(table: str, subject: str, reference: str, column: str) -> float:
    return round(R.value(table, reference, column) / R.value(table, subject, column), 6)


def _difference_claim(
    cid: str,
    source: str,
    text: str,
    table: str,
    subject: str,
    reference: str,
    column: str,
    unit: str,
    direction: int = 1,
    note: str = "",
) -> Claim:
    value = _diff(table, subject, reference, column)
    if value * direction <= 0:
        raise ValueError(f"{cid}: the paper's own numbers ({value:+g}) contradict the claim")
    return Claim(
        cid,
        source,
        text,
        table,
        column,
        subject,
        reference,
        value,
        "difference",
        direction,
        unit,
        note=note,
    )


def _claims() -> list[Claim]:
    L, C, K = R.LIBERO, R.CAB, R.CORE
    ours_l, ours_c, ours_k = R.OURS_LIBERO, R.OURS_CAB, R.OURS_CORE
    oft, noGAC, l2f = "OpenVLA-OFT+", "ProGAL (w/o L_GAC)", "ProGAL (L -> pi_fast)"
    out = [
        _difference_claim(
            "robot-vs-oft+",
            "abstract (line 39); results (line 481)",
            "robustness under robot perturbations from 30.3 to 71.5 percent",
            L,
            ours_l,
            oft,
            "Robot",
            "points",
        ),
        _difference_claim(
            "layout-vs-oft+",
            "results, robustness (line 481)",
            "layout changes (77.6% to 86.7%)",
            L,
            ours_l,
            oft,
            "Layout",
            "points",
        ),
        _difference_claim(
            "total-vs-oft+",
            "results, robustness (line 481)",
            "Its total score of 85.5%",
            L,
            ours_l,
            oft,
            "Total",
            "points",
            note="the text gives the level; the comparison is with the best baseline's Total",
        ),
        _difference_claim(
            "total-vs-openvla",
            "results, robustness (line 481) and table caption (line 375)",
            "absolute gains over the base OpenVLA model",
            L,
            ours_l,
            "OpenVLA",
            "Total",
            "points",
        ),
    ]
    # language ignorance: "3x-4x" per instruction type, and the ablations above ProGAL
    for col in R.LI_COLUMNS:
        kind = col.removeprefix("LI ").lower()
        out.append(
            Claim(
                f"li-factor-{kind}",
                "abstract (line 39); introduction (line 59)",
                "reduces language ignorance by 3x-4x",
                K,
                col,
                ours_k,
                "OpenVLA",
                _ratio(K, ours_k, "OpenVLA", col),
                "ratio",
                -1,
                "x",
                note="ratio of language-ignorance scores, OpenVLA / ProGAL",
            )
        )
        for ref in (noGAC, l2f):
            out.append(
                _difference_claim(
                    f"li-{kind}-vs-{'no-gac' if ref == noGAC else 'l-to-fast'}",
                    "results, language ignorance (line 493)",
                    "ProGAL-VLA obtains the lowest values (0.08, 0.14, 0.19)",
                    K,
                    ours_k,
                    ref,
                    col,
                    "",
                    direction=-1,
                )
            )
    # retrieval
    for col in ("N=8 R@1", "N=16 R@1", "N=32 R@1"):
        n = col.split()[0].lower().replace("=", "")
        out.append(
            _difference_claim(
                f"recall1-{n}-vs-openvla",
                "abstract (line 39); results (line 491)",
                "improves entity retrieval from 0.41 to 0.71 Recall@1",
                K,
                ours_k,
                "OpenVLA",
                col,
                "",
            )
        )
        for ref in (noGAC, l2f):
            out.append(
                _difference_claim(
                    f"recall1-{n}-vs-{'no-gac' if ref == noGAC else 'l-to-fast'}",
                    "results, retrieval (line 491)",
                    "Removing L_GAC or the verified bottleneck degrades performance",
                    K,
                    ours_k,
                    ref,
                    col,
                    "",
                )
            )
    # CAB: every metric against OpenVLA and w/o L_GAC ("across all metrics", line 488)
    for col in (*R.CAB_COLUMNS, R.CAB_TOTAL):
        d = R.CAB_DIRECTION[col]
        unit = "ECE points (%)" if col == "ECE" else ""
        for ref, tag in (("OpenVLA", "openvla"), (noGAC, "no-gac")):
            source = "results, CAB (line 488)"
            if tag == "openvla" and col in ("AUROC", "Clar@Ambig"):
                source = "abstract (line 39); " + source
            out.append(
                _difference_claim(
                    f"cab-{col.lower().replace(' ', '-').replace('@', '')}-vs-{tag}",
                    source,
                    "surpasses both OpenVLA and the no-L_GAC variant across all metrics",
                    C,
                    ours_c,
                    ref,
                    col,
                    unit,
                    direction=d,
                )
            )
    out += [
        Claim(
            "cab-aupr-vs-chance",
            "abstract (line 39)",
            "AUPR 0.79",
            C,
            "AUPR",
            ours_c,
            "chance (prevalence 0.5: 1,200 / 2,400 ambiguous)",
            round(R.value(C, ours_c, "AUPR") - 0.5, 6),
            "difference",
            1,
            "",
            note="AUPR's chance level is the prevalence of ambiguous instructions",
        ),
        Claim(
            "cab-unambig-not-harmed",
            "abstract (line 39); introduction (line 59)",
            "without harming unambiguous success",
            C,
            "Unambig SR",
            ours_c,
            "OpenVLA",
            _diff(C, ours_c, "OpenVLA", "Unambig SR"),
            "non_inferiority",
            1,
            "",
        ),
        Claim(
            "success-li-success",
            "results, language ignorance (line 484)",
            "Conditioning on g_t yields both the highest success rate",
            "fig:success_LI",
            "success rate",
            "pi_fast on g_t",
            "pi_fast on L",
            None,
            "direction",
            1,
            "",
            note="the figure's source prints no numbers",
        ),
        Claim(
            "success-li-li",
            "results, language ignorance (line 484)",
            "... and the lowest language ignorance",
            "fig:success_LI",
            "language ignorance",
            "pi_fast on g_t",
            "pi_fast on L",
            None,
            "direction",
            -1,
            "",
            note="the figure's source prints no numbers",
        ),
        Claim(
            "success-li-s-vs-l",
            "results, language ignorance (line 484)",
            "Using s_t reduces this effect slightly",
            "fig:success_LI",
            "language ignorance",
            "pi_fast on s_t",
            "pi_fast on L",
            None,
            "direction",
            -1,
            "",
            note="the figure's source prints no numbers",
        ),
        # supplement, extended results
        _difference_claim(
            "drift-vs-oft+",
            "supplement, granular robustness (line 1149)",
            "ProGAL-VLA retains 68.2% success",
            R.BREAKDOWN,
            R.OURS_LIBERO,
            oft,
            "Joint Drift",
            "points",
        ),
        _difference_claim(
            "jitter-vs-oft+",
            "supplement, granular robustness (line 1152)",
            "substantially outperforming both baselines",
            R.BREAKDOWN,
            R.OURS_LIBERO,
            oft,
            "Joint Jitter",
            "points",
        ),
        _difference_claim(
            "viewpoint-vs-oft+",
            "supplement, granular robustness (line 1159)",
            "ProGAL-VLA maintains 85.1% success",
            R.BREAKDOWN,
            R.OURS_LIBERO,
            oft,
            "Viewpoint Shift",
            "points",
        ),
        _difference_claim(
            "fov-vs-oft+",
            "supplement, granular robustness (line 1162)",
            "91.7% robustness under FOV changes",
            R.BREAKDOWN,
            R.OURS_LIBERO,
            oft,
            "FOV Change",
            "points",
        ),
        _difference_claim(
            "grounding-fail-vs-openvla",
            "supplement, failure modes (lines 1190-1191)",
            "reduces this failure type to 6.3%",
            R.FAILURE,
            "ProGAL-VLA",
            "OpenVLA",
            "Grounding Fail",
            "points",
            direction=-1,
        ),
        _difference_claim(
            "grounding-fail-vs-no-gac",
            "supplement, failure modes (line 1200)",
            "Removing L_GAC increases grounding failures from 6.3% to 22.4%",
            R.FAILURE,
            "ProGAL-VLA",
            noGAC,
            "Grounding Fail",
            "points",
            direction=-1,
        ),
        Claim(
            "latency-total",
            "results, runtime (line 496)",
            "total end-to-end latency of approx. 107.5 +- 66.0 ms (9.31 FPS)",
            R.LATENCY,
            "Total",
            "ProGAL-VLA",
            "-",
            R.value(R.LATENCY, "mean", "Total"),
            "level",
            -1,
            "ms",
            testable=False,
            stated="per-step latency 96.4 ms (table; the text says 107.5 ms)",
            note="hardware-specific (7B backbones on GPUs); the table and text also disagree",
        ),
    ]
    out += _level_claims()
    ids = [c.id for c in out]
    if len(set(ids)) != len(ids):
        raise ValueError("duplicate claim ids")
    return out


def _level_claims() -> list[Claim]:
    """ProGAL-VLA's absolute levels: every cell of its row in the robustness table, the CAB
    table and the retrieval / language-ignorance table that our evaluation measures."""
    lev = "the paper's level"
    out = []
    for col in (*R.LIBERO_COLUMNS, R.LIBERO_TOTAL):
        out.append(
            Claim(
                f"level-{col.lower()}",
                "results, robustness (tab:libero-robustness)",
                f"ProGAL-VLA's {col} success",
                R.LIBERO,
                col,
                R.OURS_LIBERO,
                lev,
                R.value(R.LIBERO, R.OURS_LIBERO, col),
                "level",
                1,
                "%",
            )
        )
    for col in (*R.CAB_COLUMNS, R.CAB_TOTAL):
        tag = col.lower().replace(" ", "-").replace("@", "")
        out.append(
            Claim(
                f"level-cab-{tag}",
                "results, CAB (tab:cab-ambiguity)",
                f"ProGAL-VLA's CAB {col}",
                R.CAB,
                col,
                R.OURS_CAB,
                lev,
                R.value(R.CAB, R.OURS_CAB, col),
                "level",
                R.CAB_DIRECTION[col],
                "%" if col == "ECE" else "",
            )
        )
    for col in (*R.LI_COLUMNS, "N=8 R@1", "N=16 R@1", "N=32 R@1"):
        tag = col.lower().replace(" ", "-").replace("=", "").replace("@", "")
        out.append(
            Claim(
                f"level-{tag}",
                "results, retrieval and language ignorance (tab:core)",
                f"ProGAL-VLA's {col}",
                R.CORE,
                col,
                R.OURS_CORE,
                lev,
                R.value(R.CORE, R.OURS_CORE, col),
                "level",
                -1 if col in R.LI_COLUMNS else 1,
                "",
            )
        )
    return out


CLAIMS: list[Claim] = _claims()
BY_ID: dict[str, Claim] = {c.id: c for c in CLAIMS}


def _coerce(x: Ours | Mapping | Sequence | float | None) -> Ours:
    if x is None or isinstance(x, Ours):
        return x or Ours(None)
    if isinstance(x, Mapping):
        interval = x.get("interval")
        return Ours(
            x.get("value"),
            tuple(interval) if interval is not None else None,
            str(x.get("source", "")),
            x.get("reference_nominal"),
        )
    if isinstance(x, int | float):
        return Ours(float(x))
    value, interval = x
    return Ours(value, tuple(interval) if interval is not None else None)


@dataclass(frozen=True)
class ClaimRow:
    claim: str
    source: str
    text: str
    comparison: str
    paper: float | None
    ours: float | None
    ours_low: float | None
    ours_high: float | None
    verdict: Verdict
    reason: str
    ours_source: str = ""
    kind: str = ""
    group: str = ""
    reference_nominal: float | None = None  # the reference model's nominal success rate


def claims_table(
    ours: Mapping[str, Ours | Mapping | Sequence | float | None] | None = None,
    claims: Sequence[Claim] = CLAIMS,
) -> list[ClaimRow]:
    """One row per claim: the paper's value, ours (from ``ours``, keyed by claim id) and the
    verdict. Unknown ids in ``ours`` are an error (a typo would silently test nothing)."""
    ours = dict(ours or {})
    unknown = set(ours) - {c.id for c in claims}
    if unknown:
        raise KeyError(f"results for unknown claims: {sorted(unknown)}")
    out = []
    for c in claims:
        o = _coerce(ours.get(c.id))
        v, why = decide(c, o.value, o.interval, o.reference_nominal)
        lo, hi = o.interval if o.interval is not None else (None, None)
        out.append(
            ClaimRow(
                c.id,
                c.source,
                c.text,
                c.comparison,
                c.paper_value,
                o.value,
                lo,
                hi,
                v,
                why,
                o.source,
                c.kind,
                c.group,
                None if o.reference_nominal is None else o.reference_nominal.get("rate"),
            )
        )
    return out


def tally(rows: Sequence[ClaimRow]) -> dict[str, dict[str, int]]:
    """``{group: {verdict: count}}`` over :data:`GROUPS` and :data:`VERDICTS`, with an
    ``"all"`` group."""
    out = {
        g: {v: sum(r.verdict == v and r.group == g for r in rows) for v in VERDICTS} for g in GROUPS
    }
    out["all"] = {v: sum(r.verdict == v for r in rows) for v in VERDICTS}
    return out


def load_ours(path: str | Path) -> dict[str, Ours]:
    """Read ``{claim_id: {"value": x, "interval": [lo, hi], "source": "..."}}``; {} if absent."""
    path = Path(path)
    if not path.exists():
        return {}
    return {k: _coerce(v) for k, v in json.loads(path.read_text()).items()}


def write_claims(out_dir: str | Path, rows: Sequence[ClaimRow]) -> tuple[Path, Path]:
    """Write ``claims.csv`` and ``claims.json`` under ``out_dir``; return their paths."""
    out_dir = Path(out_dir)
    text = csv_text((asdict(r) for r in rows), list(ClaimRow.__dataclass_fields__))
    csv_path = atomic_write_text(out_dir / "claims.csv", text)
    counts = {v: sum(r.verdict == v for r in rows) for v in VERDICTS}
    json_path = atomic_write_json(
        out_dir / "claims.json",
        {
            "rule": {
                "replicate_fraction": REPLICATE_FRACTION,
                "exceed_factor": EXCEED_FACTOR,
                "nominal_floor": NOMINAL_FLOOR,
                "non_inferiority_margin": NON_INFERIORITY_MARGIN,
            },
            "counts": counts,
            "counts_by_group": tally(rows),
            "rows": [asdict(r) for r in rows],
        },
    )
    return csv_path, json_path
