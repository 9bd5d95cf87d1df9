"""Lambda per instruction type: the paper's language-ignorance ordering, decided by a rule.

The paper (eq. language-ignorance-index, Table core) reports Lambda = 1 - E[I(L; a | O, q)] /
log |L| per instruction type and claims ProGAL's is the lowest: instructions move its actions
most, against OpenVLA, ProGAL without GAC and ProGAL with language fed to pi_fast. The values
come from the evaluation's estimator (:func:`progal.evaluation.language_ignorance.lambda_index`,
a percentile bootstrap over scene probes, pooled over seeds by the report's collector); this
module only compares them.

The verdict per instruction type and compared variant is not decided here: it is the claims
table's verdict on the same comparison (:data:`CLAIM_OF`: ``li-factor-<type>`` against
OpenVLA, ``li-<type>-vs-no-gac``, ``li-<type>-vs-l-to-fast``), the rule of
:mod:`progal.reporting.claims` on the two-level bootstrap interval of the effect
(:func:`progal.reporting.ours.claim_verdicts`), so one comparison has one interval and one
verdict everywhere. (Until issue 42 this module judged by whether the two variants' own
percentile intervals were disjoint, which gave "holds" where the claims table said "does not
replicate".) ``not evaluated`` when either side has no Lambda row.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

#: What the paper compares ProGAL's Lambda with (tab:core).
COMPARED = ("base_vla", "no_gac", "lang_to_fast")


#: The claim of :mod:`progal.reporting.claims` behind each (compared variant, type).
CLAIM_OF = {
    "base_vla": "li-factor-{kind}",
    "no_gac": "li-{kind}-vs-no-gac",
    "lang_to_fast": "li-{kind}-vs-l-to-fast",
}


def claim_id(other: str, kind: str) -> str:
    """The claim id that compares ProGAL's Lambda of instruction type ``kind`` with ``other``."""
    return CLAIM_OF[other].format(kind=kind)


def lambda_verdicts(
    rows: Iterable[Mapping[str, Any]],
    verdicts: Mapping[str, Mapping[str, Any]],
    reference: str = "progal",
    others: Sequence[str] = COMPARED,
) -> list[dict[str, Any]]:
    """One row per (instruction type, other variant) from pooled Lambda rows (each with
    ``variant``, ``type``, ``lambda``, ``low``, ``high``; rows without ``lambda`` are the
    collector's 'not evaluated' rows and are skipped), the verdict, the effect and its
    interval taken from ``verdicts`` (claim id -> ``{"verdict", "reason", "value",
    "interval"}``, :func:`progal.reporting.ours.claim_verdicts`)."""
    table: dict[tuple[str, str], Mapping[str, Any]] = {
        (r["variant"], r["type"]): r for r in rows if r.get("lambda") is not None
    }
    types = sorted({t for _, t in table}, key=str)
    out = []
    for kind in types:
        ref = table.get((reference, kind))
        for other in others:
            cmp = table.get((other, kind))
            cid = claim_id(other, kind)
            row: dict[str, Any] = {"type": kind, "reference": reference, "other": other}
            if ref is None or cmp is None:
                out.append({**row, "claim": cid, "verdict": "not evaluated"})
                continue
            judged = verdicts.get(cid, {})
            out.append(
                {
                    **row,
                    "lambda_reference": ref["lambda"],
                    "interval_reference": [ref["low"], ref["high"]],
                    "lambda_other": cmp["lambda"],
                    "interval_other": [cmp["low"], cmp["high"]],
                    "claim": cid,
                    "effect": judged.get("value"),
                    "effect_interval": judged.get("interval"),
                    "verdict": judged.get("verdict", "not testable here"),
                    "reason": judged.get("reason", "no result of ours"),
                }
            )
    return out
