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
# # The theory checks (paper section 4 and supplement)
#
# Reads the result files of `progal theory validate | infonce | bound | bottleneck | lipschitz |
# selective`
# (all computed in `progal.theory`, each with its provenance and a verdict decided by a rule
# in code) and draws them. Nothing is computed here but tables and plots of those files.

# %%
import json
import math
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import display

# %% tags=["parameters"]
# The profile's results directory (the theory files are under <results_dir>/theory).
results_dir: str = "results/default"
# Where the tables (CSV, LaTeX) and figures (PNG, PDF) are written.
out_dir: str = "results/default/theory"
# Bootstrap replicates of the Lambda comparisons' intervals (the claims notebook's).
boot: int = 2000

# %%
theory = Path(results_dir) / "theory"
out = Path(out_dir)
out.mkdir(parents=True, exist_ok=True)


def load(name: str) -> dict | None:
    path = theory / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def show(name: str, frame: pd.DataFrame, first: tuple[str, ...] = ()) -> None:
    """Display a table and write it as CSV and LaTeX (nested values as text); the columns in
    ``first`` (what names a row, then the numbers and the verdict) lead, the rest follow."""
    lead = [c for c in first if c in frame.columns]
    frame = frame[lead + [c for c in frame.columns if c not in lead]]
    flat = frame.map(lambda v: json.dumps(v) if isinstance(v, (list, dict)) else v)
    flat.to_csv(out / f"{name}.csv", index=False)
    flat.round(4).to_latex(out / f"{name}.tex", index=False)
    display(flat)


names = ("validate", "infonce", "bound", "bottleneck", "lipschitz", "selective")
files = {n: load(n) for n in names}
print({n: ("present" if f else "missing: run progal theory " + n) for n, f in files.items()})

# %% [markdown]
# ## Estimators validated on data with known MI
# Each row: an estimator on a synthetic data set with a closed-form truth, at the sample
# sizes the real checks use; `passes` is the stated tolerance rule.

# %%
if files["validate"]:
    show(
        "validate",
        pd.DataFrame(files["validate"]["rows"]),
        ("dataset", "estimator", "quantity", "n", "truth", "estimate", "lo", "hi", "passes"),
    )

# %% [markdown]
# ## Thm. 1, the InfoNCE bound: synthetic (known I(S; E)) and on the trained model
# The bound log N - L_GAC must stay below I(S; E) with negatives from the marginal; the
# hard- and in-scene-negative controls show where the assumption matters.

# %%
if files["infonce"]:
    show(
        "infonce",
        pd.DataFrame(files["infonce"]["rows"]),
        ("dataset", "critic", "sampler", "marginal_negatives", "N", "truth", "bound", "verdict"),
    )
if files["bound"]:
    bound = pd.DataFrame(files["bound"]["rows"])
    show(
        "bound",
        bound,
        ("variant", "sampler", "marginal_negatives", "N", "bound", "lo", "hi", "mi", "verdict"),
    )
    per_n = bound[pd.to_numeric(bound["N"], errors="coerce").notna()].astype({"N": int})
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for kind, rows in per_n.groupby("marginal_negatives"):
        label = "marginal negatives" if kind else "in-scene negatives (as trained)"
        ax.errorbar(
            rows["N"],
            rows["bound"],
            yerr=[rows["bound"] - rows["lo"], rows["hi"] - rows["bound"]],
            marker="o",
            capsize=3,
            label=label,
        )
    mi = bound.iloc[0]
    ax.axhspan(mi["mi_lo"], mi["mi_hi"], color="grey", alpha=0.3, label="I(S; E) 95%")
    ns = sorted(set(per_n["N"]))
    ax.plot(ns, [math.log(n) for n in ns], "k:", label="log N")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("N (candidates)")
    ax.set_ylabel("nats")
    ax.set_title("Thm. 1 on the trained full model")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "bound.png", dpi=150)
    fig.savefig(out / "bound.pdf")

# %% [markdown]
# **Caption.** The bound and the estimate of I(S; E) (S the template, E e+'s perceived
# attributes, plug-in with Miller-Madow, episode bootstrap) on validation frames of the full
# model. It shows whether the bound holds at each N; it does not show the bound for no_gac
# unless that checkpoint exists (the file lists the missing ones).

# %% [markdown]
# ## Prop. 1, the bottleneck: a conditional-independence test of I(L; a | g, q) = 0

# %%
if files["bottleneck"]:
    show("bottleneck", pd.DataFrame(files["bottleneck"]["rows"]), ("variant", "row", "verdict"))
    print("missing:", files["bottleneck"].get("missing_checkpoints"))

# %% [markdown]
# ## Prop. 2, Lipschitz grounding under camera shifts

# %%
if files["lipschitz"]:
    lip = files["lipschitz"]
    show("lipschitz", pd.DataFrame(lip["rows"]), ("level", "d", "verdict"))
    scenes = pd.DataFrame(lip["scenes"])
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.scatter(scenes["d"], scenes["dg"], s=12, label="scenes")
    s = lip["summary"]
    xs = sorted(scenes["d"])
    ax.plot(xs, [s["slope"] * x for x in xs], "r-", label=f"L_Psi = {s['slope']:.2f}")
    ax.axhline(s["gap_median"], color="grey", ls="--", label="median gap to next entity")
    ax.set_xlabel("perturbation size d (rad)")
    ax.set_ylabel("||g' - g||")
    ax.set_title(f"Prop. 2: {lip['perturbation']}")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "lipschitz.png", dpi=150)
    fig.savefig(out / "lipschitz.pdf")

