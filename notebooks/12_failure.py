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
# # tab:failure_modes: grounding, grasp and planning failures, and success
#
# Reads, through `progal.reporting.robustness`, the outcome label of every episode: the
# perturbation benchmark's rows (`eval/perturbations/evaluation/<variant>/seed<k>.jsonl`) and
# the nominal rollouts (`rollouts/<variant>/seed<k>/<suite>.json`). The labels are the env's
# own (`progal.envs.tasks`: `grounding_fail` touched or moved an object the instruction does
# not name, `grasp_fail` reached the right object and does not hold it, `planning_fail`
# anything else), plus `clarify` when the agent asked instead of acting. Each share has its n
# and a Wilson 95% interval over the episodes pooled across training seeds, and a stratified
# bootstrap over seeds where two or more seeds have rows. The variants are the perturbation
# plan's and the one the paper's table adds (w/o L_GAC); the paper's rows stand beside ours,
# labelled "reported (paper)".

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
out_dir: str = "results/default/failure"

# %%
out = rb.output_dir(out_dir)
records = rb.failure_modes(results_dir)
evaluated = rb.evaluated_variants(records)
COLUMNS = list(dict.fromkeys([*rb.OUTCOME_COLUMNS.values(), *(r["column"] for r in records)]))
if not evaluated:
    print(
        f"Not evaluated yet: no perturbation rows and no nominal rollouts under {results_dir} "
        f"for any of {', '.join(rb.compared_variants(R.FAILURE))} (the workflow's "
        "eval_perturbations and rollout_nominal rules write them). The table below holds the "
        "paper's rows and a 'not evaluated' row per variant and episode set; no figure is drawn."
    )

# %% [markdown]
# ## The table: share of episodes % [Wilson 95%] episodes with the label / episodes

# %%
table = rb.wide(records, COLUMNS, reported_table=R.FAILURE, keys=("episodes",))
with pd.option_context("display.max_columns", None, "display.width", 250):
    display(rb.write_table(table, out, "failure"))
seeds = rb.wide(records, COLUMNS, keys=("episodes",), text=rb.seed_text)
display(rb.write_table(seeds, out, "failure_seeds"))
pd.DataFrame(records).to_csv(out / "failure_cells.csv", index=False)

# %% [markdown]
# **Caption.** How each variant's episodes ended: the perturbation episodes (every dimension,
# sub-dimension and level evaluated) and, apart, the nominal rollouts. The shares of one row
# sum to one (`Clarify` is ours; the paper has no such column). The paper does not say which
# episodes its table counts; its rows are printed as reported, for reference. The labels say
# where an episode went wrong, not why: a planning failure may be a perception error that
# never brought the gripper near the object. The second table resamples training seeds.

# %% [markdown]
# ## Outcome shares dimension by dimension (perturbation episodes)

# %%
by_dim = rb.failure_modes(results_dir, by_dimension=True)
dims = rb.wide([r for r in by_dim if r["variant"] in evaluated], COLUMNS, keys=("dimension",))
if dims:
    display(rb.write_table(dims, out, "failure_by_dimension"))
else:
    print("no perturbation rows: nothing to break down")

# %%
if evaluated:
    cells = pd.DataFrame([r for r in records if r["status"] != rb.NOT_EVALUATED])
    bars = (
        cells.pivot_table(
            index=["episodes", "variant"], columns="column", values="rate", sort=False
        ).fillna(0)
        * 100
    )
    reported = rb.reported_values(R.FAILURE)
    for name in R.rows(R.FAILURE):
        bars.loc[("reported (paper)", name), :] = [reported.get((name, c), 0) for c in bars]
    order = [c for c in COLUMNS if c in bars.columns]
    fig, ax = plt.subplots(figsize=(9, 0.45 * len(bars) + 1.5))
    bars[order].iloc[::-1].plot.barh(stacked=True, ax=ax, width=0.7)
    oracle = {v: " (oracle perception)" for v in evaluated if rb.label(v) == rb.ORACLE}
    n = cells.groupby(["episodes", "variant"]).n.first().to_dict()
    names = [
        f"{e}: {v}{oracle.get(v, '')}" + (f" (n={n[e, v]})" if (e, v) in n else "")
        for e, v in bars.index[::-1]
    ]
    ax.set_yticklabels(names)
    ax.set_xlabel("% of episodes")
    ax.set_ylabel("")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1, 1))
    rb.save_figure(fig, out, "failure")
    plt.show()

# %% [markdown]
# **Caption.** The table's shares as stacked bars, ours (per episode set) and the paper's
# rows as reported. It shows which failure dominates each model; the intervals are in the
# tables above, not on the bars.
