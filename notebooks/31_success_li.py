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
# # fig:success_LI: success and language ignorance of pi_fast conditioned on L, s_t or g_t
#
# The three variants `cond_L`, `cond_s` and `cond_g` give pi_fast identical inputs (O_t as a
# DeepSets encoding of the GSM entities, and q_t) except the conditioning vector: the
# instruction embedding L, Embed_sym(s_t), or SACA's grounded entity g_t. Read through
# `progal.reporting.results`, from three kinds of file, each labelled with its split:
#
# - nominal success of the final rollouts (`rollouts/<variant>/seed<k>/<suite>.json`, the
#   evaluation block's scenes), pooled over suites and training seeds, Wilson 95%;
# - the ablations' validation curves (`ablations/<variant>/<point>/point.json`, validation
#   scenes, one training seed), the success of each snapshot with its Wilson interval;
# - Lambda per instruction type (`eval/language_ignorance/evaluation/<variant>/seed<k>.json`),
#   pooled over seeds, with the percentile bootstrap over scenes.
#
# The paper's figure holds no numbers in its source, so there is no reported value to draw.

# %%
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import display

from progal.evaluation.language_ignorance import TYPES
from progal.reporting.results import (
    EVALUATED,
    SUCCESS_LI_VARIANTS,
    expected,
    fmt,
    li_files,
    li_pooled,
    nominal_success,
    validation_success,
    write_figure,
    write_table,
)

# %% tags=["parameters"]
# The profile's results directory (rollouts/, ablations/ and eval/language_ignorance/).
results_dir: str = "results/default"
# Where the table (CSV, LaTeX) and the figure (PNG, PDF) are written.
out_dir: str = "results/default/success-li"

# %%
want = expected(results_dir)
variants = list(SUCCESS_LI_VARIANTS)
success = pd.DataFrame(nominal_success(results_dir, variants, want)).reindex(
    columns=["variant", "status", "split", "seeds", "successes", "n", "rate", "low", "high"]
)
curves = pd.DataFrame(validation_success(results_dir, variants))
lam = pd.DataFrame(li_pooled(li_files(results_dir, variants, "evaluation", want))).reindex(
    columns=["variant", "status", "split", "seeds", "type", "scenes", "k", "lambda", "low", "high"]
)
measured = lam.dropna(subset=["lambda"])
for v in variants:
    s = success[success.variant == v].status.iloc[0]
    c = f"{(curves.variant == v).sum()} snapshots" if len(curves) else "none"
    li = lam[lam.variant == v].status.iloc[0]
    print(
        f"{v} (pi_fast on {SUCCESS_LI_VARIANTS[v]}): final rollouts: {s}; validation curve: "
        f"{c}; Lambda: {li}"
    )

# %% [markdown]
# ## The table

# %%
rows = []
for v in variants:
    row = {"variant": v, "conditioned on": SUCCESS_LI_VARIANTS[v]}
    s = success[success.variant == v].iloc[0]
    row["success, evaluation scenes (Wilson 95%)"] = (
        f"{int(s.successes)}/{int(s.n)} {fmt(s.rate, s.low, s.high)} "
        f"(seeds {s.seeds}; split {s.split})"
        if s.status == EVALUATED
        else s.status
    )
    mine = curves[curves.variant == v] if len(curves) else curves
    if len(mine):
        last = mine.sort_values("steps").groupby("point").tail(1)
        row["success, validation scenes, last snapshot (Wilson 95%)"] = "; ".join(
            f"{r.successes}/{r.episodes} {fmt(r.rate, r.wilson_low, r.wilson_high)} "
            f"({r.point}, {r.steps} steps)"
            for r in last.itertuples()
        )
    else:
        row["success, validation scenes, last snapshot (Wilson 95%)"] = (
            f"no ablation curve yet (no ablations/{v}/<point>/point.json)"
        )
    for kind in TYPES:
        hit = measured[(measured.variant == v) & (measured.type == kind)]
        row[f"Lambda {kind}, evaluation scenes (bootstrap 95%)"] = (
            fmt(hit["lambda"].iloc[0], hit.low.iloc[0], hit.high.iloc[0])
            if len(hit)
            else (
                f"no {kind} probes in the files"
                if v in set(measured.variant)
                else lam[lam.variant == v].status.iloc[0]
            )
        )
    rows.append(row)
table = pd.DataFrame(rows)
write_table(table, out_dir, "success_li")
with pd.option_context("display.max_colwidth", 120, "display.width", 250):
    display(table.T)

