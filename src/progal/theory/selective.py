"""Selective prediction with H_t: abstaining where the first-frame attention entropy is highest,
against the oracle ordering and random abstention (issue 17).

Records, one per CAB instruction or per nominal rollout episode, each with an uncertainty score
(the policy abstains where it is highest) and an error (0 or 1):

- CAB rows (``results/<profile>/eval/cab/<variant>/seed<k>_<split>.json``, a checkpoint other
  than the variant's own under ``other/<sha>/``; :mod:`progal.evaluation.cab_eval`). The error
  is ``1 - correct``, as in the CAB table's AURC (:func:`progal.evaluation.metrics.cab_metrics`):
  acting on an ambiguous instruction is an error, and so is a wrong or missing pick. Scores:
  ``entropy`` (SACA's H_t on the first frame, the entropy gate's score), ``score`` (the agent's
  own first-frame score, the Base VLA's action-token entropy) and ``margin`` (the attention
  margin: abstain where it is lowest). pi_slow refusals, and rows without a SACA signal, are
  abstained first, as the gates clarify on them (:func:`progal.evaluation.cab_eval.refused`).
- Nominal rollout episodes (``results/<profile>/rollouts/<variant>/seed<k>/<suite>.json``, and
  the sweep's validation rollouts of a final checkpoint ``policy.pt``:
  ``{sweep,ablations}/<variant>/<point>/s<step>/<suite>.json``; the episodes of
  :meth:`progal.evaluation.rollout.EpisodeResult.result_dict`). The error is ``not success``
  (a clarified episode is a failed nominal episode); the score is ``first_entropy``, H_t on
  the first frame (``entropy``); episodes without it are dropped and counted.

The curve and the areas are the CAB table's (:func:`progal.evaluation.metrics.risk_coverage`,
:func:`progal.evaluation.metrics.aurc`): keeping the records whose score is <= a threshold, at
every distinct score, the coverage is the fraction kept and the risk the error rate among the
kept. Tied records enter together, and the risk after the whole tie group enters is its risk
over the group's width (a threshold cannot keep half of a tie). Under that rule:

- the oracle keeps every correct record before any error, one record at a time (a strict
  order): risk ``max(0, k - n_correct) / k`` at ``k`` kept. Its AURC is the lowest any score
  can reach (a tie group only raises the risk over its width), so E-AURC = AURC - oracle AURC
  is >= 0;
- random abstention (a uniformly random order) has expected risk = the error rate at every
  coverage, so its expected AURC is the overall error rate; a constant score (one tie group)
  has exactly that AURC.

The interval: a paired percentile bootstrap over records (:func:`progal.theory.trained.
cluster_bootstrap`, each record its own cluster) of AURC(score) - AURC(random) on the same
resample, where AURC(random) is the resample's error rate. A record drawn twice ties with
itself, which only adds to AURC(score): the interval leans towards "not better than random".
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from progal.config import ConfigError, repo_relative
from progal.evaluation.metrics import aurc, risk_coverage
from progal.theory.trained import cluster_bootstrap, provenance, r6, record
from progal.utils.io import read_json

#: CAB row scores: name -> (row field, sign); the policy abstains where sign * field is highest.
CAB_SCORES = {"entropy": ("entropy", 1.0), "score": ("score", 1.0), "margin": ("margin", -1.0)}
#: Episode scores: name -> (episode field, sign).
EPISODE_SCORES = {"entropy": ("first_entropy", 1.0)}
SCORES = tuple(dict.fromkeys([*CAB_SCORES, *EPISODE_SCORES]))

#: E-AURC at or below this (AURC units, on [0, 1]) counts as reaching the oracle.
ORACLE_TOL = 0.01
LEVEL = 0.95
N_BOOT = 2000
HOLDS, FAILS, INCONCLUSIVE, UNDEFINED = "holds", "fails", "inconclusive at this n", "undefined"
VERDICT_RULE = (
    "holds if the bootstrap 95% interval of AURC(score) - AURC(random) lies below 0, fails if "
    "it lies above 0, inconclusive at this n otherwise; undefined when every record is an "
    "error or none is (every ordering then has the same AURC, 1 or 0)"
)
CAB_FILE = re.compile(r"seed(\d+)_(val|test)\.json$")


def verdict(lo: float, hi: float, errors: int, n: int) -> str:
    """The verdict on AURC(score) - AURC(random) from its interval [lo, hi]
    (:data:`VERDICT_RULE`): ``holds`` if hi < 0, ``fails`` if lo > 0, ``inconclusive at this n``
    otherwise, and ``undefined`` with no errors or only errors among the ``n`` records."""
    if errors == 0 or errors == n:
        return UNDEFINED
    if hi < 0:
        return HOLDS
    if lo > 0:
        return FAILS
    return INCONCLUSIVE


def oracle_confidence(error: np.ndarray) -> np.ndarray:
    """A strict order that keeps every correct record before any error (ties broken by index:
    the risk at each coverage depends only on how many errors are kept)."""
    error = np.asarray(error, dtype=int).ravel()
    rank = np.argsort(np.argsort(error, kind="stable"), kind="stable")
    return -rank.astype(float)


def curves(uncertainty: np.ndarray, error: np.ndarray) -> dict[str, dict[str, list[float]]]:
    """The risk-coverage curves: the score's at every distinct threshold (keep u <= threshold),
    the oracle's and random abstention's expected one at every coverage k/n."""
    u = np.asarray(uncertainty, dtype=float).ravel()
    e = np.asarray(error, dtype=float).ravel()
    cov, risk = risk_coverage(-u, e)
    ocov, orisk = risk_coverage(oracle_confidence(e), e)
    n = len(e)

    def rounded(xs) -> list[float]:
        return [r6(x) for x in xs]

    return {  # thresholds unrounded: first-frame entropies differ in the 7th decimal
        "score": {
            "coverage": rounded(cov),
            "risk": rounded(risk),
            "threshold": np.unique(u).tolist(),
        },
        "oracle": {"coverage": rounded(ocov), "risk": rounded(orisk)},
        "random": {"coverage": rounded(np.arange(1, n + 1) / n), "risk": rounded([e.mean()] * n)},
    }


def selective(
    uncertainty: np.ndarray,
    error: np.ndarray,
    *,
    n_boot: int = N_BOOT,
    level: float = LEVEL,
    seed: int = 0,
    oracle_tol: float = ORACLE_TOL,
) -> dict[str, Any]:
    """AURC of the score, of the oracle and of random abstention, E-AURC, the bootstrap
    interval of AURC(score) - AURC(random) and the verdict; ``curves`` beside them.

    ``reaches_oracle``: E-AURC <= ``oracle_tol`` (point estimate). ``gap_closed``: the share of
    the random-to-oracle gap the score closes (1 at the oracle, 0 at random, < 0 worse), None
    where the gap is 0.
    """
    u = np.asarray(uncertainty, dtype=float).ravel()
    e = np.asarray(error, dtype=int).ravel()
    if u.shape != e.shape or not len(e):
        raise ValueError(f"need as many scores as errors, at least one: {u.shape}, {e.shape}")
    if not np.all(np.isfinite(u)) or set(np.unique(e)) - {0, 1}:
        raise ValueError("scores must be finite and errors 0 or 1")
    n, errors = len(e), int(e.sum())
    a_score, a_oracle, a_random = aurc(-u, e), aurc(oracle_confidence(e), e), float(e.mean())

    def diff(idx: np.ndarray) -> float:
        return aurc(-u[idx], e[idx]) - float(e[idx].mean())

    lo, hi = cluster_bootstrap(diff, np.arange(n), n_boot=n_boot, level=level, seed=seed)
    gap = a_random - a_oracle
    return {
        "n": n,
        "errors": errors,
        "error_rate": r6(a_random),
        "aurc": r6(a_score),
        "aurc_oracle": r6(a_oracle),
        "aurc_random": r6(a_random),
        "e_aurc": r6(a_score - a_oracle),
        "gap_closed": r6((a_random - a_score) / gap) if gap > 0 else None,
        "aurc_minus_random": r6(a_score - a_random),
        "ci95_lo": r6(lo),
        "ci95_hi": r6(hi),
        "verdict": verdict(lo, hi, errors, n),
        "reaches_oracle": bool(a_score - a_oracle <= oracle_tol + 1e-12),
        "curves": curves(u, e),
    }


@dataclass
class Records:
    """One set of records: where they come from, their uncertainty scores and errors."""

    source: str  # "cab", "rollouts" or "sweep"
    variant: str
    checkpoint: str  # CAB: the checkpoint's sha256[:12] ("own": the variant's); else its path
    seed: int
    split: str
    score: str  # the named score, and the field it was read from
    ids: list[str] = field(default_factory=list)
    uncertainty: list[float] = field(default_factory=list)
    error: list[int] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    abstained_first: int = 0  # CAB: refusals / rows without a SACA signal, scored on top
    dropped: int = 0  # episodes without the score

    @property
    def label(self) -> str:
        """source/variant/checkpoint/seed/split; an episode file's checkpoint by its run
        directory (the sweep point)."""
        ckpt = self.checkpoint if self.source == "cab" else Path(self.checkpoint).parent.name
        return f"{self.source}/{self.variant}/{ckpt}/seed{self.seed}/{self.split}"


def cab_records(path: Path, score: str = "entropy") -> Records:
    """The records of one CAB row file (:mod:`progal.evaluation.cab_eval`)."""
    from progal.evaluation.cab_eval import refused

    path = Path(path)
    match = CAB_FILE.search(path.name)
    if not match:
        raise ConfigError(f"{path}: not a CAB row file seed<k>_<val|test>.json")
    name, sign = CAB_SCORES[score]
    doc = read_json(path)
    rows = doc["rows"]
    top = refused(rows)
    raw = [r.get(name) for r in rows]
    if any(v is None for v, t in zip(raw, top, strict=True) if not t):
        raise ConfigError(f"{path}: rows without {name!r} that are not refusals")
    u = np.array([0.0 if t else sign * float(v) for v, t in zip(raw, top, strict=True)])
    u[top] = (u[~top].max() if (~top).any() else 0.0) + 1.0
    other = path.parent.parent.name == "other"
    return Records(
        "cab",
        path.parent.parent.parent.name if other else path.parent.name,
        path.parent.name if other else "own",
        int(match[1]),
        match[2],
        f"{score} ({name})",
        [r["id"] for r in rows],
        u.tolist(),
        [1 - int(r["correct"]) for r in rows],
        [path],
        abstained_first=int(top.sum()),
    )


def episode_records(paths: list[Path], source: str, score: str = "entropy") -> list[Records]:
    """The records of nominal rollout files, pooled over the suites of one (variant,
    checkpoint, seed, split)."""
    if score not in EPISODE_SCORES:
        return []
    name, sign = EPISODE_SCORES[score]
    groups: dict[tuple, Records] = {}
    from progal.evaluation.nominal import read_suite_file

    for path in paths:
        doc = read_suite_file(path, needs=("episodes",))
        key = (doc["variant"], doc["checkpoint"], int(doc["seed"]), doc["split"])
        rec = groups.setdefault(key, Records(source, *key, score=f"{score} ({name})"))
        rec.files.append(Path(path))
        for ep in doc["episodes"]:
            if ep.get(name) is None:
                rec.dropped += 1
                continue
            rec.ids.append(f"{ep['suite']}:{ep['seed']}")
            rec.uncertainty.append(sign * float(ep[name]))
            rec.error.append(int(not ep["success"]))
    return list(groups.values())


def _final_snapshot(path: Path) -> bool:
    """A sweep snapshot file of a variant's final checkpoint (``policy.pt``)."""
    if path.name.endswith(".timing.json"):
        return False
    doc = read_json(path)
    return "episodes" in doc and Path(doc.get("checkpoint", "")).name == "policy.pt"


