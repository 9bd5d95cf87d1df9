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
# # fig:libero_robustness: success per suite and perturbation dimension
#
# Reads, through `progal.reporting.robustness`, the perturbation benchmark's row files
# (`eval/perturbations/evaluation/<variant>/seed<k>.jsonl`; a cell's episodes are spread over
# the four suites) and the nominal rollouts (`rollouts/<variant>/seed<k>/<suite>.json`), and
# splits them by suite: success per dimension, the suite's totals (`summarise`: micro and mean
# of dimensions) and its nominal success, each with n and a Wilson 95% interval (and a
# stratified bootstrap over seeds where two or more seeds have rows). The paper's figure
# carries no numbers in its source (`reported.FIGURES_WITHOUT_NUMBERS`), so nothing of the
# paper is drawn here.

# %%

import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import display

from progal.envs.episode import SUITE_NAMES
from progal.reporting import reported as R
from progal.reporting import robustness as rb

# %% tags=["parameters"]
# The profile's results directory (eval/perturbations/evaluation/, rollouts/).
results_dir: str = "results/default"
# Where the tables (CSV, LaTeX) and figures (PNG, PDF) are written.
out_dir: str = "results/default/suites"

# %%
print("the paper's figure:", R.FIGURES_WITHOUT_NUMBERS["fig:libero_robustness"])
out = rb.output_dir(out_dir)
records = rb.suites(results_dir)
evaluated = rb.evaluated_variants(records)
COLUMNS = list(rb.TABLE_COLUMNS)
if not evaluated:
    print(
        f"Not evaluated yet: no perturbation rows and no nominal rollouts under {results_dir} "
        f"for any of {', '.join(rb.compared_variants(R.LIBERO))} (the workflow's "
        "eval_perturbations and rollout_nominal rules write them). The table below holds a "
        "'not evaluated' row per variant and suite; no figure is drawn."
    )

# %%
if evaluated:
    fig, axes = plt.subplots(len(SUITE_NAMES), 1, figsize=(11, 3.2 * len(SUITE_NAMES)), sharex=True)
    for ax, suite in zip(axes, SUITE_NAMES, strict=True):
        rb.draw_bars(ax, [r for r in records if r["suite"] == suite], COLUMNS, variants=evaluated)
        ax.set_title(f"{suite} suite")
    axes[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1, 1))
    rb.save_figure(fig, out, "suites")
    plt.show()

# %% [markdown]
# **Caption.** Success of each evaluated variant per suite and perturbation dimension (and
# the suite's totals and nominal success), with Wilson 95% intervals; a missing bar is a cell
# without episodes. The benchmark spreads each cell's episodes over the suites, so a suite's
# bar rests on a fraction of a dimension's episodes (the n in the table below) and its
# interval is wide. It shows where a dimension's failures concentrate; it does not compare
# with the paper's figure, whose numbers are not available.

# %%
table = rb.wide(records, COLUMNS, keys=("suite",))
with pd.option_context("display.max_columns", None, "display.width", 250, "display.max_rows", None):
    display(rb.write_table(table, out, "suites"))
seeds = rb.wide(records, COLUMNS, keys=("suite",), text=rb.seed_text)
rb.write_table(seeds, out, "suites_seeds")
pd.DataFrame(records).to_csv(out / "suites_cells.csv", index=False)

# %% [markdown]
# **Caption.** The figure's cells as success % [Wilson 95%] successes/episodes, per variant
# and suite (the bootstrap over training seeds is in `suites_seeds.csv`). A "not evaluated"
# cell has no result file and no number.
