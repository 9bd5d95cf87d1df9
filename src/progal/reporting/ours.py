"""Our value of each claim of :mod:`progal.reporting.claims`, from the result files.

For a claim "subject beats reference on metric M of table T", our value is the same
quantity the paper's is: M of our subject minus M of our reference (a ratio for the
"3x-4x" claims), the variants standing for the paper's rows by :data:`VARIANT_OF_ROW`. Its
95% interval is a **two-level percentile bootstrap**: each replicate resamples, for each of
the two variants on its own, the training seeds with replacement and then the units within
each drawn seed (episodes, CAB test instructions, language-ignorance scenes), and recomputes
both values. So the interval carries the spread between training seeds as well as the
finite number of episodes; a Wilson interval over pooled episodes would carry only the
second (no_gac's seeds score 27, 2 and 8 of 40 nominally). Where a percentile interval
misses the point estimate (a skewed bootstrap distribution), it is widened to reach it.

How each table's metric is computed, fixed before any number is read:

- tab:libero-robustness and tab:robustness_breakdown: success in percentage points over the
  perturbation benchmark's episodes (``eval/perturbations/evaluation/<variant>/seed<k>.jsonl``)
  of the dimension (``Total``: every episode, the micro average) or of the sub-dimension;
- tab:failure_modes: the share of the nominal rollouts' episodes (``rollouts/``) with the
  outcome, in points (the nominal episodes are the set every compared variant has);
- tab:core, LI columns: Lambda of the instruction type, the mean over the scene probes of
  every seed's file (as ``progal.reporting.results.li_pooled``); the retrieval columns are
  measured on one training seed's frames and store only Recall@1 and the number of queries,
  so their interval is Newcombe's for two independent proportions (statsmodels) over the
  queries, without the seed level;
- a ratio whose interval reaches 0 or infinity (a Lambda of 0 on either side, as a policy
  that ignores nothing or a tiny run gives) has no value: the claim stays "not testable here";
- tab:cab-ambiguity: the metric of the variant's paper row gate
  (:data:`progal.reporting.results.CAB_PAPER_ROWS`) recomputed from each seed's test rows, its
  gate fitted on that seed's val rows (:func:`progal.evaluation.cab_eval.gated_scores`),
  averaged over seeds as the CAB table does; ``chance`` is the prevalence of ambiguous
  instructions;
- fig:success_LI: nominal success (pooled episodes) and Lambda over the scene probes of all
  three instruction types.

A claim whose variants have no result files gets no value and stays "not testable here".

A **level** claim (ProGAL-VLA's own number against the paper's cell) has the same
statistic on one variant: its interval the same two-level bootstrap of that one variant
(Wilson's for a Recall@1, over one seed's queries). A comparison with a reference model also
carries the reference's nominal success (:func:`progal.reporting.results.nominal_success`),
which the verdict rule reads (:data:`progal.reporting.claims.NOMINAL_FLOOR`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from progal.reporting import reported as R
from progal.reporting.claims import CLAIMS, Claim, Ours

#: Bootstrap replicates of every interval (seeded: the same files give the same intervals).
BOOT = 2000
#: The variant that stands for each row name the claims use.
VARIANT_OF_ROW: dict[str, str] = {
    R.OURS_LIBERO: "progal",
    R.OURS_CORE: "progal",
    "ProGAL-VLA": "progal",
    "OpenVLA-OFT+": "base_oft",
    "OpenVLA": "base_vla",
    "ProGAL (w/o L_GAC)": "no_gac",
    "ProGAL (L -> pi_fast)": "lang_to_fast",
    "pi_fast on g_t": "cond_g",
    "pi_fast on L": "cond_L",
    "pi_fast on s_t": "cond_s",
}
#: tab:cab-ambiguity's columns -> the keys of :func:`progal.evaluation.metrics.cab_metrics`.
CAB_KEYS: dict[str, str] = {
    "AUROC": "auroc",
    "AUPR": "aupr",
    "ECE": "ece_percent",
    "Cov@95": "cov_at_95",
    "FPR@95": "fpr_at_95",
    "Clar@Ambig": "clar_at_ambig",
    "Unambig SR": "unambig_sr",
    "Total": "total",
}
#: tab:failure_modes' columns -> outcome labels.
FAILURE_OUTCOMES: dict[str, str] = {
    "Grounding Fail": "grounding_fail",
    "Grasp Fail": "grasp_fail",
    "Planning Fail": "planning_fail",
    "Success Rate": "success",
}
CHANCE = "chance"

Groups = list[np.ndarray]  # one array of units per training seed


def bootstrap_effects(
    a: Groups,
    b: Groups | None,
    stat: Callable[[Groups], np.ndarray],
    *,
    ratio: bool = False,
    reference: Callable[[Groups], np.ndarray] | None = None,
    boot: int = BOOT,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """The effect ``stat(a) - stat(b)`` (``stat(b) / stat(a)`` with ``ratio``: the paper's
    reference / ProGAL) and its ``boot`` replicates (module docstring: the seeds, then the
    units within each drawn seed, for each side on its own). ``stat`` returns a vector (every
    metric of a table at once; one replicate serves them all). ``reference`` replaces ``stat``
    on ``b`` (AUPR's chance level: the prevalence of ``a``'s own rows, ``b`` None)."""
    rng = np.random.default_rng(seed)
    ref = reference or stat

    def draw(groups: Groups) -> Groups:
        picked = rng.integers(len(groups), size=len(groups))
        return [groups[i][rng.integers(len(groups[i]), size=len(groups[i]))] for i in picked]

    def effect(x: Groups, y: Groups) -> np.ndarray:
        s, r = np.atleast_1d(stat(x)), np.atleast_1d(ref(y))
        with np.errstate(divide="ignore", invalid="ignore"):  # a 0 Lambda: inf / nan, dropped
            return r / s if ratio else s - r

    value = effect(a, b if b is not None else a)
    reps = []
    for _ in range(boot):
        x = draw(a)
        reps.append(effect(x, draw(b) if b is not None else x))
    return value, np.asarray(reps)


def percentile_interval(value: float, reps: np.ndarray) -> tuple[float, float] | None:
    """The 95% percentile interval of the finite replicates, widened to reach ``value``; None
    when no replicate is finite."""
    reps = reps[np.isfinite(reps)]
    if not len(reps):
        return None
    lo, hi = np.percentile(reps, [2.5, 97.5])
    return float(min(lo, value)), float(max(hi, value))


def two_level_bootstrap(
    a: Groups,
    b: Groups | None,
    stat: Callable[[Groups], float],
    *,
    ratio: bool = False,
    reference: Callable[[Groups], float] | None = None,
    boot: int = BOOT,
    seed: int = 0,
) -> tuple[float, tuple[float, float]]:
    """One scalar effect and its interval (:func:`bootstrap_effects`,
    :func:`percentile_interval`)."""
    value, reps = bootstrap_effects(
        a, b, stat, ratio=ratio, reference=reference, boot=boot, seed=seed
    )
    ci = percentile_interval(float(value[0]), reps[:, 0])
    return float(value[0]), ci if ci is not None else (math.nan, math.nan)


def _pooled_mean(groups: Groups) -> float:
    return float(np.concatenate(groups).mean())


# ---------------------------------------------------------------------------------------------
# Units per variant and table
# ---------------------------------------------------------------------------------------------


def _by_seed(rows: Sequence[dict], value: Callable[[dict], float]) -> Groups:
    seeds = sorted({int(r["seed"]) for r in rows})
    return [np.array([value(r) for r in rows if int(r["seed"]) == s], float) for s in seeds]


def perturbation_units(results_dir: Path, variant: str, column: str, table: str) -> Groups:
    """Success (1 / 0, in points: x 100) per episode and seed of one robustness column."""
    from progal.reporting import robustness as rb

    rows = rb.load_rows(results_dir, variant)
    if table == R.BREAKDOWN:
        rows = [r for r in rows if f"{r['dimension']}/{r['sub']}" == rb.BREAKDOWN_SUBS[column]]
    elif column != R.LIBERO_TOTAL:
        dim = {c: d for d, c in rb.COLUMN_OF_DIMENSION.items()}[column]
        rows = [r for r in rows if r["dimension"] == dim]
    return _by_seed(rows, lambda r: 100.0 * bool(r["success"]))


def failure_units(results_dir: Path, variant: str, column: str) -> Groups:
    """Per nominal episode and seed: 100 if its outcome is the column's, else 0."""
    from progal.reporting import robustness as rb

    outcome = FAILURE_OUTCOMES[column]
    rows = rb.nominal_rows(results_dir, variant)
    return _by_seed(rows, lambda r: 100.0 * (r["outcome"] == outcome))


