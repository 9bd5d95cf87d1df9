"""The evaluation result files, collected for the notebooks of tab:cab-ambiguity,
fig:risk_coverage, tab:core, fig:success_LI and tab:latency.

Every function only reads files, in the formats their commands write
(:mod:`progal.evaluation.eval_commands`):

- CAB (``progal cab-eval``): ``eval/cab/<variant>/seed<k>_{val,test,metrics}.json``, the rows
  per instruction of each split and the metrics of each gate row (``--final`` scores test;
  without it the gates are scored on val, their own fitting split, and the rows say so);
- language ignorance (``progal language-ignorance``):
  ``eval/language_ignorance/<split>/<variant>/seed<k>.json``, Lambda per instruction type with
  its bootstrap interval over scenes, and the scene probes it came from;
- retrieval (``progal retrieval``): ``eval/retrieval/<variant>.json`` (validation frames;
  ``<variant>_<sha12>.json`` is another checkpoint of the variant);
- latency (``progal latency``): ``eval/latency/<variant>.json``;
- nominal success: ``rollouts/<variant>/seed<k>/<suite>.json`` (the final rollouts; the
  ``nominal.json`` beside them prints the same counts), and the ablations' validation curves
  (:func:`progal.reporting.curves.validation_curves`).

Every metric is the one :mod:`progal.evaluation.metrics` (or the evaluation module) defines,
recomputed here only where a figure needs what the file does not hold (the risk-coverage
curve, from the rows), and then checked against the file's own number. A file that is not
there is a row whose ``status`` says so, never a number. Which variants each table compares is
:data:`progal.evaluation.plan.EVALUATIONS`; the paper's numbers come from
:mod:`progal.reporting.reported`, as rows labelled "reported".
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from progal.reporting import reported as R

EVALUATED = "evaluated"
NOT_YET = "not evaluated yet"

#: The CAB metric keys of a metrics file, as the paper's tab:cab-ambiguity prints them
#: (AURC, not a column of the paper's, last).
CAB_COLUMNS: dict[str, str] = {
    "auroc": "AUROC",
    "aupr": "AUPR",
    "ece_percent": "ECE",
    "cov_at_95": "Cov@95",
    "fpr_at_95": "FPR@95",
    "clar_at_ambig": "Clar@Ambig",
    "unambig_sr": "Unambig SR",
    "total": "Total",
    "aurc": "AURC",
}

#: (variant, gate) -> the row of the paper's tab:cab-ambiguity it stands for; every other gate
#: row of a variant is an extra, labelled row.
CAB_PAPER_ROWS: dict[tuple[str, str], str] = {
    ("base_vla", "token_entropy"): "OpenVLA",
    ("no_gac", "calibrated"): "ProGAL (w/o L_GAC)",
    ("entropy_only", "entropy"): "ProGAL (entropy-only)",
    ("progal", "calibrated"): "ProGAL-VLA (Ours)",
}

#: variant -> the row of the paper's tab:core (retrieval and language ignorance).
CORE_PAPER_ROWS: dict[str, str] = {
    "base_vla": "OpenVLA",
    "no_gac": "ProGAL (w/o L_GAC)",
    "lang_to_fast": "ProGAL (L -> pi_fast)",
    "progal": "ProGAL (Ours)",
}

#: Our latency components -> the paper's tab:latency column (``agent`` is the whole act call,
#: the paper's Total is its four components).
LATENCY_PAPER_COLUMNS: dict[str, str] = {
    "detector": "Detector",
    "gsm": "GSM",
    "saca": "SACA",
    "pi_fast": "pi_fast",
    "agent": "Total",
    "fps (render + agent)": "FPS",
}

#: The variants of fig:success_LI: pi_fast conditioned on L, s_t or g_t.
SUCCESS_LI_VARIANTS: dict[str, str] = {"cond_L": "L", "cond_s": "s_t", "cond_g": "g_t"}


# ---------------------------------------------------------------------------------------------
# Which rows a table expects
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Expected:
    """The variants and seeds a profile's tables expect (``variants`` None: any)."""

    profile: str | None
    variants: tuple[str, ...] | None
    seeds: tuple[int, ...]

    def status(self, variant: str, path: Path, root: Path) -> str:
        """Why ``variant`` has no number here, or :data:`EVALUATED` when ``path`` exists."""
        if path.exists():
            return EVALUATED
        if self.variants is not None and variant not in self.variants:
            return f"not evaluated: profile {self.profile} has no variant {variant}"
        return f"{NOT_YET} (no {path.relative_to(root).as_posix()})"


