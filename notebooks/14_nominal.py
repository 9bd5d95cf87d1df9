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
# # Nominal success of every variant: the ablations, the controls and the baselines
#
# Reads the final nominal rollouts (`rollouts/<variant>/seed<k>/<suite>.json`, written by
# the workflow's `rollout_nominal` rule: `progal rollout --split evaluation`) through
# `progal.reporting.results.ablation_table`, the same pooling as `progal nominal --variant
# all`. Per variant: the config fields it changes against its reference (`progal variants`;
# a test fails any ablation that changes more than its name says), success per suite, over
# all four suites with the Wilson 95% interval of the pooled episodes, and across training
# seeds rliable's stratified bootstrap interval and the IQM of the (seed, suite) rates.
# The paper's section "Ablation Studies" reports no success numbers for its ablations, so no
# reported rows stand beside these.

# %%
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import display

from progal.envs.episode import SUITE_NAMES
from progal.reporting.results import EVALUATED, ablation_table, fmt, write_figure, write_table

# %% tags=["parameters"]
# The profile's results directory (rollouts/).
results_dir: str = "results/default"
# Where the table (CSV, LaTeX) and the figure (PNG, PDF) are written.
out_dir: str = "results/default/nominal"

# %%
rows = pd.DataFrame(ablation_table(results_dir))
done = rows[rows.status == EVALUATED] if "status" in rows else rows.iloc[:0]
for r in rows.itertuples():
    print(f"{r.variant}: {r.status}")

# %% [markdown]
# ## The table: nominal success, evaluation scenes

# %%
table = []
for r in rows.to_dict("records"):
    row = {"variant": r["variant"], "against": r["against"], "config diff": r["config diff"]}
    if r["status"] != EVALUATED:
        row["status"] = r["status"]
        table.append(row)
        continue
    row["status"] = f"split {r['split']}; seeds {r['seeds']}"
    for suite in SUITE_NAMES:
        rate, n = r.get(f"{suite} rate"), r.get(f"{suite} n")
        row[suite] = "-" if rate is None else f"{fmt(rate)} (n {int(n)})"
    row["all (Wilson 95%)"] = f"{r['successes']}/{r['n']} {fmt(r['rate'], r['low'], r['high'])}"
    seed_ci = r.get("seed_low")
    row["all, seeds bootstrap 95%"] = (
        "fewer than two seeds"
        if seed_ci is None or pd.isna(seed_ci)
        else fmt(r["rate"], r["seed_low"], r["seed_high"])
    )
    row["IQM"] = "-" if r.get("iqm") is None or pd.isna(r.get("iqm")) else fmt(r["iqm"])
    table.append(row)
table = pd.DataFrame(table)
write_table(table, out_dir, "nominal")
with pd.option_context("display.max_colwidth", 90, "display.width", 250):
    display(table)

# %% [markdown]
# **Caption.** Nominal success of each variant on the evaluation block's scenes, pooled over
# the four suites and the training seeds named in its row; `config diff` is everything its
# config changes against the reference in `against` (the ablation's name says why). The Wilson
# interval is over the pooled episodes; the seeds bootstrap interval resamples training seeds
# within each suite (the spread a rerun with other seeds would show); the IQM is the
# interquartile mean of the per-(seed, suite) rates. `entropy_only` rolls out the full
# model's network with another clarify gate, so on nominal scenes, where nothing is ambiguous,
# it differs from `progal` only where that gate fires. `progal_oracle` (and
# `base_oft_oracle`) perceive through the simulator's segmentation: controls, not rows to
# compare with the paper. A variant without rollout files has a status and no number. The
# table does not show robustness under perturbations (the robustness notebook) or why
# episodes failed (the failure-mode notebook).

# %% [markdown]
# ## The figure

# %%
fig, ax = plt.subplots(figsize=(11, 3.8))
names = list(rows.variant)
x = np.arange(len(names))
if len(done):
    idx = np.array([names.index(v) for v in done.variant])
    rate = done.rate.to_numpy(float)
    ax.errorbar(
        idx - 0.12,
        rate,
        yerr=np.array([rate - done.low.to_numpy(float), done.high.to_numpy(float) - rate]),
        fmt="o",
        capsize=4,
        label="pooled episodes (Wilson 95%)",
    )
    both = done.dropna(subset=["seed_low"])
    if len(both):
        j = np.array([names.index(v) for v in both.variant])
        r2 = both.rate.to_numpy(float)
        ax.errorbar(
            j + 0.12,
            r2,
            yerr=np.array(
                [r2 - both.seed_low.to_numpy(float), both.seed_high.to_numpy(float) - r2]
            ),
            fmt="s",
            capsize=4,
            label="training seeds (stratified bootstrap 95%)",
        )
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1, 1))
for i, v in enumerate(names):
    if v not in set(done.variant):
        ax.text(i, 0.5, "not evaluated yet", ha="center", rotation=90, fontsize=8)
ax.set_xticks(x, names, rotation=35, ha="right")
ax.set_xlim(-0.5, len(names) - 0.5)
ax.set_ylim(-0.03, 1.03)
ax.set_ylabel("nominal success, evaluation scenes")
ax.set_title("every variant, four suites pooled")
write_figure(fig, out_dir, "nominal")
plt.show()

# %% [markdown]
# **Caption.** The same success rates as the table, a point per variant: circles with the
# Wilson interval of the pooled episodes, squares with the bootstrap interval over training
# seeds (drawn where two or more seeds have rollouts). It shows which components the full
# model's nominal success depends on in this replication; it does not show the baselines'
# tuning (the learning-curves notebook) or any perturbation.
