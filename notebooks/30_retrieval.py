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
# # tab:core: entity retrieval (Recall@K with N candidates) and language ignorance (Lambda)
#
# Reads, through `progal.reporting.results`, the files of `progal retrieval`
# (`eval/retrieval/<variant>.json`: Recall@K from SACA's logits on validation frames, exact
# over the draw of negatives, `progal.evaluation.metrics.recall_at_k`) and of `progal
# language-ignorance` (`eval/language_ignorance/<split>/<variant>/seed<k>.json`: Lambda per
# instruction type with a percentile bootstrap over scenes,
# `progal.evaluation.language_ignorance.lambda_index`). The variants are those
# `progal.evaluation.plan.EVALUATIONS` runs through each; the paper's rows come from
# `progal.reporting.reported`. Missing files are rows that say so.

# %%
import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import display

from progal.evaluation.plan import EVALUATIONS
from progal.reporting import reported as R
from progal.reporting.results import (
    EVALUATED,
    core_table,
    expected,
    fmt,
    li_files,
    li_per_seed,
    li_pooled,
    reported_rows,
    retrieval_rows,
    retrieval_variants,
    write_figure,
    write_table,
)

# %% tags=["parameters"]
# The profile's results directory (the files are under <results_dir>/eval).
results_dir: str = "results/default"
# Where the tables (CSV, LaTeX) and the figure (PNG, PDF) are written.
out_dir: str = "results/default/retrieval"

# %%
want = expected(results_dir)
variants = list(dict.fromkeys([*EVALUATIONS["retrieval"], *EVALUATIONS["language_ignorance"]]))
retrieval = pd.DataFrame(retrieval_rows(results_dir, EVALUATIONS["retrieval"], want))
li_read = {
    split: li_files(results_dir, EVALUATIONS["language_ignorance"], split, want)
    for split in ("evaluation", "validation")
}
li = {split: li_pooled(files) for split, files in li_read.items()}
core = pd.DataFrame(core_table(retrieval.to_dict("records"), li["evaluation"], variants))
display(core[["variant", "paper_row", "retrieval", "language ignorance"]])

# %% [markdown]
# ## The table
# Recall@K of each variant's own checkpoint against marginal negatives (e+ keys of other
# episodes' frames: the protocol of Thm. 1), on validation frames, with the Wilson 95% interval
# over the queries; Lambda of the final evaluation's scenes, pooled over the training seeds,
# with its bootstrap 95% interval. Lower Lambda: the instruction changes the action more.

# %%
CELLS = [*R.RETRIEVAL_COLUMNS, *R.LI_COLUMNS]
ours = pd.DataFrame(
    {
        "source": "ours",
        "row": core.variant,
        "paper_row": core.paper_row,
        "retrieval (validation frames)": core.retrieval,
        "LI (evaluation scenes)": core["language ignorance"],
        **{
            c: [fmt(r[c], r[f"{c} low"], r[f"{c} high"], 2) for _, r in core.iterrows()]
            for c in CELLS
        },
    }
)
paper = pd.DataFrame(reported_rows(R.CORE)).assign(paper_row=lambda d: d.row)
for c in CELLS:
    paper[c] = paper[c].map(lambda v: f"{v:g}")
table = pd.concat([ours, paper], ignore_index=True).fillna("-")
write_table(table, out_dir, "core")
with pd.option_context("display.max_columns", None, "display.width", 250):
    display(table)

# %% [markdown]
# **Caption.** Entity retrieval (R@1 and R@5 among N = 8 candidates, R@1 among 16 and 32) and
# the language-ignorance index per instruction type (Simple, Spatial, Relational) of every
# variant the plan runs, and the paper's four rows ("reported"). It shows whether SACA's
# query singles out the instructed entity among entities drawn from other scenes, and how
# much the first action chunk depends on the instruction. Retrieval scores the candidates
# by SACA's logits, and for Base VLA (the OpenVLA row), which has no SACA, by the attention
# mass its instruction tokens put on each candidate's footprint (the projected box of the
# GSM entity: a box, not the entity's mask); the candidates are the GSM entities of the
# learned detector for every main row, so both scorers rank the same entities. The paper
# does not say how its OpenVLA cells were scored. It does not show retrieval for Base OFT,
# cond_L or cond_s (no entity scores), and our Lambda classes an action by the direction of
# its first chunk (8 sectors), which can only under-state how much the instruction changes
# it. The retrieval split (validation frames) and the LI split (the evaluation block)
# differ, as labelled.