# %% [markdown]
# **Caption.** ||g' - g|| of the full model's first frame against the camera shift, with the
# fitted constant; above the dashed line the bound no longer separates entities (vacuous).
# It does not show the action-level bound of Prop. 2 (total variation of the actions).

# %% [markdown]
# ## Selective prediction: abstaining where H_t is highest
# Per record set (CAB instructions, nominal rollout episodes): the risk-coverage curve of the
# policy that keeps the records whose first-frame H_t is lowest, against the oracle (errors
# abstained first) and random abstention (expected risk = the error rate). The verdict is the
# rule in `progal.theory.selective`: the bootstrap 95% interval of AURC(H_t) - AURC(random).

# %%
if files["selective"]:
    sel = files["selective"]
    print(sel["rule"])
    cols = [
        "records",
        "split",
        "score",
        "n",
        "errors",
        "aurc",
        "aurc_oracle",
        "aurc_random",
        "e_aurc",
        "ci95_lo",
        "ci95_hi",
        "verdict",
        "reaches_oracle",
    ]
    show("selective", pd.DataFrame(sel["rows"])[cols])
    rows = sel["rows"]
    fig, axes = plt.subplots(1, len(rows), figsize=(4.2 * len(rows), 3.5), squeeze=False)
    for ax, row in zip(axes[0], rows, strict=True):
        styles = {"score": ("C0", "-"), "oracle": ("k", "--"), "random": ("grey", ":")}
        for name, (color, ls) in styles.items():
            c = sel["curves"][row["records"]][name]
            area = row["aurc" if name == "score" else f"aurc_{name}"]
            label = f"{row['score'].split()[0] if name == 'score' else name} (AURC {area:.3f})"
            xs, ys = [0.0, *c["coverage"]], [c["risk"][0], *c["risk"]]
            ax.step(xs, ys, where="pre", color=color, ls=ls, label=label)
        ax.set_xlabel("coverage (share kept)")
        ax.set_ylabel("risk (error rate among the kept)")
        ax.set_title(f"{row['records']}\nn={row['n']}, {row['verdict']}", fontsize=8)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "selective.png", dpi=150)
    fig.savefig(out / "selective.pdf")

# %% [markdown]
# **Caption.** Risk against coverage when the policy abstains where H_t on the first frame is
# highest (tied scores enter together), with the oracle and random abstention; the title gives
# the verdict of the paired bootstrap (records resampled). It shows whether H_t orders the
# errors on these records; it does not show it on the CAB test split (read once, by the final
# evaluation) nor pooled over training seeds, and with a dozen records the interval is wide.

# %% [markdown]
# ## Lambda per instruction type: is ProGAL's the lowest?
# Lambda = 1 - E[I(L; a | O, q)] / log |L| per instruction type, from the final evaluation's
# language-ignorance files (`progal language-ignorance`, the estimator of
# `progal.evaluation.language_ignorance`, pooled over seeds with its bootstrap over scenes);
# the verdict per (type, compared variant) is the claims table's verdict on the same
# comparison (`progal.theory.language.CLAIM_OF`): the rule of `progal.reporting.claims` on the
# two-level bootstrap interval of the effect (a ratio against OpenVLA, a difference against the
# ablations), so the comparison has the same interval and verdict here as in 61_claims. A
# comparison with a model whose nominal success is below 50% is not testable.

# %%
from progal.evaluation.plan import EVALUATIONS  # noqa: E402
from progal.reporting.ours import claim_verdicts  # noqa: E402
from progal.reporting.results import expected, li_files, li_pooled  # noqa: E402
from progal.theory.language import COMPARED, claim_id, lambda_verdicts  # noqa: E402

li_variants = [v for v in ("progal", *COMPARED) if v in EVALUATIONS["language_ignorance"]]
pooled = li_pooled(li_files(results_dir, li_variants, "evaluation", expected(results_dir)))
lam = pd.DataFrame(pooled)
display(lam)
kinds_done = sorted({r["type"] for r in pooled if r.get("lambda") is not None})
ids = [claim_id(o, k) for k in kinds_done for o in COMPARED]
verdicts = lambda_verdicts(pooled, claim_verdicts(results_dir, ids, boot=boot))
if verdicts:
    show("lambda_verdicts", pd.DataFrame(verdicts))
else:
    print(
        "no language-ignorance file evaluated yet:", sorted({r.get("status", "") for r in pooled})
    )
if "lambda" in lam:
    done = lam.dropna(subset=["lambda"])
    kinds = list(dict.fromkeys(done["type"]))
    fig, ax = plt.subplots(figsize=(5.5, 3.2))
    width = 0.8 / max(1, len(li_variants))
    for i, variant in enumerate(li_variants):
        part = done[done["variant"] == variant].set_index("type").reindex(kinds)
        xs = [j + i * width for j in range(len(kinds))]
        err = [part["lambda"] - part["low"], part["high"] - part["lambda"]]
        ax.bar(xs, part["lambda"], width, yerr=err, capsize=2, label=variant)
    ax.set_xticks([j + width * (len(li_variants) - 1) / 2 for j in range(len(kinds))], kinds)
    ax.set_ylabel("Lambda (lower: language moves actions more)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "lambda.png", dpi=150)
    fig.savefig(out / "lambda.pdf")

# %% [markdown]
# **Caption.** Lambda per instruction type with the bootstrap 95% interval over scene probes
# (seeds pooled), for ProGAL and the variants the paper compares it with. It shows the
# ordering the rule tests; it does not show success (fig:success_LI) nor any variant the
# language-ignorance evaluation does not run.
