# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # fig:risk_coverage: selective risk against coverage on CAB, per variant and gate
#
# Reads, through `progal.reporting.results.cab_curves`, the per-instruction rows `progal
# cab-eval` wrote (`eval/cab/<variant>/seed<k>_{val,test}.json`). Each gate's scores are
# recomputed from them as `cab-eval` scores them (`progal.evaluation.cab_eval.gated_scores`:
# fitted on val, applied to test) and the curve is `progal.evaluation.metrics.risk_coverage`:
# the agent acts on the least ambiguous instructions first, and the risk is the share of
# failed actions (acting on an ambiguous instruction is a failure) among those it acted on.
# Each curve's area is checked against the AURC of the metrics file. The paper's figure holds
# no numbers in its source (`progal.reporting.reported.FIGURES_WITHOUT_NUMBERS`), so there is
# no reported curve to draw beside ours.

# %%
import textwrap
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import display

from progal.evaluation.plan import EVALUATIONS
from progal.reporting.results import cab_curves, expected, write_figure, write_table

# %% tags=["parameters"]
# The profile's results directory (the CAB rows are under <results_dir>/eval/cab).
results_dir: str = "results/default"
# Where the curves (CSV, LaTeX) and the figure (PNG, PDF) are written.
out_dir: str = "results/default/risk-coverage"

# %%
want = expected(results_dir)
variants = EVALUATIONS["cab"]
curves = pd.DataFrame(cab_curves(results_dir, variants, want))
drawn = set(curves.variant) if len(curves) else set()
root = Path(results_dir)
status = {
    v: "curves from the rows"
    if v in drawn
    else want.status(v, root / "eval" / "cab" / v / f"seed{want.seeds[0]}_val.json", root)
    for v in variants
}
for v in variants:
    print(f"{v}: {status[v]}")

# %% [markdown]
# ## The curves
# One panel per variant; a colour per gate, a line per training seed; the grey dashed line is
# the oracle ordering (the instructions that would succeed first), the lowest curve any score
# could give with these outcomes. A curve ends at coverage 1, the risk of acting on every
# instruction.

# %%
fig, axes = plt.subplots(1, len(variants), figsize=(4.2 * len(variants), 3.8), squeeze=False)
colours = {"calibrated": "C0", "entropy": "C1", "calibrated_gamma": "C2", "token_entropy": "C3"}
styles = ["-", "--", ":", "-."]
for ax, variant in zip(axes[0], variants, strict=True):
    part = curves[curves.variant == variant] if len(curves) else curves
    if part.empty:
        ax.text(
            0.5,
            0.5,
            textwrap.fill(status[variant], 30),
            ha="center",
            va="center",
            transform=ax.transAxes,
            fontsize=8,
        )
    for i, seed in enumerate(sorted(set(part.seed)) if len(part) else []):
        for _, row in part[part.seed == seed].iterrows():
            oracle = row.gate == "oracle"
            label = row.gate if oracle else f"{row.gate}{' (paper row)' if row.paper_row else ''}"
            # the risk at coverage c_i holds on (c_{i-1}, c_i]: the area drawn is the AURC
            coverage, risk = [0.0, *row.coverage], [row.risk[0], *row.risk]
            ax.step(
                coverage,
                risk,
                where="pre",
                color="grey" if oracle else colours.get(row.gate),
                ls="--" if oracle else styles[i % len(styles)],
                lw=1 if oracle else 1.5,
                label=f"{label}, seed {seed}",
            )
    splits = ", ".join(sorted(set(part.split))) if len(part) else "-"
    ax.set_title(f"{variant} (CAB {splits})")
    ax.set_xlim(0, 1.02)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("coverage (share of instructions acted on)")
    ax.set_ylabel("selective risk")
    if len(part):
        ax.legend(fontsize=6, loc="best")
write_figure(fig, out_dir, "risk_coverage")
plt.show()

# %% [markdown]
# **Caption.** Selective risk against coverage on CAB for every evaluated variant and gate,
# one line per training seed, scored on the split in each panel's title (`test` in the final
# evaluation; `val` would be the gates' own fitting split). Lower is better; a gate that
# ranks every ambiguous instruction last follows the oracle line. It shows how much of the
# benchmark each gate can act on at a given risk; it does not show where the gate's own
# threshold falls (Clar@Ambig and Unambig SR in tab:cab-ambiguity do), and the paper's curves
# are not drawn (its figure has no numbers to read).

# %% [markdown]
# ## Each curve's area, against the metrics file's AURC

# %%
if curves.empty:
    print("No CAB rows under", f"{results_dir}/eval/cab: nothing to draw or check.")
    areas = pd.DataFrame(columns=["variant", "seed", "gate", "split", "n", "aurc", "aurc_file"])
else:
    areas = curves[["variant", "seed", "gate", "paper_row", "split", "n", "aurc", "aurc_file"]]
    checked = areas.dropna(subset=["aurc_file"])
    worst = (checked.aurc - checked.aurc_file).abs().max() if len(checked) else float("nan")
    print(f"largest |AURC of the drawn curve - AURC in the metrics file|: {worst:.2e}")
    display(areas)
write_table(areas, out_dir, "risk_coverage_aurc")
points = (
    curves.explode(["coverage", "risk"])[["variant", "seed", "gate", "split", "coverage", "risk"]]
    if len(curves)
    else areas
)
points.to_csv(f"{out_dir}/risk_coverage_points.csv", index=False)

# %% [markdown]
# **Caption.** The area under each drawn curve (step-wise over the tie-group thresholds,
# `progal.evaluation.metrics.aurc`) beside the AURC the metrics file holds for the same gate
# and seed (none for the oracle ordering). Equal areas say the curve drawn is the one the
# table measures; they do not say the curve is good. `risk_coverage_points.csv` holds every
# point of every curve.