# %% [markdown]
# ## Retrieval, every file: in-scene hard negatives and other checkpoints
# Hard negatives are the other entities of the same frame (the set the GAC loss contrasts);
# N is what the scene holds. Files named `<variant>_<sha12>.json` are other checkpoints of
# the variant (a sweep point's, for example), and variants outside the retrieval plan are
# development runs: both are shown here, labelled, and never in the table above.

# %%
files = pd.DataFrame(retrieval_rows(results_dir, retrieval_variants(results_dir), want))
files = files[files.status == EVALUATED]
if files.empty:
    print("No retrieval file under", f"{results_dir}/eval/retrieval.")
    detail = files
else:
    detail = files.astype({"n": int, "k": int, "queries": int}).assign(
        recall_wilson95=lambda d: [fmt(r.recall, r.low, r.high) for r in d.itertuples()]
    )[
        [
            "variant",
            "checkpoint",
            "split",
            "detector",
            "scorer",
            "negatives",
            "n",
            "k",
            "queries",
            "recall",
            "low",
            "high",
            "recall_wilson95",
            "file",
        ]
    ]
    with pd.option_context("display.max_rows", None, "display.width", 250):
        display(detail)
write_table(detail, out_dir, "retrieval_files")

# %%
marginal = detail[detail.negatives == "marginal"] if "negatives" in detail else detail
if len(marginal):
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for (variant, checkpoint), rows in marginal[marginal.k == 1].groupby(["variant", "checkpoint"]):
        rows = rows.sort_values("n")
        err = [rows.recall - rows.low, rows.high - rows.recall]
        ax.errorbar(
            rows.n, rows.recall, yerr=err, marker="o", capsize=3, label=f"{variant} ({checkpoint})"
        )
        ax.plot(rows.n, 1 / rows.n, "k:", lw=1)
    ax.set_xscale("log", base=2)
    ax.set_xticks([8, 16, 32], ["8", "16", "32"])
    ax.set_xlabel("N (candidates; dotted: chance 1/N)")
    ax.set_ylabel("R@1 (Wilson 95%)")
    ax.set_ylim(0, 1.02)
    ax.set_title("entity retrieval, validation frames")
    ax.legend(fontsize=7)
    write_figure(fig, out_dir, "recall_at_1")
    plt.show()

# %% [markdown]
# **Caption.** R@1 against the number of candidates for every retrieval file, with chance
# (1/N) dotted. It shows how retrieval degrades as the candidate set grows; it does not show
# R@5, in the tables.

# %% [markdown]
# ## Language ignorance, every seed and split

# %%
per_seed = pd.DataFrame(
    [{"scenes of": split, **r} for split, files in li_read.items() for r in li_per_seed(files)]
)
per_seed = per_seed.astype({c: "Int64" for c in ("scenes", "k") if c in per_seed})
found = per_seed[per_seed.status == EVALUATED]
for split, files in li_read.items():
    print(
        f"{split} scenes: {sum(doc is not None for _, _, _, doc, _ in files)} of "
        f"{len(files)} (variant, seed) files"
    )
if len(found):
    with pd.option_context("display.max_rows", None, "display.width", 250):
        display(found)
pooled_validation = pd.DataFrame(li["validation"])
if "lambda" in pooled_validation:
    print("validation scenes (development runs, not the table's numbers):")
    display(pooled_validation.dropna(subset=["lambda"]))
write_table(per_seed, out_dir, "language_ignorance_per_seed")

# %% [markdown]
# **Caption.** Lambda of each (variant, training seed, instruction type) as its file holds it,
# with the file's bootstrap interval over that seed's scenes, for the final evaluation's
# scenes and, where development runs left them, validation scenes (labelled; they are not in
# the table). It shows the spread over seeds that the pooled table hides; it does not show
# the probes' actions (the files hold them, per scene).