def nominal_units(results_dir: Path, variant: str) -> Groups:
    """Success (1 / 0) per nominal episode and seed."""
    from progal.reporting import robustness as rb

    return _by_seed(rb.nominal_rows(results_dir, variant), lambda r: float(r["success"]))


def lambda_units(results_dir: Path, variant: str, kinds: Sequence[str]) -> Groups:
    """Per seed: each scene probe's Lambda (1 - I / log k) of the instruction types ``kinds``
    (:func:`progal.evaluation.language_ignorance.lambda_index` averages these)."""
    from progal.evaluation.language_ignorance import SceneProbe
    from progal.utils.io import read_json

    folder = Path(results_dir) / "eval" / "language_ignorance" / "evaluation" / variant
    out = []
    for path in sorted(folder.glob("seed*.json")):
        doc = read_json(path)
        k = {t["kind"]: int(t["k"]) for t in doc["table"]}
        lam = [
            1.0 - SceneProbe(**p).information / math.log(k[kind])
            for kind in kinds
            for p in doc["probes"].get(kind, [])
        ]
        if lam:
            out.append(np.array(lam, float))
    return out


def cab_units(results_dir: Path, variant: str, gate: str) -> Groups:
    """Per seed: an array of its CAB test rows' (score, is ambiguous, correct, threshold),
    the score and threshold of ``gate`` fitted on that seed's val rows."""
    from progal.evaluation.cab_eval import gated_scores
    from progal.utils.io import read_json

    folder = Path(results_dir) / "eval" / "cab" / variant
    out = []
    for test_path in sorted(folder.glob("seed*_test.json")):
        val_path = test_path.with_name(test_path.name.replace("_test", "_val"))
        if not val_path.exists():
            continue
        test, val = read_json(test_path)["rows"], read_json(val_path)["rows"]
        score, threshold = gated_scores(gate, val, test)
        y = [float(r["ambiguous"]) for r in test]
        correct = [float(r["correct"]) for r in test]
        out.append(np.column_stack([score, y, correct, np.full(len(test), threshold)]))
    return out


