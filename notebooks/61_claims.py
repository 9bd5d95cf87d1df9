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
# # Claims: each quantitative claim of the paper, the paper's value, ours, and the verdict
#
# The claims (abstract, results section, supplement's extended results) and the verdict
# rule are fixed in `progal.reporting.claims`, before any result of ours is read. Our number
# for each claim is computed from the result files by `progal.reporting.ours` (the same
# quantity as the paper's: subject minus reference, or the ratio for "3x-4x"; its 95%
# interval a two-level bootstrap over training seeds and then the episodes, instructions or
# scenes within each) and written to `<results_dir>/claims/ours.json`
# (`{claim_id: {"value": x, "interval": [lo, hi], "source": "..."}}`); a claim whose
# variants have no result files is "not testable here".

# %%
from dataclasses import asdict
from pathlib import Path

import pandas as pd
from IPython.display import display

from progal.reporting.claims import (
    EXCEED_FACTOR,
    GROUPS,
    NOMINAL_FLOOR,
    NON_INFERIORITY_MARGIN,
    REPLICATE_FRACTION,
    VERDICTS,
    claims_table,
    load_ours,
    tally,
    write_claims,
)
from progal.reporting.ours import VARIANT_OF_ROW, ours_from_results
from progal.reporting.results import nominal_success
from progal.utils.io import atomic_write_json

# %% tags=["parameters"]
# The profile's results directory.
results_dir: str = "results/default"
# Where claims.csv and claims.json are written.
out_dir: str = "results/default/claims"
# Our numbers per claim id, read from this file; empty: computed from results_dir's result
# files and written to <results_dir>/claims/ours.json.
ours_path: str = ""
# Bootstrap replicates of each interval (seeded).
boot: int = 2000

# %%
if ours_path:
    source = Path(ours_path)
else:
    source = Path(results_dir) / "claims" / "ours.json"
    atomic_write_json(source, ours_from_results(results_dir, boot=boot))
ours = load_ours(source)
rows = claims_table(ours)
out = Path(out_dir)
csv_path, json_path = write_claims(out, rows)
table = pd.DataFrame([asdict(r) for r in rows])
print(f"{len(ours)} of {len(rows)} claims have a result of ours (from {source})")
print(
    f"rule: replicates within {REPLICATE_FRACTION}-{EXCEED_FACTOR}x the paper's effect, "
    f"reference models below {NOMINAL_FLOOR:.0%} nominal success not testable, "
    f"non-inferiority margin {NON_INFERIORITY_MARGIN}; wrote {csv_path}, {json_path}"
)
counts = pd.DataFrame(tally(rows)).loc[list(VERDICTS), [*GROUPS, "all"]]
display(counts)

# %%
cols = ["claim", "comparison", "paper", "ours", "ours_low", "ours_high", "verdict"]
with pd.option_context("display.max_rows", None, "display.max_colwidth", 70):
    for group in GROUPS:
        print(group)
        display(table[table.group == group][[*cols, "reference_nominal"]])

# %% [markdown]
# **What the tables show.** The tally of verdicts by group (comparisons within ProGAL: its
# ablations, conditioning variants and chance; comparisons with the baselines; ProGAL-VLA's
# absolute levels), then one row per claim: the paper's value (computed from its printed
# cells: a difference, a ratio for "3x-4x", a direction where a figure prints no numbers, or
# a level), our value of the same quantity with its interval, the reference model's nominal
# success, and the verdict of the pre-stated rule (`progal.reporting.claims`, in order):
# *not testable here* (no result, or hardware-bound like latency); *not testable: the
# baseline fails nominally* (the reference model succeeds in under 50% of its nominal
# episodes); *replicates* (our interval excludes zero and holds the paper's value, or has its
# sign at 0.5-2x its size); *exceeds* (more than twice the paper's effect, its value outside
# our interval); *direction only* (right sign, under half); *inconclusive at this n* (our
# interval holds zero and the paper's value); *does not replicate* (the other sign, or an
# interval holding zero that rules out the paper's effect). A level *replicates* when our
# interval holds the paper's number and *exceeds* or *does not replicate* when it lies wholly
# on the better or the worse side.
#
# **What it does not show.** Whether our stand-ins are comparable to the paper's systems
# (7B OpenVLA and OpenVLA-OFT+ against small models trained here: see the README and
# paper/baselines.md), nor any check of the paper against itself (that is the audit, 60_audit).
# A comparison's verdict judges our effect against the paper's effect; the levels' rows judge
# our numbers against the paper's numbers.

# %% [markdown]
# ## Reading the language-ignorance rows beside success
#
# Lambda measures how much the instruction moves the first action, not whether the task gets
# done: a policy that fails nearly every episode can still have a high or a low Lambda. The
# "3x-4x" rows compare two policies' Lambda, so they are read beside the nominal success of
# both (final rollouts on the evaluation scenes, every suite and seed pooled, Wilson 95%).

# %%
li_policies = {row: VARIANT_OF_ROW[row] for row in ("ProGAL-VLA", "OpenVLA")}
beside = pd.DataFrame(nominal_success(results_dir, list(li_policies.values())))
beside.insert(0, "row", list(li_policies))
li_claims = table[table.claim.str.startswith("li-factor")]
with pd.option_context("display.max_colwidth", 70):
    display(li_claims[["claim", "paper", "ours", "ours_low", "ours_high", "verdict"]])
    display(beside)

# %% [markdown]
# **Caption.** The "3x-4x" claims (ratio of Lambda, OpenVLA / ProGAL, per instruction type)
# and the nominal success of the two policies behind each ratio. It shows whether the
# reference policy's instruction insensitivity comes with competent behaviour or with a policy
# that does not do the task; it does not change the verdicts, which follow the pre-stated
# rule on Lambda alone.
