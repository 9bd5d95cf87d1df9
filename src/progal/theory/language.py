"""Lambda per instruction type: the paper's language-ignorance ordering, decided by a rule.

The paper (eq. language-ignorance-index, Table core) reports Lambda = 1 - E[I(L; a | O, q)] /
log |L| per instruction type and claims ProGAL's is the lowest: instructions move its actions
most, against OpenVLA, ProGAL without GAC and ProGAL with language fed to pi_fast. The values
come from the evaluation's estimator (:func:`progal.evaluation.language_ignorance.lambda_index`,
a percentile bootstrap over scene probes, pooled over seeds by the report's collector); this
module only compares them.

The rule (:func:`lambda_verdicts`), per instruction type and compared variant: ``holds`` when
the reference's whole 95% interval lies below the other's, ``fails`` when it lies above,
``inconclusive at this n`` when the intervals overlap, ``not evaluated`` when either side has
no row. Disjoint percentile intervals are a conservative test of a difference (two intervals
can overlap while the difference's own interval excludes 0), so an ``inconclusive`` here says
no more than that the probes did not separate the two.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

#: What the paper compares ProGAL's Lambda with (tab:core).
COMPARED = ("base_vla", "no_gac", "lang_to_fast")


def lambda_verdicts(
    rows: Iterable[Mapping[str, Any]],
    reference: str = "progal",
    others: Sequence[str] = COMPARED,
) -> list[dict[str, Any]]:
    """One verdict per (instruction type, other variant) from pooled Lambda rows (each with
    ``variant``, ``type``, ``lambda``, ``low``, ``high``; rows without ``lambda`` are the
    collector's 'not evaluated' rows and are skipped)."""
    table: dict[tuple[str, str], Mapping[str, Any]] = {
        (r["variant"], r["type"]): r for r in rows if r.get("lambda") is not None
    }
    types = sorted({t for _, t in table}, key=str)
    out = []
    for kind in types:
        ref = table.get((reference, kind))
        for other in others:
            cmp = table.get((other, kind))
            row: dict[str, Any] = {"type": kind, "reference": reference, "other": other}
            if ref is None or cmp is None:
                out.append({**row, "verdict": "not evaluated"})
                continue
            if ref["high"] < cmp["low"]:
                verdict = "holds"
            elif ref["low"] > cmp["high"]:
                verdict = "fails"
            else:
                verdict = "inconclusive at this n"
            out.append(
                {
                    **row,
                    "lambda_reference": ref["lambda"],
                    "interval_reference": [ref["low"], ref["high"]],
                    "lambda_other": cmp["lambda"],
                    "interval_other": [cmp["low"], cmp["high"]],
                    "verdict": verdict,
                }
            )
    return out