def cab_stat(groups: Groups) -> np.ndarray:
    """Every CAB metric (:data:`CAB_KEYS`' order) averaged over seeds, as the CAB table does
    (:func:`progal.evaluation.metrics.cab_metrics`; a metric a gate does not define is NaN)."""
    from progal.evaluation.metrics import cab_metrics

    values = []
    for g in groups:
        m = cab_metrics(g[:, 0], g[:, 1].astype(int), g[:, 2].astype(int), threshold=g[0, 3])
        values.append([np.nan if m[k] is None else float(m[k]) for k in CAB_KEYS.values()])
    return np.mean(np.asarray(values, float), axis=0)


def _zero(groups: Groups) -> np.ndarray:
    """A level's reference: nothing subtracted."""
    return np.zeros(1)


def _prevalence(groups: Groups) -> np.ndarray:
    return np.full(len(CAB_KEYS), np.mean([g[:, 1].mean() for g in groups]))


# ---------------------------------------------------------------------------------------------
# One claim
# ---------------------------------------------------------------------------------------------


def _recall_counts(results_dir: Path, claim: Claim, row: str) -> tuple[int, int] | None:
    """(hits, queries) of Recall@1 of ``row``'s variant at the claim column's N, marginal
    negatives, one seed's queries; None without its retrieval file."""
    from progal.utils.io import read_json

    n = int(claim.metric.split()[0].removeprefix("N="))
    path = Path(results_dir) / "eval" / "retrieval" / f"{VARIANT_OF_ROW[row]}.json"
    if not path.exists():
        return None
    cell = next(
        r
        for r in read_json(path)["rows"]
        if r["n"] == n and r["k"] == 1 and r["negatives"] == "marginal"
    )
    return round(cell["recall"] * cell["queries"]), cell["queries"]


