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
# # tab:libero-robustness: success per perturbation dimension, and the totals
#
# Reads, through `progal.reporting.robustness`, the perturbation benchmark's row files
# (`eval/perturbations/evaluation/<variant>/seed<k>.jsonl`, one row per episode, written by
# `progal eval --benchmark perturbations --split evaluation --final`) and the nominal rollouts
# (`rollouts/<variant>/seed<k>/<suite>.json`). Success per dimension and both totals are
# `progal.evaluation.evaluator.summarise` of those rows: `Total` is the micro average (every
# episode alike, LIBERO-Plus's total), `Mean of dims` weighs each dimension alike. Every rate
# has its n and a Wilson 95% interval over the episodes pooled across training seeds; a
# stratified bootstrap over seeds (rliable) follows where two or more seeds have rows. The
# variants are those of `progal.evaluation.plan.EVALUATIONS["perturbations"]`; the paper's
# rows (`progal.reporting.reported`) stand beside ours, labelled "reported (paper)".

# %%

import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import display

from progal.reporting import reported as R
from progal.reporting import robustness as rb

# %% tags=["parameters"]
# The profile's results directory (eval/perturbations/evaluation/, rollouts/).
results_dir: str = "results/default"
# Where the tables (CSV, LaTeX) and figures (PNG, PDF) are written.
out_dir: str = "results/default/robustness"

# %%
out = rb.output_dir(out_dir)
records = rb.robustness(results_dir)
evaluated = rb.evaluated_variants(records)
COLUMNS = [*rb.TABLE_COLUMNS, rb.RECALIBRATED_COLUMN]
status = pd.DataFrame(
    [
        {
            "variant": v,
            "row": rb.label(v),
            "row files": len(rb.row_files(results_dir, v)),
            "episodes": len(rb.load_rows(results_dir, v)),
            "levels": next(r["levels"] for r in records if r["variant"] == v),
            "table.json": rb.table_json_check(results_dir, v),
            "nominal episodes": len(rb.nominal_rows(results_dir, v)),
        }
        for v in rb.compared_variants(R.LIBERO)
    ]
)
display(status)
if not evaluated:
    print(
        f"Not evaluated yet: no perturbation rows and no nominal rollouts under {results_dir} "
        f"for any of {', '.join(rb.compared_variants(R.LIBERO))} (the workflow's "
        "eval_perturbations and rollout_nominal rules write them). The table below holds the "
        "paper's rows and a 'not evaluated' row per variant; no figure is drawn."
    )
print(
    "other row folders of the benchmark, not in these tables:",
    ", ".join(rb.other_variants(results_dir)) or "none",
)

# %% [markdown]
# ## The table: success % [Wilson 95%] successes/episodes

# %%
table = rb.wide(records, COLUMNS, reported_table=R.LIBERO)
frame = rb.write_table(table, out, "robustness")
with pd.option_context("display.max_columns", None, "display.width", 250):
    display(frame)

# %% [markdown]
# **Caption.** Success of each variant under each perturbation dimension of the benchmark, on
# the evaluation block's scenes, pooled over training seeds, sub-dimensions and the levels the
# profile evaluates (the `levels` column above); `Total` is the micro average, `Mean of dims`
# the unweighted mean of the dimensions evaluated, `Nominal` the unperturbed rollouts,
# `Camera (recalibrated)` the Camera dimension again with the GSM given each perturbed
# camera's true calibration (a labelled second mode, in neither total; the image baselines
# read no calibration, so their cell is "not applicable"). The
# paper's rows are printed as reported, for reference: they are LIBERO-Plus numbers of other
# models on another simulator, not rows this replication reproduces cell by cell, and the
# paper does not say which average its Total is (the audit notebook checks both readings).
# Oracle-perception rows are controls (simulator segmentation) and are not comparable with
# the paper's rows. The table does not show per-level effects (the breakdown notebook) or why
# episodes failed (the failure-mode notebook). A "not evaluated" cell has no result file and
# no number.

# %% [markdown]
# ## The same cells with a stratified bootstrap over training seeds

# %%
seeds = rb.wide(records, COLUMNS, text=rb.seed_text)
display(rb.write_table(seeds, out, "robustness_seeds"))

# %% [markdown]
# **Caption.** Each cell's 95% percentile interval when the training seeds are resampled
# (with replacement, separately per dimension): the spread a rerun with other seeds would
# show, which the Wilson interval over episodes does not. With a single seed there is no such
# interval, and the cell says so.

# %%
cells = pd.DataFrame(records)
cells.to_csv(out / "robustness_cells.csv", index=False)
if evaluated:
    fig, ax = plt.subplots(figsize=(11, 4))
    rb.draw_bars(ax, records, COLUMNS, reported=rb.reported_by_variant(R.LIBERO))
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1, 1))
    ax.set_title("success per perturbation dimension (evaluation scenes)")
    rb.save_figure(fig, out, "robustness")
    plt.show()

# %% [markdown]
# **Caption.** The table's cells as bars with their Wilson 95% intervals; the black marks are
# the paper's values for the row each variant stands for (`PAPER_ROWS`), where it prints one.
# It shows which dimensions hurt each model here; it does not show whether a difference
# between two bars exceeds what the scenes' sampling allows (their intervals do).