def expected(results_dir: str | Path) -> Expected:
    """The profile whose results directory ``results_dir`` is (``results/<name>``): its
    variants and seeds. For another directory (a test's), any variant, and the seeds that
    appear in its evaluation files (0 when none)."""
    from progal.config import ConfigError, load_profile

    root = Path(results_dir)
    try:
        profile = load_profile(root.name)
    except ConfigError:
        profile = None
    if profile is not None and profile.results_dir.resolve() == root.resolve():
        return Expected(profile.name, tuple(profile.variants), tuple(profile.seeds))
    found = {
        int(m.group(1))
        for p in root.glob("eval/**/seed*.json")
        if (m := re.match(r"seed(\d+)", p.name))
    }
    return Expected(None, None, tuple(sorted(found)) or (0,))


def _relative(path: Path, root: Path) -> str:
    return path.relative_to(root).as_posix()


def reported_rows(table: str) -> list[dict[str, Any]]:
    """The paper's rows of ``table`` (:mod:`progal.reporting.reported`), one dict per row with
    ``source = "reported (paper)"``, its printed name and its cells."""
    out: dict[str, dict[str, Any]] = {}
    for c in R.cells(table):
        out.setdefault(c.row, {"source": "reported (paper)", "row": c.row})[c.column] = c.value
    return list(out.values())


# ---------------------------------------------------------------------------------------------
# CAB: tab:cab-ambiguity and fig:risk_coverage
# ---------------------------------------------------------------------------------------------


def _cab_dir(root: Path, variant: str) -> Path:
    return root / "eval" / "cab" / variant


def _count(rate: float | None, n: int) -> int | None:
    """The whole count behind a rate of ``n`` (the files store k / n)."""
    if rate is None or n == 0:
        return None
    k = round(rate * n)
    if abs(k - rate * n) > 1e-6 * max(n, 1):
        raise ValueError(f"rate {rate} is not a count out of {n}")
    return k


def cab_per_seed(
    results_dir: str | Path, variants: Sequence[str] | None = None, want: Expected | None = None
) -> list[dict[str, Any]]:
    """One row per (variant, seed, gate) of ``seed<k>_metrics.json``: every metric of the
    file, the split it was scored on, the paper row it stands for, and the counts behind
    Clar@Ambig (of the ambiguous instructions) and Unambig SR (of the unambiguous ones). A
    missing file is one row per gate the variant would have, with the reason as status."""
    from progal.builds import one_build
    from progal.evaluation.cab_eval import gates_for
    from progal.evaluation.plan import EVALUATIONS
    from progal.utils.io import read_json

    root = Path(results_dir)
    want = want or expected(root)
    rows, builds = [], {}
    for variant in variants or EVALUATIONS["cab"]:
        for seed in want.seeds:
            path = _cab_dir(root, variant) / f"seed{seed}_metrics.json"
            status = want.status(variant, path, root)
            if status != EVALUATED:
                rows += [
                    {
                        "variant": variant,
                        "gate": gate,
                        "seed": seed,
                        "status": status,
                        "paper_row": CAB_PAPER_ROWS.get((variant, gate), ""),
                    }
                    for gate in gates_for(variant)
                ]
                continue
            doc = read_json(path)
            builds[_relative(path, root)] = doc.get("data_key")
            for t in doc["table"]:
                n_amb = int(t["n_ambiguous"])
                n_unamb = int(t["n"]) - n_amb
                rows.append(
                    {
                        "variant": variant,
                        "gate": t["gate"],
                        "seed": seed,
                        "status": status,
                        "paper_row": CAB_PAPER_ROWS.get((variant, t["gate"]), ""),
                        "scored_on": t.get("scored_on", ""),
                        "n": int(t["n"]),
                        "n_ambiguous": n_amb,
                        "aupr_chance": t["aupr_chance"],
                        **{k: t.get(k) for k in CAB_COLUMNS},
                        "threshold": t.get("threshold"),
                        "clarified_ambiguous": _count(t.get("clar_at_ambig"), n_amb),
                        "unambiguous_done": _count(t.get("unambig_sr"), n_unamb),
                        "n_unambiguous": n_unamb,
                        "planner_refusals": t.get("planner_refusals"),
                        "file": _relative(path, root),
                    }
                )
    one_build(builds, f"the CAB table of {root}")
    return rows


