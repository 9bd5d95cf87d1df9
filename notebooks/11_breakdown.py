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
# # tab:robustness_breakdown: joint drift, joint jitter, viewpoint shift, FOV change
#
# Reads, through `progal.reporting.robustness`, the perturbation benchmark's row files
# (`eval/perturbations/evaluation/<variant>/seed<k>.jsonl`) and keeps the four
# sub-dimensions the paper's breakdown reports (`robustness.BREAKDOWN_SUBS`: `robot/drift`,
# `robot/jitter`, `camera/viewpoint`, `camera/fov`). Each rate has its n and a Wilson 95%
# interval over the episodes pooled across training seeds and levels, and a stratified
# bootstrap over seeds where two or more seeds have rows; then the same level by level. The
# paper's rows (`progal.reporting.reported`) stand beside ours, labelled "reported (paper)".

# %%

import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import display

from progal.reporting import reported as R
from progal.reporting import robustness as rb

# %% tags=["parameters"]
# The profile's results directory (eval/perturbations/evaluation/).
results_dir: str = "results/default"
# Where the tables (CSV, LaTeX) and figures (PNG, PDF) are written.
out_dir: str = "results/default/breakdown"

# %%
out = rb.output_dir(out_dir)
records = rb.breakdown(results_dir)
levels = rb.breakdown_levels(results_dir)
evaluated = rb.evaluated_variants(records)
COLUMNS = list(R.BREAKDOWN_COLUMNS)
subs = {"sub-dimension": rb.BREAKDOWN_SUBS, "parent column": R.BREAKDOWN_PARENT}
display(pd.DataFrame(subs).rename_axis("column").reset_index())
if not evaluated:
    print(
        f"Not evaluated yet: no rows of these sub-dimensions under {results_dir}/eval/"
        f"perturbations/evaluation/ for any of {', '.join(rb.compared_variants(R.BREAKDOWN))} "
        "(the workflow's eval_perturbations rule writes them). The tables below hold the "
        "paper's rows and a 'not evaluated' row per variant; no figure is drawn."
    )

# %% [markdown]
# ## The table: success % [Wilson 95%] successes/episodes

# %%
table = rb.wide(records, COLUMNS, reported_table=R.BREAKDOWN)
frame = rb.write_table(table, out, "breakdown")
display(frame)
seeds = rb.write_table(rb.wide(records, COLUMNS, text=rb.seed_text), out, "breakdown_seeds")
display(seeds)
pd.DataFrame(records).to_csv(out / "breakdown_cells.csv", index=False)

# %% [markdown]
# **Caption.** Success under each of the four sub-dimensions the paper breaks down, pooled
# over the training seeds and over the levels this profile evaluates (`levels` in
# `breakdown_cells.csv`), with Wilson 95% intervals; the second table resamples the training
# seeds instead (none with a single seed). The paper's rows are printed as reported, for
# reference; they come from other models on LIBERO-Plus. Oracle-perception rows are controls.
# It does not show the other sub-dimensions of Robot and Camera (robot initial state, camera
# distance and rotation), which enter the main table's Robot and Camera columns.

# %% [markdown]
# ## Level by level

# %%
by_level = rb.wide(levels, COLUMNS, keys=("level",))
display(rb.write_table(by_level, out, "breakdown_levels"))
if evaluated:
    fig, axes = plt.subplots(1, len(COLUMNS), figsize=(4 * len(COLUMNS), 3.4), sharey=True)
    cells = pd.DataFrame([r for r in levels if r["status"] != rb.NOT_EVALUATED])
    for ax, column in zip(axes, COLUMNS, strict=True):
        groups = list(cells[cells.column == column].groupby("variant", sort=False))
        for i, (variant, rows) in enumerate(groups):
            err = pd.concat([rows.rate - rows.wilson_low, rows.wilson_high - rows.rate], axis=1)
            ax.errorbar(
                rows.level + 0.08 * (i - (len(groups) - 1) / 2),  # side by side
                100 * rows.rate,
                yerr=100 * err.clip(lower=0).T.to_numpy(),  # Wilson's 0/n: low ~ 1e-17
                marker="o",
                capsize=3,
                label=variant if rb.label(variant) == rb.OURS else f"{variant} (oracle)",
            )
        ax.set_title(f"{column} ({rb.BREAKDOWN_SUBS[column]})")
        ax.set_xlabel("level")
        ax.set_xticks(sorted(set(cells.level)))
        ax.set_ylim(-3, 103)
    axes[0].set_ylabel("success % (Wilson 95%)")
    axes[-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1, 1))
    rb.save_figure(fig, out, "breakdown_levels")
    plt.show()

# %% [markdown]
# **Caption.** The four sub-dimensions level by level (the registry's magnitudes grow with
# the level), each point with its Wilson 95% interval. It shows whether success falls with
# the perturbation's size; a profile that evaluates one level shows one point per line, and
# the paper prints no per-level numbers to compare with.
