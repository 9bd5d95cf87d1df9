"""The regenerated tables and figures, and which of them this checkout can build.

Each target is one notebook, kept as a jupytext percent file ``notebooks/<nn>_<id>.py``, and
one Snakemake rule (``table_<id>`` / ``figure_<id>``, :file:`workflow/rules/report.smk`) that
executes it with papermill into ``results/<profile>/notebooks/<nn>_<id>.ipynb`` (its tables
and figures beside it, under ``results/<profile>/<id>/``). A target counts as built once its
notebook source exists; until then ``./reproduce.sh table ID`` says "not built yet" instead
of pretending.
"""

from __future__ import annotations

from dataclasses import dataclass

from progal.config import REPO_ROOT


@dataclass(frozen=True)
class Target:
    id: str
    kind: str  # "table" or "figure"
    paper_ref: str
    content: str
    notebook: str

    @property
    def stem(self) -> str:
        return self.notebook.removesuffix(".ipynb")

    @property
    def source(self):  # -> Path
        return REPO_ROOT / "notebooks" / f"{self.stem}.py"

    @property
    def rule(self) -> str:
        return f"{self.kind}_{self.id.replace('-', '_')}"

    @property
    def built(self) -> bool:
        return self.source.exists()


TARGETS: dict[str, Target] = {
    t.id: t
    for t in [
        Target(
            "robustness",
            "table",
            "tab:libero-robustness",
            "success x 7 dimensions + totals, all variants",
            "10_robustness.ipynb",
        ),
        Target(
            "learning-curves",
            "figure",
            "-",
            "validation success vs training steps (Wilson 95%), training losses",
            "10_learning_curves.ipynb",
        ),
        Target(
            "breakdown",
            "table",
            "tab:robustness_breakdown",
            "joint drift, joint jitter, viewpoint shift, FOV change",
            "11_breakdown.ipynb",
        ),
        Target(
            "failure",
            "table",
            "tab:failure_modes",
            "grounding / grasp / planning fail, success",
            "12_failure.ipynb",
        ),
        Target(
            "nominal",
            "table",
            "section Ablation Studies",
            "nominal success of every variant: ablations, controls, baselines",
            "14_nominal.ipynb",
        ),
        Target(
            "cab-stats",
            "table",
            "tab:cab-stats",
            "recomputed from the generated benchmark",
            "20_cab_stats.ipynb",
        ),
        Target(
            "cab", "table", "tab:cab-ambiguity", "AUROC ... Total, all variants", "21_cab.ipynb"
        ),
        Target(
            "risk-coverage",
            "figure",
            "fig:risk_coverage",
            "curves, all variants",
            "22_risk_coverage.ipynb",
        ),
        Target(
            "retrieval",
            "table",
            "tab:core",
            "R@1, R@5 (N=8), R@1 (N=16, 32); language ignorance",
            "30_retrieval.ipynb",
        ),
        Target("latency", "table", "tab:latency", "per-component latency, FPS", "40_latency.ipynb"),
        Target(
            "success-li",
            "figure",
            "fig:success_LI",
            "success and LI error for pi_fast on L, s_t, g_t",
            "31_success_li.ipynb",
        ),
        Target(
            "suites",
            "figure",
            "fig:libero_robustness",
            "per suite x dimension bars",
            "13_suites.ipynb",
        ),
        Target(
            "theory",
            "table",
            "section 4 + supplement",
            "Prop. 1, Thm. 1, Prop. 2, Lambda, selective prediction with H_t",
            "50_theory.ipynb",
        ),
        Target(
            "audit",
            "table",
            "-",
            "the paper's numbers checked against each other",
            "60_audit.ipynb",
        ),
        Target(
            "claims",
            "table",
            "-",
            "each claim of the abstract: paper, ours, verdict",
            "61_claims.ipynb",
        ),
    ]
}


class UnknownTargetError(KeyError):
    def __str__(self) -> str:
        return str(self.args[0])


def get_target(kind: str, target_id: str) -> Target:
    """Return a built target, or raise with the list of valid and built ones."""
    ids = [t.id for t in TARGETS.values() if kind == "any" or t.kind == kind]
    if target_id not in ids:
        raise UnknownTargetError(f"unknown {kind} {target_id!r}: the {kind}s are {', '.join(ids)}")
    target = TARGETS[target_id]
    if not target.built:
        built = [t.id for t in TARGETS.values() if t.built] or ["none yet"]
        raise UnknownTargetError(
            f"{kind} {target_id!r} is not built yet (notebooks/{target.stem}.py does not exist). "
            f"Built so far: {', '.join(built)}"
        )
    return target