def _mean(values: list[Any]) -> float | None:
    """The mean over seeds; None when any seed's value is undefined (None)."""
    if not values or any(v is None for v in values):
        return None
    return float(sum(values) / len(values))


def _pooled_rate(rows: list[dict], k: str, n: str) -> dict[str, Any]:
    from progal.evaluation.metrics import wilson

    counts = [r.get(k) for r in rows]
    if not rows or any(c is None for c in counts):
        return {"k": None, "n": None, "low": None, "high": None}
    rate = wilson(sum(counts), sum(r[n] for r in rows))
    return {"k": rate.successes, "n": rate.n, "low": rate.low, "high": rate.high}


def cab_summary(per_seed: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (variant, gate): the mean of each metric over the evaluated seeds (with
    their spread, max - min), and Clar@Ambig and Unambig SR pooled over seeds as k / n with
    the Wilson 95% interval. Rows without a file keep their status and no number."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in per_seed:
        groups.setdefault((r["variant"], r["gate"]), []).append(r)
    out = []
    for (variant, gate), rows in groups.items():
        done = [r for r in rows if r["status"] == EVALUATED]
        missing = [r for r in rows if r["status"] != EVALUATED]
        status = EVALUATED if done else missing[0]["status"]
        if done and missing:
            status = f"{EVALUATED} on seeds {_seeds(done)}; {missing[0]['status']}"
        scored_on = ", ".join(sorted({r["scored_on"] for r in done}))
        row: dict[str, Any] = {
            "variant": variant,
            "gate": gate,
            "paper_row": rows[0]["paper_row"],
            "status": status,
            "seeds": _seeds(done),
            "scored_on": scored_on,
        }
        for key in CAB_COLUMNS:
            values = [r[key] for r in done]
            row[key] = _mean(values)
            spread = None if row[key] is None or len(values) < 2 else max(values) - min(values)
            row[f"{key}_spread"] = spread
        for name, k, n in (
            ("clar_at_ambig", "clarified_ambiguous", "n_ambiguous"),
            ("unambig_sr", "unambiguous_done", "n_unambiguous"),
        ):
            pooled = _pooled_rate(done, k, n)
            row |= {
                f"{name}_k": pooled["k"],
                f"{name}_n": pooled["n"],
                f"{name}_low": pooled["low"],
                f"{name}_high": pooled["high"],
            }
        row["planner_refusals"] = sum(r["planner_refusals"] or 0 for r in done) if done else None
        out.append(row)
    return out


def _seeds(rows: list[dict]) -> str:
    return ", ".join(str(r["seed"]) for r in sorted(rows, key=lambda r: r["seed"]))


def cab_curves(
    results_dir: str | Path, variants: Sequence[str] | None = None, want: Expected | None = None
) -> list[dict[str, Any]]:
    """The risk-coverage curve of every (variant, seed, gate) whose rows are on disk.

    The gate's scores are recomputed from the rows exactly as ``cab-eval`` scores them
    (:func:`progal.evaluation.cab_eval.gated_scores`: fitted on val, applied to test when the
    test rows exist, else to val), and the curve is
    :func:`progal.evaluation.metrics.risk_coverage` (act on the least ambiguous first, loss
    1 - correct). ``aurc`` is :func:`~progal.evaluation.metrics.aurc` of that curve and
    ``aurc_file`` the metrics file's, so a reader sees the curve is the table's. Each (variant,
    seed) also gets the ``oracle`` ordering (the correct instructions first, one at a time):
    the lowest curve any score could reach with these outcomes."""
    import numpy as np

    from progal.evaluation.cab_eval import gated_scores, gates_for
    from progal.evaluation.metrics import aurc, risk_coverage
    from progal.evaluation.plan import EVALUATIONS
    from progal.utils.io import read_json

    root = Path(results_dir)
    want = want or expected(root)
    out = []
    for variant in variants or EVALUATIONS["cab"]:
        for seed in want.seeds:
            folder = _cab_dir(root, variant)
            val_path, test_path = folder / f"seed{seed}_val.json", folder / f"seed{seed}_test.json"
            if not val_path.exists():
                continue
            val = read_json(val_path)["rows"]
            split = "test" if test_path.exists() else "val"
            target = read_json(test_path)["rows"] if split == "test" else val
            metrics_path = folder / f"seed{seed}_metrics.json"
            in_file = {}
            if metrics_path.exists():
                in_file = {t["gate"]: t.get("aurc") for t in read_json(metrics_path)["table"]}
            correct = np.array([r["correct"] for r in target], float)
            source = test_path if split == "test" else val_path
            base = {
                "variant": variant,
                "seed": seed,
                "split": split,
                "n": len(target),
                "file": _relative(source, root),
            }
            orderings = [(g, *gated_scores(g, val, target)) for g in gates_for(variant, rows=val)]
            for gate, score, _ in orderings:
                coverage, risk = risk_coverage(-score, 1 - correct)
                out.append(
                    {
                        **base,
                        "gate": gate,
                        "coverage": coverage.tolist(),
                        "risk": risk.tolist(),
                        "aurc": aurc(-score, 1 - correct),
                        "aurc_file": in_file.get(gate),
                        "paper_row": CAB_PAPER_ROWS.get((variant, gate), ""),
                    }
                )
            best = 2 * correct - np.arange(len(correct)) / len(correct)  # no ties, correct first
            coverage, risk = risk_coverage(best, 1 - correct)
            out.append(
                {
                    **base,
                    "gate": "oracle",
                    "coverage": coverage.tolist(),
                    "risk": risk.tolist(),
                    "aurc": aurc(best, 1 - correct),
                    "aurc_file": None,
                    "paper_row": "",
                }
            )
    return out


# ---------------------------------------------------------------------------------------------
# Retrieval and language ignorance: tab:core
# ---------------------------------------------------------------------------------------------


def _cell(n: int, k: int) -> str:
    return f"N={n} R@{k}"


def retrieval_rows(
    results_dir: str | Path, variants: Sequence[str] | None = None, want: Expected | None = None
) -> list[dict[str, Any]]:
    """One row per (file, negatives, N, K) of every retrieval file of ``variants`` (its own
    checkpoint's, ``<variant>.json``, and any other checkpoint's, ``<variant>_<sha12>.json``),
    with the Wilson 95% interval over its queries. Recall@K is an exact expectation over the
    candidate draws, so its hits are rounded to whole queries for the interval; each query's
    hit probability lies in [0, 1], so the binomial variance the interval assumes is an upper
    bound. A variant without its own file is one row with the reason as status."""
    from progal.evaluation.metrics import wilson
    from progal.evaluation.plan import EVALUATIONS
    from progal.utils.io import read_json

    root = Path(results_dir)
    want = want or expected(root)
    from progal.builds import one_build

    folder = root / "eval" / "retrieval"
    out, builds = [], {}
    for variant in variants or EVALUATIONS["retrieval"]:
        own = folder / f"{variant}.json"
        pattern = rf"{re.escape(variant)}_[0-9a-f]{{12}}\.json"
        others = sorted(
            p for p in folder.glob(f"{variant}_*.json") if re.fullmatch(pattern, p.name)
        )
        status = want.status(variant, own, root)
        if status != EVALUATED:
            out.append({"variant": variant, "checkpoint": "own", "status": status})
        for path in ([own] if status == EVALUATED else []) + others:
            doc = read_json(path)
            if path == own:  # a development checkpoint's file is shown, not pooled
                builds[_relative(path, root)] = doc.get("data_key")
            checkpoint = "own" if path == own else f"other ({doc['checkpoint_sha256'][:12]})"
            for r in doc["rows"]:
                rate = wilson(round(r["recall"] * r["queries"]), r["queries"])
                out.append(
                    {
                        "variant": variant,
                        "checkpoint": checkpoint,
                        "status": EVALUATED,
                        "split": doc.get("split", "validation"),
                        # a file written before both were recorded read the oracle's arrays
                        # and SACA's logits (the only ones there were)
                        "detector": doc.get("detector", "oracle"),
                        "scorer": doc.get("scorer", "SACA logits"),
                        "negatives": r["negatives"],
                        "cell": _cell(r["n"], r["k"]),
                        "n": r["n"],
                        "k": r["k"],
                        "queries": r["queries"],
                        "recall": r["recall"],
                        "low": rate.low,
                        "high": rate.high,
                        "sha256": doc["checkpoint_sha256"][:12],
                        "file": _relative(path, root),
                    }
                )
    one_build(builds, f"the retrieval table of {root}")
    return out


def retrieval_variants(results_dir: str | Path) -> list[str]:
    """The retrieval plan's variants, then every other variant with a retrieval file on disk
    (a development run's, ``<variant>.json`` or ``<variant>_<sha12>.json``)."""
    from progal.evaluation.plan import EVALUATIONS

    files = sorted((Path(results_dir) / "eval" / "retrieval").glob("*.json"))
    names = [re.sub(r"_[0-9a-f]{12}$", "", p.stem) for p in files]
    return list(dict.fromkeys([*EVALUATIONS["retrieval"], *names]))


LiFile = tuple[str, int, str, dict | None, str]


def li_files(
    results_dir: str | Path,
    variants: Sequence[str] | None = None,
    split: str = "evaluation",
    want: Expected | None = None,
) -> list[LiFile]:
    """(variant, seed, status, document or None, file) of every language-ignorance file the
    table expects, ``eval/language_ignorance/<split>/<variant>/seed<k>.json``, read once for
    :func:`li_per_seed` and :func:`li_pooled`."""
    from progal.builds import one_build
    from progal.evaluation.plan import EVALUATIONS
    from progal.utils.io import read_json

    root = Path(results_dir)
    want = want or expected(root)
    out = []
    for variant in variants or EVALUATIONS["language_ignorance"]:
        for seed in want.seeds:
            path = root / "eval" / "language_ignorance" / split / variant / f"seed{seed}.json"
            status = want.status(variant, path, root)
            doc = read_json(path) if status == EVALUATED else None
            out.append((variant, seed, status, doc, _relative(path, root)))
    one_build(
        {file: doc.get("data_key") for *_, doc, file in out if doc is not None},
        f"the language-ignorance table of {root} ({split} scenes)",
    )
    return out


def li_per_seed(files: list[LiFile]) -> list[dict[str, Any]]:
    """One row per (variant, seed, instruction type) of the language-ignorance files
    (:func:`li_files`): Lambda with the file's bootstrap interval over scenes. A missing file
    is one row with the reason as status."""
    out = []
    for variant, seed, status, doc, file in files:
        if doc is None:
            out.append({"variant": variant, "seed": seed, "status": status})
            continue
        out += [
            {
                "variant": variant,
                "seed": seed,
                "split": doc.get("split", ""),
                "status": status,
                "type": t["kind"],
                "scenes": t["scenes"],
                "k": t["k"],
                "lambda": t["lambda"],
                "low": t["low"],
                "high": t["high"],
                "file": file,
            }
            for t in doc["table"]
        ]
    return out


def li_pooled(files: list[LiFile]) -> list[dict[str, Any]]:
    """One row per (variant, instruction type): Lambda over the scene probes of every seed's
    file (:func:`li_files`; :func:`progal.evaluation.language_ignorance.lambda_index`, its
    percentile bootstrap over the pooled (seed, scene) probes); for one seed it is that
    file's own row."""
    from progal.evaluation.language_ignorance import TYPES, SceneProbe, lambda_index

    by_variant: dict[str, list[tuple[int, str, dict | None]]] = {}
    for variant, seed, status, doc, _ in files:
        by_variant.setdefault(variant, []).append((seed, status, doc))
    out = []
    for variant, found in by_variant.items():
        seeds = [seed for seed, _, doc in found if doc is not None]
        missing = [status for _, status, doc in found if doc is None]
        if not seeds:
            out.append({"variant": variant, "status": missing[0]})
            continue
        status = EVALUATED
        if missing:
            status = f"{EVALUATED} on seeds {', '.join(map(str, seeds))}; {missing[0]}"
        probes: dict[str, list[SceneProbe]] = {}
        ks: dict[str, set[int]] = {}
        for _, _, doc in found:
            for t in (doc or {}).get("table", []):
                ks.setdefault(t["kind"], set()).add(int(t["k"]))
            for kind, rows in (doc or {}).get("probes", {}).items():
                probes.setdefault(kind, []).extend(SceneProbe(**p) for p in rows)
        for kind in (k for k in TYPES if k in probes):
            if len(ks[kind]) != 1:
                raise ValueError(f"{variant} {kind}: seeds probed with different k {ks[kind]}")
            row = lambda_index(probes[kind], next(iter(ks[kind])))
            split = ", ".join(sorted({doc.get("split", "") for _, _, doc in found if doc}))
            out.append(
                {
                    "variant": variant,
                    "split": split,
                    "status": status,
                    "seeds": ", ".join(map(str, seeds)),
                    "type": kind,
                    "scenes": row["scenes"],
                    "k": row["k"],
                    "lambda": row["lambda"],
                    "low": row["low"],
                    "high": row["high"],
                }
            )
    return out


def core_table(
    retrieval: list[dict[str, Any]], li: list[dict[str, Any]], variants: Sequence[str]
) -> list[dict[str, Any]]:
    """tab:core: one row per variant of ``variants``, the Recall@K cells of its own
    checkpoint (marginal negatives) and Lambda per instruction type (pooled over seeds), each
    with its interval, and a status for the retrieval and the LI part."""
    from progal.evaluation.language_ignorance import TYPES
    from progal.evaluation.retrieval import CELLS

    out = []
    for variant in variants:
        row: dict[str, Any] = {"variant": variant, "paper_row": CORE_PAPER_ROWS.get(variant, "")}
        mine = [r for r in retrieval if r["variant"] == variant and r["checkpoint"] == "own"]
        row["retrieval"] = mine[0]["status"] if mine else _no_retrieval(variant)
        for k, n in CELLS:
            hit = [
                r for r in mine if r.get("negatives") == "marginal" and (r["n"], r["k"]) == (n, k)
            ]
            cell = hit[0] if hit else {}
            row |= {
                _cell(n, k): cell.get("recall"),
                f"{_cell(n, k)} low": cell.get("low"),
                f"{_cell(n, k)} high": cell.get("high"),
            }
        mine = [r for r in li if r["variant"] == variant]
        row["language ignorance"] = (
            mine[0]["status"] if mine else "not in the LI plan (evaluation/plan.py)"
        )
        for kind in TYPES:
            hit = [r for r in mine if r.get("type") == kind]
            cell = hit[0] if hit else {}
            col = f"LI {kind.capitalize()}"
            row |= {
                col: cell.get("lambda"),
                f"{col} low": cell.get("low"),
                f"{col} high": cell.get("high"),
            }
        out.append(row)
    return out


def _no_retrieval(variant: str) -> str:
    from progal.models.configuration import variant_config

    cfg = variant_config(variant)
    saca = getattr(cfg, "has_saca", False) and getattr(cfg, "key_source", "") == "entities"
    if not saca and cfg.policy != "base_vla":  # Base VLA scores by its attention mass
        return "not applicable: no entity scores (no SACA over GSM entities, not Base VLA)"
    return "not in the retrieval plan (evaluation/plan.py)"


# ---------------------------------------------------------------------------------------------
# fig:success_LI
# ---------------------------------------------------------------------------------------------


def nominal_success(
    results_dir: str | Path, variants: Sequence[str], want: Expected | None = None
) -> list[dict[str, Any]]:
    """One row per variant: nominal success pooled over suites and seeds of the final
    rollouts (:func:`progal.evaluation.nominal.pool_rollouts`), with the Wilson 95% interval,
    the seeds and the scene-seed split the files name."""
    from progal.evaluation.nominal import pool_rollouts

    root = Path(results_dir)
    want = want or expected(root)
    out = []
    for variant in variants:
        folder = root / "rollouts" / variant
        pooled = pool_rollouts(folder, want.seeds).get("all")
        if pooled is None:
            status = want.status(variant, folder / f"seed{want.seeds[0]}" / "nominal.json", root)
            out.append({"variant": variant, "status": status})
            continue
        rate = pooled["rate"]
        out.append(
            {
                "variant": variant,
                "status": EVALUATED,
                "split": ", ".join(pooled["splits"]),
                "seeds": ", ".join(map(str, pooled["seeds"])),
                "successes": rate.successes,
                "n": rate.n,
                "rate": rate.rate,
                "low": rate.low,
                "high": rate.high,
            }
        )
    return out


#: The ablation table's rows, in order: the full model; the paper's three ablations (section
#: "Ablation Studies": without L_GAC, without pi_slow, without GSM) and the planner-free control
#: beside no_slow; the opened bottleneck (tab:core); fig:success_LI's conditioning variants; the
#: entropy-only gate (the full model's network); the oracle-perception control; the baselines.
ABLATION_ORDER: tuple[str, ...] = (
    "progal",
    "no_gac",
    "no_slow",
    "no_slow_phase",
    "no_gsm",
    "lang_to_fast",
    "cond_L",
    "cond_s",
    "cond_g",
    "entropy_only",
    "progal_oracle",
    "base_vla",
    "base_oft",
    "base_oft_oracle",
)


def ablation_table(results_dir: str | Path, want: Expected | None = None) -> list[dict[str, Any]]:
    """One row per variant of the profile in :data:`ABLATION_ORDER` (any others after them):
    what it changes against its reference (``progal variants``), then its final nominal
    rollouts pooled over seeds (:func:`progal.evaluation.nominal.pool_rollouts`): per suite
    the rate and n, over all four suites the successes, n, rate and Wilson 95% interval, and
    across training seeds the stratified bootstrap interval and the IQM
    (:func:`progal.reporting.robustness.across_seeds`). A variant without rollouts is a row
    with its status and no numbers."""
    from progal.envs.episode import SUITE_NAMES
    from progal.evaluation.nominal import pool_rollouts
    from progal.models.configuration import VARIANTS, config_diff_text, reference_of
    from progal.reporting.robustness import across_seeds

    root = Path(results_dir)
    want = want or expected(root)
    chosen = want.variants if want.variants is not None else tuple(VARIANTS)
    rank = {v: i for i, v in enumerate(ABLATION_ORDER)}
    out = []
    for variant in sorted(chosen, key=lambda v: rank.get(v, len(rank))):
        row: dict[str, Any] = {
            "variant": variant,
            "against": reference_of(variant),
            "config diff": config_diff_text(variant),
        }
        folder = root / "rollouts" / variant
        pooled = pool_rollouts(folder, want.seeds)
        if "all" not in pooled:
            row["status"] = want.status(
                variant, folder / f"seed{want.seeds[0]}" / "nominal.json", root
            )
            out.append(row)
            continue
        total = pooled["all"]
        row.update(
            status=EVALUATED,
            split=", ".join(total["splits"]),
            seeds=", ".join(map(str, total["seeds"])),
        )
        for suite in SUITE_NAMES:
            cell = pooled.get(suite)
            row[f"{suite} rate"] = cell["rate"].rate if cell else None
            row[f"{suite} n"] = cell["n"] if cell else None
        rate = total["rate"]
        row.update(successes=rate.successes, n=rate.n, rate=rate.rate, low=rate.low, high=rate.high)
        seeds = across_seeds(pooled)
        ci = seeds["seeds 95%"]
        row.update(
            seed_low=ci.low if ci else None, seed_high=ci.high if ci else None, iqm=seeds["IQM"]
        )
        out.append(row)
    return out


def validation_success(results_dir: str | Path, variants: Sequence[str]) -> list[dict[str, Any]]:
    """The ablations' validation curves of ``variants`` (``ablations/<variant>/<point>``), one
    row per snapshot (:func:`progal.reporting.curves.validation_curves`)."""
    from progal.reporting.curves import validation_curves

    keep = set(variants)
    return [
        r
        for r in validation_curves(results_dir)
        if r["source"] == "ablation" and r["variant"] in keep
    ]


# ---------------------------------------------------------------------------------------------
# tab:latency
# ---------------------------------------------------------------------------------------------


def latency_rows(
    results_dir: str | Path, variants: Sequence[str] | None = None, want: Expected | None = None
) -> list[dict[str, Any]]:
    """One row per (variant, component) of ``eval/latency/<variant>.json``: the value, its
    unit, the episodes and the machine it was timed on, and the paper's column it stands for.
    A missing file is one row with the reason as status."""
    from progal.evaluation.plan import EVALUATIONS
    from progal.utils.io import read_json

    root = Path(results_dir)
    want = want or expected(root)
    out = []
    for variant in variants or EVALUATIONS["latency"]:
        path = root / "eval" / "latency" / f"{variant}.json"
        status = want.status(variant, path, root)
        if status != EVALUATED:
            out.append({"variant": variant, "status": status})
            continue
        doc = read_json(path)
        out += [
            {
                "variant": variant,
                "status": status,
                "component": r["component"],
                "value": r["value"],
                "unit": r["unit"],
                "paper_column": LATENCY_PAPER_COLUMNS.get(r["component"], ""),
                "episodes": doc["episodes"],
                "machine": doc["machine"],
                "file": _relative(path, root),
            }
            for r in doc["table"]
        ]
    return out


# ---------------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------------


def fmt(value: Any, low: Any = None, high: Any = None, digits: int = 3) -> str:
    """A cell as text: the value, with ``[low, high]`` when given; "-" when undefined."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    text = f"{value:.{digits}f}"
    if low is not None and high is not None and not (math.isnan(low) or math.isnan(high)):
        text += f" [{low:.{digits}f}, {high:.{digits}f}]"
    return text


def write_table(frame: Any, out_dir: str | Path, name: str) -> None:
    """``<name>.csv`` and ``<name>.tex`` (the text cells as they are) under ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frame.to_csv(out / f"{name}.csv", index=False)
    frame.to_latex(out / f"{name}.tex", index=False, float_format="%.3f", na_rep="-")


def write_figure(fig: Any, out_dir: str | Path, name: str) -> None:
    """``<name>.png`` and ``<name>.pdf`` (no creation date: the same bytes each run)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=150)
    fig.savefig(out / f"{name}.pdf", metadata={"CreationDate": None})