def _retrieval(results_dir: Path, claim: Claim) -> Ours | None:
    """Recall@1 difference at the column's N, marginal negatives, one seed's queries:
    Newcombe's interval (statsmodels ``confint_proportions_2indep``)."""
    from statsmodels.stats.proportion import confint_proportions_2indep

    counts = [_recall_counts(results_dir, claim, row) for row in (claim.subject, claim.reference)]
    if None in counts:
        return None
    (k1, n1), (k2, n2) = counts
    lo, hi = confint_proportions_2indep(k1, n1, k2, n2, method="newcomb", compare="diff")
    value = k1 / n1 - k2 / n2
    return Ours(value, (float(min(lo, value)), float(max(hi, value))), "eval/retrieval")


def _units(results_dir: Path, claim: Claim, row: str) -> tuple[Groups, Callable, str] | None:
    """(units per seed, the statistic over them, the files' folder) of one side of a claim."""
    from progal.reporting.results import CAB_PAPER_ROWS

    variant = VARIANT_OF_ROW.get(row)
    if variant is None:
        return None
    t, m = claim.table, claim.metric
    if t in (R.LIBERO, R.BREAKDOWN):
        units = perturbation_units(results_dir, variant, m, t)
        return units, _pooled_mean, "eval/perturbations/evaluation"
    if t == R.FAILURE:
        return failure_units(results_dir, variant, m), _pooled_mean, "rollouts"
    if t == R.CORE and m in R.LI_COLUMNS:
        kind = m.removeprefix("LI ").lower()
        return lambda_units(results_dir, variant, [kind]), _pooled_mean, "eval/language_ignorance"
    if t == R.CAB:
        gates = [g for (v, g), r in CAB_PAPER_ROWS.items() if v == variant and r == row]
        if not gates:
            return None
        return cab_units(results_dir, variant, gates[0]), cab_stat, "eval/cab"
    if t == "fig:success_LI":
        if m == "success rate":
            return nominal_units(results_dir, variant), _pooled_mean, "rollouts"
        kinds = ("simple", "spatial", "relational")
        return lambda_units(results_dir, variant, kinds), _pooled_mean, "eval/language_ignorance"
    return None


def _retrieval_level(results_dir: Path, claim: Claim) -> Ours | None:
    """Recall@1 of the subject at the column's N (marginal negatives, one seed's queries),
    with Wilson's interval (statsmodels ``proportion_confint``)."""
    from statsmodels.stats.proportion import proportion_confint

    counts = _recall_counts(results_dir, claim, claim.subject)
    if counts is None:
        return None
    k, q = counts
    lo, hi = proportion_confint(k, q, method="wilson")
    return Ours(k / q, (float(min(lo, k / q)), float(max(hi, k / q))), "eval/retrieval")


def reference_nominal(results_dir: str | Path, claim: Claim) -> dict[str, Any] | None:
    """The nominal success of a comparison's reference model (``{"variant", "successes",
    "n", "rate"}``), or None: a level, the chance reference, or no nominal rollouts."""
    from progal.reporting.results import EVALUATED, Expected, nominal_success

    variant = VARIANT_OF_ROW.get(claim.reference)
    if claim.kind == "level" or variant is None:
        return None
    # the seeds the claim's own values pool (every seed folder, as nominal_rows reads them)
    folder = Path(results_dir) / "rollouts" / variant
    seeds = sorted(int(p.name.removeprefix("seed")) for p in folder.glob("seed[0-9]*"))
    if not seeds:
        return None
    row = nominal_success(results_dir, [variant], Expected(None, None, tuple(seeds)))[0]
    if row.get("status") != EVALUATED or not row.get("n"):
        return None
    return {k: row[k] for k in ("variant", "successes", "n", "rate")}


