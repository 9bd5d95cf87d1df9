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
# # tab:cab-stats: the Custom Ambiguity Benchmark, recomputed from its data file
#
# The benchmark file (`results/cab/cab_v1.json`, rebuilt bit-identically by
# `progal cab build` from its seed) is read and summarised by `progal.envs.cab.stats`, beside
# the paper's reported column. Nothing here is typed by hand.

# %%
from pathlib import Path

import pandas as pd
from IPython.display import display

from progal.envs.cab import CAB_PATH, load_cab, stats

# %% tags=["parameters"]
# The profile's results directory (unused: the benchmark file is shared by every profile).
results_dir: str = "results/default"
# Where the table (CSV, LaTeX) is written.
out_dir: str = "results/default/cab-stats"

# %%
out = Path(out_dir)
out.mkdir(parents=True, exist_ok=True)
table = pd.DataFrame(stats(load_cab(CAB_PATH))).rename(columns={"value": "ours"})
table.to_csv(out / "cab_stats.csv", index=False)
table.to_latex(out / "cab_stats.tex", index=False)
display(table)

# %% [markdown]
# **Caption.** Our benchmark's statistics against the paper's tab:cab-stats ("reported").
# It shows that the generated scenes and instructions follow the paper's design; it does not
# show that our scenes look like the paper's (primitives in ManiSkill, not LIBERO assets).
