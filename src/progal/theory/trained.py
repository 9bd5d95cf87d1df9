"""Shared plumbing of the checks of section 4 on a trained checkpoint.

The checks (:mod:`progal.theory.bound`, :mod:`progal.theory.bottleneck`,
:mod:`progal.theory.lipschitz`) read a checkpoint and the profile's validation arrays (frames
of expert demos on validation scenes, E_t perceived through the learned detector as the
compared variants perceive: ``progal sweep-validation --detector learned``'s
``validation_arrays_learned.pt``) and write
one JSON per check with its provenance: the checkpoint's path and sha256, the arrays', the
sample size, the seed and the commit the code ran at.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from progal.config import REPO_ROOT, git_commit, repo_relative
from progal.utils.io import file_digest

RESULTS = REPO_ROOT / "results" / "default"
VALIDATION_ARRAYS = RESULTS / "sweep" / "validation_arrays_learned.pt"
BACKBONE = RESULTS / "checkpoints" / "backbone" / "backbone.pt"
# Where the workflow writes each variant's trained policy (the default sweep point).
POINT = "lr0.001_w128_c8"
VARIANT_CHECKPOINTS = {
    "progal": RESULTS / "sweep" / "progal" / POINT / "policy.pt",
    "no_gac": RESULTS / "ablations" / "no_gac" / POINT / "policy.pt",
    "lang_to_fast": RESULTS / "ablations" / "lang_to_fast" / POINT / "policy.pt",
}
ARRAY_KEYS = (
    "entity_feats",
    "entity_mask",
    "template_tokens",
    "instruction_emb",
    "q",
    "positive",
    "episode",
    "step",
    "instr_id",
    "instructions",
)


def provenance(path: Path | None) -> dict[str, Any] | None:
    """Path (repository-relative where it can be) and sha256 of an input file."""
    if path is None:
        return None
    path = Path(path)
    return {"path": repo_relative(path), "sha256": file_digest(path)}


def existing_policies(checkpoints: dict[str, Path]) -> tuple[list, dict, list]:
    """The variants whose checkpoint exists, loaded: ([(name, policy)], their provenance,
    the missing ones as {variant, path}); a check runs for what exists and lists the rest."""
    from progal.models.checkpoint import load_checkpoint

    loaded, used, missing = [], {}, []
    for name, path in checkpoints.items():
        if not Path(path).exists():
            missing.append({"variant": name, "path": repo_relative(path)})
            continue
        loaded.append((name, load_checkpoint(path)[0]))
        used[name] = provenance(Path(path))
    return loaded, used, missing


def record(check: str, rows: list[dict], **extra: Any) -> dict[str, Any]:
    """The JSON document of one check: its rows and the provenance of the run."""
    return {"check": check, "git": git_commit(), **extra, "rows": rows}


def load_arrays(path: Path = VALIDATION_ARRAYS) -> dict[str, Any]:
    """The arrays the checks read (the frames are not loaded into the result), the frames with
    no perceived entity dropped (as ``policy_inputs`` drops them)."""
    raw = torch.load(path, map_location="cpu", weights_only=False)
    data = {k: raw[k] for k in ARRAY_KEYS if k in raw}
    seen = data["entity_mask"].any(-1)
    return {k: (v[seen] if torch.is_tensor(v) else v) for k, v in data.items()}


def batches(data: dict[str, Any], size: int = 512):
    """Row slices of the tensor entries of ``data``."""
    n = len(data["q"])
    for s in range(0, n, size):
        yield {k: v[s : s + size] for k, v in data.items() if torch.is_tensor(v)}


def r6(x: float | None) -> float | None:
    """Round for the JSON rows (``+ 0.0`` turns -0.0 into 0.0); None and nan stay as they are."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return x
    return round(float(x), 6) + 0.0


def cluster_bootstrap(
    stat, clusters: np.ndarray, *, n_boot: int = 200, level: float = 0.95, seed: int = 0
) -> tuple[float, float]:
    """Percentile interval of ``stat(rows)`` when whole clusters (episodes, scenes) are
    resampled with replacement: frames of one episode are not independent draws.

    ``stat`` takes an index array of rows (with repeats) and returns a float.
    """
    ids = np.unique(clusters)
    members = [np.flatnonzero(clusters == c) for c in ids]
    rng = np.random.default_rng(seed)
    stats = []
    for _ in range(n_boot):
        pick = rng.integers(0, len(ids), len(ids))
        stats.append(stat(np.concatenate([members[i] for i in pick])))
    a = (1 - level) / 2
    lo, hi = np.quantile(stats, [a, 1 - a])
    return float(lo), float(hi)