def claim_value(
    results_dir: str | Path, claim: Claim, boot: int = BOOT, cache: dict | None = None
) -> Ours | None:
    """Our value and interval of one claim (module docstring), with the reference model's
    nominal success, or None without results. ``cache`` keeps the bootstrap replicates of a
    (table, subject, reference) for the next claim on the same pair."""
    o = _claim_value(Path(results_dir), claim, boot, cache)
    if o is None:
        return None
    return Ours(o.value, o.interval, o.source, reference_nominal(results_dir, claim))


def _claim_value(results_dir: Path, claim: Claim, boot: int, cache: dict | None) -> Ours | None:
    if not claim.testable:
        return None
    if claim.table == R.CORE and claim.metric.endswith("R@1"):
        if claim.kind == "level":
            return _retrieval_level(results_dir, claim)
        return _retrieval(results_dir, claim)
    subject = _units(results_dir, claim, claim.subject)
    if subject is None or not subject[0]:
        return None
    units, stat, source = subject
    level = claim.kind == "level"
    chance = claim.reference.startswith(CHANCE)
    reference = None if chance or level else _units(results_dir, claim, claim.reference)
    if not (chance or level) and (reference is None or not reference[0]):
        return None
    column = list(CAB_KEYS).index(claim.metric) if claim.table == R.CAB else 0
    metric = "" if claim.table == R.CAB else claim.metric  # CAB: one draw, every metric
    key = (claim.table, metric, claim.subject, claim.reference, claim.kind, boot)
    if cache is None or key not in cache:
        effects = bootstrap_effects(
            units,
            None if chance or level else reference[0],
            stat,
            ratio=claim.kind == "ratio",
            reference=_prevalence if chance else _zero if level else None,
            boot=boot,
        )
        if cache is None:
            cache = {}
        cache[key] = effects
    value, reps = cache[key]
    v = float(value[column])
    ci = percentile_interval(v, reps[:, column]) if math.isfinite(v) else None
    if ci is None:
        return None
    if claim.kind == "ratio" and not (ci[0] > 0 and math.isfinite(ci[1])):
        return None  # a ratio of language-ignorance scores is undefined where one can be 0
    return Ours(v, ci, source)


def ours_from_results(
    results_dir: str | Path, claims: Sequence[Claim] = CLAIMS, boot: int = BOOT
) -> dict[str, dict[str, Any]]:
    """``{claim id: {"value", "interval", "source"}}`` for every claim with results (what
    :func:`progal.reporting.claims.load_ours` reads). The claims of one table and pair of
    rows share their bootstrap replicates (every CAB metric comes from the same draws)."""
    out, cache = {}, {}
    for claim in claims:
        o = claim_value(results_dir, claim, boot, cache)
        if o is not None and o.value is not None and math.isfinite(o.value):
            out[claim.id] = {"value": o.value, "interval": list(o.interval), "source": o.source}
            if o.reference_nominal is not None:
                out[claim.id]["reference_nominal"] = o.reference_nominal
    return out


def claim_verdicts(
    results_dir: str | Path, ids: Sequence[str], boot: int = BOOT
) -> dict[str, dict[str, Any]]:
    """``{claim id: {"value", "interval", "verdict", "reason"}}`` for the claims ``ids``: the
    claims table's own value, interval and verdict (:func:`claim_value`, then
    :func:`progal.reporting.claims.decide`), for a notebook that shows one of its comparisons
    beside another table."""
    from progal.reporting.claims import BY_ID, decide

    out, cache = {}, {}
    for cid in ids:
        claim = BY_ID[cid]
        o = claim_value(results_dir, claim, boot, cache) or Ours(None)
        verdict, reason = decide(claim, o.value, o.interval, o.reference_nominal)
        interval = list(o.interval) if o.interval is not None else None
        out[cid] = {"value": o.value, "interval": interval, "verdict": verdict, "reason": reason}
    return out
