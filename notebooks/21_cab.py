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
# # tab:cab-ambiguity: ambiguity detection and clarification on CAB, per variant and gate
#
# Reads, through `progal.reporting.results`, every `eval/cab/<variant>/seed<k>_metrics.json`
# that `progal cab-eval` wrote (the gates fitted on CAB's val split; with `--final`, the
# metrics scored on test): AUROC, AUPR, ECE, Cov@95, FPR@95, Clar@Ambig, Unambig SR, Total and
# AURC as `progal.evaluation.metrics` defines them. The variants are those
# `progal.evaluation.plan.EVALUATIONS["cab"]` compares; the paper's rows come from
# `progal.reporting.reported`. A variant or seed without its file is a row that says so.
# Nothing is computed here but means over seeds, pooled counts and their Wilson intervals.

# %%
import pandas as pd
from IPython.display import display

from progal.reporting import reported as R
from progal.reporting.results import (
    CAB_COLUMNS,
    EVALUATED,
    cab_per_seed,
    cab_summary,
    expected,
    fmt,
    reported_rows,
    write_table,
)

# %% tags=["parameters"]
# The profile's results directory (the CAB files are under <results_dir>/eval/cab).
results_dir: str = "results/default"
# Where the tables (CSV, LaTeX) are written.
out_dir: str = "results/default/cab"

# %%
want = expected(results_dir)
per_seed = pd.DataFrame(cab_per_seed(results_dir, want=want))
COUNTS = ["n", "n_ambiguous", "clarified_ambiguous", "unambiguous_done", "planner_refusals"]
per_seed = per_seed.astype({c: "Int64" for c in COUNTS if c in per_seed})
summary = pd.DataFrame(cab_summary(per_seed.to_dict("records")))
done = per_seed[per_seed.status == EVALUATED]
files = done.file.nunique() if len(done) else 0
runs = len(per_seed[["variant", "seed"]].drop_duplicates())
print(f"profile {want.profile}, seeds {list(want.seeds)}: {files} CAB metrics files of {runs}")
display(summary[["variant", "gate", "paper_row", "status", "seeds", "scored_on"]])

# %% [markdown]
# ## The table: each (variant, gate) row beside the paper's rows
# Our rows: the mean over the evaluated training seeds (each seed's network scored on the same
# split); Clar@Ambig and Unambig SR as clarified / ambiguous and done / unambiguous instructions
# pooled over those seeds, with the Wilson 95% interval. `paper_row` names the paper's row a
# (variant, gate) stands for; the other gate rows are extra, labelled rows (`calibrated_gamma`
# reads |Gamma(s_t)|, CAB's own ambiguity rule, and is never ProGAL's row).

# %%
RATES = {"clar_at_ambig", "unambig_sr"}


def cell(row: pd.Series, key: str) -> str:
    """A summary cell as text: k/n rate [Wilson 95%] for the rates, the seeds' mean else."""
    if not row["seeds"]:
        return "-"
    if key in RATES and pd.notna(row[f"{key}_n"]):
        k, n = int(row[f"{key}_k"]), int(row[f"{key}_n"])
        return f"{k}/{n} {fmt(row[key], row[f'{key}_low'], row[f'{key}_high'], 2)}"
    return fmt(None if pd.isna(row[key]) else row[key], digits=1 if key == "ece_percent" else 3)


ours = pd.DataFrame(
    {
        "source": [f"ours, {s}" if s else "ours" for s in summary.scored_on],
        "row": summary.variant + " / " + summary.gate,
        "paper_row": summary.paper_row,
        "status": summary.status,
        "seeds": summary.seeds,
        **{
            name: [cell(r, key) for _, r in summary.iterrows()] for key, name in CAB_COLUMNS.items()
        },
    }
)
paper = pd.DataFrame(reported_rows(R.CAB)).assign(paper_row=lambda d: d.row, status="reported")
for name in (*R.CAB_COLUMNS, R.CAB_TOTAL):
    paper[name] = paper[name].map(lambda v: f"{v:g}")
table = pd.concat([ours, paper], ignore_index=True).fillna("-")
write_table(table, out_dir, "cab")
with pd.option_context("display.max_columns", None, "display.width", 250):
    display(table)

# %% [markdown]
# **Caption.** Ambiguity detection (AUROC, AUPR, FPR@95), calibration (ECE, top-label, 15
# bins, in percent; "-" where the gate's score is not a probability, such as Base VLA's raw
# action-token entropy, and then Total is "-" too: it averages all seven), selective prediction
# (Cov@95, AURC: acting on the least ambiguous instructions first) and the clarify decision
# (Clar@Ambig, Unambig SR at the gate's threshold chosen on val) of every evaluated (variant,
# gate), and the paper's four rows ("reported"). The split each row was scored on is in its
# source: `test` for the final evaluation; `val` is the split the gates were fitted on, an
# in-sample number. It shows how well each gate separates ambiguous from unambiguous
# instructions on our generated benchmark; it does not show the paper's scenes (ours are
# ManiSkill primitives), and Total follows the normalisation in
# `progal.evaluation.metrics.cab_total`, which the paper does not state. The seeds' means
# hide their spread: the per-seed table below has every number, and `*_spread` columns of
# `cab_summary.csv` the range over seeds.

# %% [markdown]
# ## Every seed's numbers, as the files hold them

# %%
keep = [
    "variant",
    "gate",
    "seed",
    "status",
    "scored_on",
    "n",
    "n_ambiguous",
    "aupr_chance",
    *CAB_COLUMNS,
    "threshold",
    "clarified_ambiguous",
    "unambiguous_done",
    "planner_refusals",
    "file",
]
seeds_table = per_seed.reindex(columns=keep)
write_table(seeds_table, out_dir, "cab_per_seed")
write_table(summary, out_dir, "cab_summary")
missing = seeds_table[seeds_table.status != EVALUATED]
print(
    f"{len(missing)} (variant, seed, gate) rows not evaluated:",
    "; ".join(sorted(set(missing.status))) or "none",
)
with pd.option_context("display.max_rows", None, "display.max_columns", None, "display.width", 250):
    display(seeds_table[seeds_table.status == EVALUATED])

# %% [markdown]
# **Caption.** One row per (variant, training seed, gate): the metrics file's numbers, the
# instructions scored (`n`, of them ambiguous `n_ambiguous`; AUPR's chance level is their
# share), the clarify threshold the gate chose on val, and the pi_slow refusals (instructions
# the planner could not parse, which clarify whatever the gate says and score as most
# ambiguous). It shows what the table's means are made of; it does not show the
# per-instruction rows (`seed<k>_test.json`), which the risk-coverage notebook draws.