def find_inputs(root: Path) -> dict[str, list[Path]]:
    """The input files under a results root: CAB row files, the workflow's nominal rollouts,
    the sweep's (and ablations') validation rollouts of final checkpoints (history/ skipped)."""
    root = Path(root)
    cab = [
        p
        for p in [
            *root.glob("eval/cab/*/seed*_*.json"),
            *root.glob("eval/cab/*/other/*/seed*_*.json"),
        ]
        if CAB_FILE.search(p.name)
    ]
    from progal.envs.episode import SUITE_NAMES

    # the per-suite episode files (nominal.json beside them is the rollout job's table)
    rollouts = [p for p in root.glob("rollouts/*/seed*/*.json") if p.stem in SUITE_NAMES]
    sweep = [
        p
        for p in [*root.glob("sweep/*/*/s*/*.json"), *root.glob("ablations/*/*/s*/*.json")]
        if "history" not in p.relative_to(root).parts and _final_snapshot(p)
    ]
    return {"cab": sorted(cab), "rollouts": sorted(rollouts), "sweep": sorted(sweep)}


def run(
    root: Path,
    *,
    variants: tuple[str, ...] | None = ("progal",),
    score: str = "entropy",
    n_boot: int = N_BOOT,
    seed: int = 0,
    oracle_tol: float = ORACLE_TOL,
) -> dict[str, Any]:
    """The check on every record set under ``root`` (``variants``: None for all): one row per
    set with its verdict, the curves and each set's input files (path, sha256)."""
    if score not in SCORES:
        raise ConfigError(f"score {score!r}: choose one of {', '.join(SCORES)}")
    found = find_inputs(root)
    sets = [cab_records(p, score) for p in found["cab"]] if score in CAB_SCORES else []
    for source in ("rollouts", "sweep"):
        sets += episode_records(found[source], source, score)
    sets = [s for s in sets if variants is None or s.variant in variants]
    rows, curves_, inputs, skipped = [], {}, {}, []
    for s in sets:
        if not s.error:
            skipped.append({"records": s.label, "why": f"no episode has {s.score}"})
            continue
        res = selective(s.uncertainty, s.error, n_boot=n_boot, seed=seed, oracle_tol=oracle_tol)
        curves_[s.label] = res.pop("curves")
        inputs[s.label] = [provenance(p) for p in s.files]
        rows.append(
            {
                "records": s.label,
                "source": s.source,
                "variant": s.variant,
                "checkpoint": s.checkpoint,
                "seed": s.seed,
                "split": s.split,
                "score": s.score,
                **res,
                "abstained_first": s.abstained_first,
                "dropped": s.dropped,
            }
        )
    return record(
        "selective",
        rows,
        results=repo_relative(root),
        score=score,
        variants=variants,
        n_boot=n_boot,
        level=LEVEL,
        seed=seed,
        oracle_tol=oracle_tol,
        rule=VERDICT_RULE,
        inputs=inputs,
        skipped=skipped,
        curves=curves_,
    )


def curve_rows(doc: dict[str, Any]) -> list[dict[str, Any]]:
    """The curves of a :func:`run` document as tidy rows (records, curve, coverage, risk,
    threshold) for the CSV beside the JSON."""
    out = []
    for label, sets in doc["curves"].items():
        for curve, c in sets.items():
            thresholds = c.get("threshold", [None] * len(c["coverage"]))
            for cov, risk, thr in zip(c["coverage"], c["risk"], thresholds, strict=True):
                out.append(
                    {
                        "records": label,
                        "curve": curve,
                        "coverage": cov,
                        "risk": risk,
                        "threshold": thr,
                    }
                )
    return out


CURVE_FIELDS = ("records", "curve", "coverage", "risk", "threshold")
