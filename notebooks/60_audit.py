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
# # Audit: the paper's reported numbers checked against each other
#
# Every row compares what the paper's own numbers or definitions lead one to expect with
# what the paper prints (tab:cab-ambiguity, tab:latency-singlecol, tab:libero-robustness,
# tab:robustness_breakdown, tab:failure_modes, tab:cab-stats, the retrieval /
# language-ignorance table, the abstract and sections 3-5 and the supplement). The logic
# lives in `progal.reporting.audit`; this notebook only runs it and writes the table.

# %%
from dataclasses import asdict
from pathlib import Path

import pandas as pd
from IPython.display import display

from progal.reporting.audit import audit_table, write_audit

# %% tags=["parameters"]
# The profile's results directory. The audit reads no result of ours; the parameter is kept
# so that every notebook is called the same way by the workflow.
results_dir: str = "results/default"
# Where audit.csv and audit.json are written.
out_dir: str = "results/default/audit"

# %%
rows = audit_table()
out = Path(out_dir)
csv_path, json_path = write_audit(out, rows)
table = pd.DataFrame([asdict(r) for r in rows])
print(f"{len(table)} checks, {int((~table.agrees).sum())} disagree; wrote {csv_path}, {json_path}")

# %%
with pd.option_context("display.max_rows", None, "display.max_colwidth", 80):
    display(table[["check", "expected", "reported", "agrees", "tolerance"]])

# %% [markdown]
# **What the table shows.** Each check of the paper against itself: `expected` is what its
# other numbers or definitions imply, `reported` what it prints, `agrees` whether the two
# match within `tolerance` (half a unit of each printed digit, added worst-case; the rule is
# stated in `progal.reporting.audit`). Textual checks (definitions compared as written) have
# no tolerance and quote the paper's lines in `note` (in audit.csv / audit.json).
#
# **What it does not show.** No result of this replication enters it: a disagreement is an
# inconsistency inside the paper, not a failure to replicate. Where the paper gives no formula
# (CAB's Total is "the macro average of all normalized ambiguity metrics"), the readings
# tried are ours and are named in each row; a reading that agrees on one row is not evidence
# that the paper used it. A check that agrees shows consistency, not correctness.
