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
# # Learning curves: validation success against training steps, and the training losses
#
# Reads, through `progal.reporting.curves`, every `point.json` of the profile's sweep
# (`sweep/<variant>/<point>/`) and of the ablations' own curves at the full model's point
# (`ablations/<variant>/<point>/`): the validation successes of each snapshot, with the Wilson
# 95% interval (statsmodels). Then every `losses.jsonl` the trainer wrote beside those runs
# and the checkpoints (the mean of each loss term over each logged window). Nothing is
# computed here but tables and plots of those files.

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import display

from progal.reporting.curves import (
    LOSS_GLOBS,
    POINT_GLOBS,
    loss_curves,
    superseded_files,
    validation_curves,
)

# %% tags=["parameters"]
# The profile's results directory (the points under sweep/ and ablations/, the loss logs).
results_dir: str = "results/default"
# Where the tables (CSV, LaTeX) and figures (PNG, PDF) are written.
out_dir: str = "results/default/learning-curves"

# %%
out = Path(out_dir)
out.mkdir(parents=True, exist_ok=True)
curves = pd.DataFrame(validation_curves(results_dir))
losses = pd.DataFrame(loss_curves(results_dir))
KEYS = ["source", "variant", "point"]


def save(fig, name: str) -> None:
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=150)
    fig.savefig(out / f"{name}.pdf", metadata={"CreationDate": None})  # same bytes each run


globs = ", ".join(pattern for _, pattern in POINT_GLOBS)
if curves.empty:
    print(f"No point.json under {results_dir} ({globs}): no sweep point or ablation has run.")
else:
    runs = curves.groupby(KEYS, sort=False)["steps"].agg(["count", "max"]).reset_index()
    print(f"{len(runs)} learning curves from {curves.file.nunique()} point files ({globs}):")
    display(runs.rename(columns={"count": "snapshots", "max": "cap (steps)"}))
print(
    "superseded runs under history/, not drawn:", ", ".join(superseded_files(results_dir)) or "none"
)

# %% [markdown]
# ## Validation success against training steps
# One line per run: the sweep's points (left), and the ablations' own curves (right) beside
# the full model's sweep curve at the same point (black). Bars: Wilson 95% intervals.

# %%
if not curves.empty:
    sources = list(dict.fromkeys(curves.source))
    fig, axes = plt.subplots(1, len(sources), figsize=(7 * len(sources), 4.2), squeeze=False)
    for ax, source in zip(axes[0], sources, strict=True):
        part = curves[curves.source == source]
        groups = list(part.groupby(["variant", "point"], sort=False))
        if source == "ablation":  # the full model's sweep curve at the ablations' point
            full = curves[
                (curves.source == "sweep")
                & (curves.variant == "progal")
                & curves.point.isin(part.point)
            ]
            groups = [(("progal (sweep)", p), rows) for p, rows in full.groupby("point")] + groups
        for i, ((variant, point), rows) in enumerate(groups):
            dodge = 2 ** (0.04 * (i - (len(groups) - 1) / 2))  # side by side on the log axis
            reference = variant == "progal (sweep)"
            label = variant if source == "ablation" else f"{variant} {point}"
            ax.errorbar(
                rows.steps * dodge,
                rows.rate,
                yerr=[rows.rate - rows.wilson_low, rows.wilson_high - rows.rate],
                marker="o",
                capsize=3,
                color="black" if reference else None,
                lw=2 if reference else 1,
                label=label,
            )
        steps = sorted(set(part.steps))
        ax.set_xscale("log", base=2)
        ax.set_xticks(steps, [str(s) for s in steps])
        ax.minorticks_off()
        ax.set_ylim(-0.03, 1.03)  # successes at 0 or 1 stay visible
        ax.set_xlabel("training steps")
        ax.set_ylabel("validation success (Wilson 95%)")
        points = ", ".join(sorted(set(part.point)))
        titles = {
            "sweep": "sweep points",
            "ablation": f"ablations at {points}",
            "plateau": "plateau records (past the cap; a fraction of the demos)",
        }
        ax.set_title(titles[source])
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1, 1))
    save(fig, "validation_curves")
    plt.show()

# %% [markdown]
# **Caption.** Each line is one training run (one seed, the sweep's; its snapshots are points
# along that run, not separate runs), scored on the validation scenes. It shows where
# validation success stops improving (the budget the sweep selects) and how each ablation
# learns next to the full model at equal steps. It does not show the spread over training
# seeds, and the intervals of one line are not independent (the same scenes at every step).

# %% [markdown]
# ## Training losses

# %%
if losses.empty:
    print(
        f"No losses.jsonl under {results_dir} ({', '.join(LOSS_GLOBS)}): no run there was "
        "trained with loss logging, so nothing to draw. Runs trained before the trainer "
        "logged its losses keep only their last batch's (final_losses in train.json); a run "
        "trained now writes losses.jsonl beside its checkpoint, a row every train.log_every "
        "steps, and this section draws it."
    )
else:
    terms = list(dict.fromkeys(losses.term))
    fig, axes = plt.subplots(1, len(terms) + 1, figsize=(4 * (len(terms) + 1), 3.6))
    for ax, term in zip(axes, terms, strict=False):
        for run, rows in losses[losses.term == term].groupby("run"):
            ax.plot(rows.step, rows.value, label=run)
        if (losses[losses.term == term].value > 0).all():
            ax.set_yscale("log")
        ax.set_xlabel("training steps")
        ax.set_title(f"{term} (mean over each window)")
    lr = losses.drop_duplicates(["run", "step"])
    for run, rows in lr.groupby("run"):
        axes[-1].plot(rows.step, rows.lr, label=run)
    axes[-1].set_xlabel("training steps")
    axes[-1].set_title("learning rate")
    axes[-1].legend(fontsize=6)
    save(fig, "loss_curves")
    plt.show()
    last = losses.sort_values("step").groupby(["run", "term"]).tail(1)
    summary = last.pivot(index="run", columns="term", values="value").reset_index()
    logged = (
        lr.groupby("run")
        .agg(rows=("step", "size"), last_step=("step", "max"), train_s=("seconds", "max"))
        .reset_index()
    )
    summary = logged.merge(summary, on="run")
    summary.to_csv(out / "loss_summary.csv", index=False)
    display(summary)

# %% [markdown]
# **Caption.** The training loss terms of each logged run, averaged over each window of
# `train.log_every` steps, and the learning-rate schedule (warm-up, cosine decay). It shows
# whether a run still descended where it stopped; it does not show held-out loss (the
# validation curves above are the held-out measure), and loss terms of different variants
# are different objectives, so their levels are not comparable.

# %% [markdown]
# ## The curves as a table

# %%
if not curves.empty:
    suites = [c for c in curves.columns if c.endswith(" successes")]
    table = curves.assign(
        success=curves.successes.astype(str) + "/" + curves.episodes.astype(str),
        wilson95=[
            f"[{lo:.3f}, {hi:.3f}]"
            for lo, hi in zip(curves.wilson_low, curves.wilson_high, strict=True)
        ],
    )[[*KEYS, "lr", "width", "chunk", "steps", "success", "rate", "wilson95", *suites, "file"]]
    table.to_csv(out / "validation_curves.csv", index=False)
    table.drop(columns="file").to_latex(
        out / "validation_curves.tex", index=False, float_format="%.3f"
    )
    with pd.option_context("display.max_rows", None, "display.width", 200):
        display(table)
