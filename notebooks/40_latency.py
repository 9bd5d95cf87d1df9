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
# # tab:latency: per-component latency and throughput, on the machine that timed it
#
# Reads, through `progal.reporting.results.latency_rows`, every `eval/latency/<variant>.json`
# that `progal latency` wrote: the frame-weighted mean milliseconds of each component the
# agent times (detector, GSM, SACA, pi_fast for ProGAL; backbone and policy for the image
# baselines), the whole agent call, the simulator's render, the frames per second of render
# plus agent, and control steps per second over whole episodes, over nominal validation
# episodes. The variants are `progal.evaluation.plan.EVALUATIONS["latency"]`; the paper's
# numbers come from `progal.reporting.reported` (its own hardware, not ours).

# %%
import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import display

from progal.reporting import reported as R
from progal.reporting.results import (
    EVALUATED,
    LATENCY_PAPER_COLUMNS,
    expected,
    latency_rows,
    write_figure,
    write_table,
)

# %% tags=["parameters"]
# The profile's results directory (the latency files are under <results_dir>/eval/latency).
results_dir: str = "results/default"
# Where the table (CSV, LaTeX) and the figure (PNG, PDF) are written.
out_dir: str = "results/default/latency"

# %%
want = expected(results_dir)
rows = pd.DataFrame(latency_rows(results_dir, want=want)).reindex(
    columns=[
        "variant",
        "status",
        "component",
        "value",
        "unit",
        "paper_column",
        "episodes",
        "machine",
        "file",
    ]
)
done = rows[rows.status == EVALUATED]
for variant, part in rows.groupby("variant", sort=False):
    s = part.status.iloc[0]
    print(
        f"{variant}: "
        + (
            f"{int(part.episodes.iloc[0])} episodes on {part.machine.iloc[0]}"
            if s == EVALUATED
            else s
        )
    )
machines = sorted(set(done.machine))
if len(machines) > 1:
    print(f"NOT comparable across variants: timed on {len(machines)} machines {machines}")
elif machines:
    print(f"every variant timed on one machine: {machines[0]}")

# %% [markdown]
# ## The table
# One column per variant (its mean over the frames of its episodes), and the paper's mean
# and standard deviation where a component of ours stands for one of the paper's columns.
# The paper's Total is the sum of its four components; ours (`agent`) is the whole act call
# timed around them (also the planner's parse and the embeddings).

# %%
paper = {(c.row, c.column): c.value for c in R.LATENCY_TABLE}
fps = R.cell(R.LATENCY, "throughput", "FPS", "caption").value
components = list(dict.fromkeys([*LATENCY_PAPER_COLUMNS, "render", *done.component]))
table = pd.DataFrame({"component": components})
units = dict(zip(done.component, done.unit, strict=True))
table["unit"] = [units.get(c, "") for c in components]
for variant in dict.fromkeys(rows.variant):
    mine = done[done.variant == variant].set_index("component").value
    status = rows[rows.variant == variant].status.iloc[0]
    table[f"{variant} (ours)"] = [
        f"{mine[c]:.2f}"
        if c in mine.index and pd.notna(mine[c])
        else ("-" if status == EVALUATED else "not evaluated yet")
        for c in components
    ]
table["paper column"] = [LATENCY_PAPER_COLUMNS.get(c, "") for c in components]
table["reported mean (paper)"] = [
    f"{fps:g}" if col == "FPS" else (f"{paper[('mean', col)]:g}" if col else "")
    for col in table["paper column"]
]
table["reported sd (paper)"] = [
    f"{paper[('sd', col)]:g}" if ("sd", col) in paper else "" for col in table["paper column"]
]
write_table(table, out_dir, "latency")
with pd.option_context("display.width", 250):
    display(table)
write_table(rows, out_dir, "latency_files")

# %% [markdown]
# **Caption.** Mean milliseconds per frame of each timed component, frames per second of the
# control loop (render plus agent) and control steps per second over whole episodes, for each
# evaluated variant on the machine named above, beside the paper's means and standard
# deviations ("reported", measured on the paper's hardware over its 100 episodes). It shows
# where our agent spends its time and how the variants compare on one machine; it does not
# show a speed comparable with the paper's (different hardware, a CPU here), nor a spread
# over frames (`progal latency` records means only), and the image baselines' components
# (backbone, policy) have no counterpart among the paper's columns.

# %%
ms = done[done.unit == "ms/frame"] if len(done) else done
if len(ms):
    fig, ax = plt.subplots(figsize=(6, 3.6))
    wide = ms.pivot(index="variant", columns="component", values="value")
    parts = [c for c in wide.columns if c not in ("agent", "render")]
    wide[parts].plot.barh(stacked=True, ax=ax)
    if "agent" in wide:
        ax.scatter(
            wide["agent"],
            range(len(wide)),
            color="k",
            marker="|",
            s=300,
            zorder=3,
            label="agent (whole call)",
        )
    ax.set_xlabel("ms per frame (mean)")
    ax.set_title(f"latency, {' / '.join(sorted(set(ms.machine)))}", fontsize=8)
    ax.legend(fontsize=7)
    write_figure(fig, out_dir, "latency")
    plt.show()
else:
    print("No latency file under", f"{results_dir}/eval/latency: nothing to draw.")

# %% [markdown]
# **Caption.** The timed components of each variant stacked, and the whole agent call
# (black tick) for comparison. It shows the components' shares on this machine; the render is
# left out (it is the simulator's, the same for every variant).