# %% [markdown]
# **Caption.** For pi_fast conditioned on L, s_t or g_t: nominal success of the final
# rollouts (evaluation scenes, every suite and training seed pooled), the validation success
# at the last snapshot of each ablation curve (validation scenes, the sweep's point, one
# seed), and the language-ignorance index per instruction type (evaluation scenes; lower:
# the instruction changes the first action more). The splits are never mixed in one cell.
# It shows whether conditioning on the grounded entity buys success and instruction
# sensitivity over conditioning on the raw instruction or the symbolic sub-goal; it does not
# show the paper's numbers (its figure has none in the source), and the validation curves
# are one training seed each.

# %% [markdown]
# ## The figure

# %%
fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
x = np.arange(len(variants))
labels = [f"{v}\n(on {SUCCESS_LI_VARIANTS[v]})" for v in variants]
ax = axes[0]
done = success[success.status == EVALUATED]
if len(done):
    idx = [variants.index(v) for v in done.variant]
    err = np.array([done.rate - done.low, done.high - done.rate], float)
    ax.errorbar(
        np.array(idx) - 0.1,
        done.rate.to_numpy(float),
        yerr=err,
        fmt="o",
        capsize=4,
        label="evaluation scenes (final rollouts)",
    )
if len(curves):
    last = curves.sort_values("steps").groupby(["variant", "point"]).tail(1)
    idx = [variants.index(v) for v in last.variant]
    err = np.array([last.rate - last.wilson_low, last.wilson_high - last.rate])
    ax.errorbar(
        np.array(idx) + 0.1,
        last.rate.to_numpy(),
        yerr=err,
        fmt="s",
        capsize=4,
        label="validation scenes (ablation curve, last snapshot)",
    )
drawn = set(done.variant) | (set(curves.variant) if len(curves) else set())
for i, v in enumerate(variants):
    if v not in drawn:
        ax.text(i, 0.5, "not evaluated yet", ha="center", rotation=90, fontsize=8)
ax.set_xticks(x, labels)
ax.set_xlim(-0.5, len(variants) - 0.5)
ax.set_ylim(-0.03, 1.03)
ax.set_ylabel("nominal success (Wilson 95%)")
ax.set_title("success")
if drawn:
    ax.legend(fontsize=7)

ax = axes[1]
kinds = list(TYPES)
for j, kind in enumerate(kinds):
    hit = measured[measured.type == kind]
    idx = np.array([variants.index(v) for v in hit.variant]) + 0.2 * (j - 1)
    err = np.array([hit["lambda"] - hit.low, hit.high - hit["lambda"]], float)
    ax.errorbar(idx, hit["lambda"].to_numpy(float), yerr=err, fmt="o", capsize=4, label=kind)
if measured.empty:
    ax.text(0.5, 0.5, "not evaluated yet", ha="center", va="center", transform=ax.transAxes)
else:
    ax.legend(fontsize=7)
ax.set_xticks(x, labels)
ax.set_xlim(-0.5, len(variants) - 0.5)
ax.set_ylim(-0.03, 1.03)
ax.set_ylabel("Lambda (bootstrap 95%; lower: language matters)")
ax.set_title("language ignorance, evaluation scenes")

ax = axes[2]
if len(curves):
    for (v, point), rows_ in curves.groupby(["variant", "point"]):
        err = np.array([rows_.rate - rows_.wilson_low, rows_.wilson_high - rows_.rate])
        ax.errorbar(
            rows_.steps.to_numpy(),
            rows_.rate.to_numpy(),
            yerr=err,
            marker="o",
            capsize=3,
            label=f"{v} {point}",
        )
    steps = sorted(set(curves.steps))
    ax.set_xscale("log", base=2)
    ax.set_xticks(steps, [str(s) for s in steps])
    ax.minorticks_off()
    ax.legend(fontsize=7)
else:
    ax.text(0.5, 0.5, "no ablation curve yet", ha="center", va="center", transform=ax.transAxes)
ax.set_ylim(-0.03, 1.03)
ax.set_xlabel("training steps")
ax.set_ylabel("validation success (Wilson 95%)")
ax.set_title("validation curves (one seed)")
write_figure(fig, out_dir, "success_li")
plt.show()

# %% [markdown]
# **Caption.** Left: nominal success per variant, the final rollouts (circles, evaluation
# scenes) and the last validation snapshot of each ablation curve (squares, validation
# scenes). Middle: Lambda per instruction type on the evaluation scenes. Right: the
# validation curves against training steps. It shows success and instruction sensitivity
# side by side for the three conditioning vectors; it does not show the full model (its own
# rows are in tab:libero-robustness and tab:core), and points of different splits are not
# comparable with each other.
