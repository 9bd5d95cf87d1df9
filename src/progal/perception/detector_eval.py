"""How well a detector, and the GSM on top of it, perceive: learned against oracle.

Frames come from *validation* scenes (seeds from
:data:`progal.seeds.VALIDATION_SEED_BASE`, never the evaluation block), rendered live
with RGB, depth and segmentation: the first observation of an episode and then every
``stride``-th step of the scripted expert, so that the arm enters the view and occludes. An
optional perturbation (``"sensor/gaussian:5"``) acts on the scene as in the evaluation.

Per frame, the ground-truth instances are the scene's objects and plates with at least
``min_pixels`` visible pixels (from the segmentation and the id table, which only this scorer
reads). Detections are matched one-to-one to them by mask IoU (Hungarian, scipy), a match
counting at IoU >= 0.5. A detection left unmatched counts as a false positive unless most of
it lies on a ground-truth instance too small to count (then it is ignored, for every detector
alike). Reported per detector:

- instance precision and recall at IoU 0.5;
- category accuracy of the matched detections (the detector's label);
- colour and size accuracy of the GSM's entity node built from each matched detection
  (colour from the mask's hue, size from the lifted extent: :mod:`progal.perception.gsm`);
- the node's 3-D centroid error against the true pose (mean, p95, mm), lifted with the
  *nominal* calibration (so a camera perturbation shows up here, as it does for the policy);
- detector milliseconds per frame.
"""

from __future__ import annotations

import time
from collections import defaultdict
from typing import Any

import numpy as np

from progal.perception.detector import Detection, Frame

IOU_MATCH = 0.5


def match(dets: list[Detection], truth: dict[int, np.ndarray]) -> list[tuple[int, int, float]]:
    """(detection index, truth id, IoU) of the one-to-one matches with IoU >= 0.5."""
    from scipy.optimize import linear_sum_assignment

    if not dets or not truth:
        return []
    ids = list(truth)
    iou = np.zeros((len(dets), len(ids)))
    for i, d in enumerate(dets):
        for j, k in enumerate(ids):
            inter = np.logical_and(d.mask, truth[k]).sum()
            if inter:
                iou[i, j] = inter / np.logical_or(d.mask, truth[k]).sum()
    rows, cols = linear_sum_assignment(-iou)
    return [
        (int(r), ids[c], float(iou[r, c]))
        for r, c in zip(rows, cols, strict=True)
        if iou[r, c] >= IOU_MATCH
    ]


def score_frame(
    dets: list[Detection],
    frame: Frame,
    entities: dict[int, Any],
    poses: dict[int, np.ndarray],
    calib: dict[str, Any],
    min_pixels: int,
) -> dict[str, list]:
    """One frame's counts and per-match errors (module docstring). ``entities``: id -> the
    env's Entity (spec: category, colour, size); ``poses``: id -> true 3-D position."""
    from progal.perception.features import SLICES
    from progal.perception.gsm import GSMConfig, entity_colour, entity_features, entity_size

    seg = frame.segmentation
    areas = {k: int((seg == k).sum()) for k in entities}
    truth = {k: seg == k for k, a in areas.items() if a >= min_pixels}
    small = {k for k, a in areas.items() if 0 < a < min_pixels}
    matches = match(dets, truth)
    matched = {i for i, _, _ in matches}
    fp = 0
    for i, d in enumerate(dets):
        if i in matched:
            continue
        ids, counts = np.unique(seg[d.mask], return_counts=True)
        if ids[np.argmax(counts)] not in small:
            fp += 1
    out: dict[str, list] = defaultdict(list)
    out["tp"].append(len(matches))
    out["fp"].append(fp)
    out["gt"].append(len(truth))
    gsm = GSMConfig()
    for i, k, _ in matches:
        e = entities[k]
        out["category_ok"].append(dets[i].category == e.spec.category)
        f = entity_features(dets[i], frame, calib, gsm.surface_bias, gsm.min_points)
        if f is None:
            continue
        out["colour_ok"].append(entity_colour(f) == e.spec.colour)
        if e.spec.category != "plate":
            out["size_ok"].append(entity_size(f) == e.spec.size)
        out["centroid_mm"].append(1000 * float(np.linalg.norm(f[SLICES["centroid"]] - poses[k])))
    return out


def evaluate_detectors(
    detectors: dict[str, Any],
    suites: list[str],
    episodes: int,
    frames: int,
    stride: int,
    resolution: int,
    perturbation: str | None = None,
    min_pixels: int = 15,
) -> dict[str, dict[str, list]]:
    """Per detector name, the pooled lists of :func:`score_frame` over the validation frames,
    plus ``ms`` per frame. Every detector sees the same frames."""
    import gymnasium as gym
    from tqdm import tqdm

    import progal.envs.tasks  # noqa: F401  (registers the suites)
    from progal.envs.expert import ScriptedExpert
    from progal.envs.tasks import env_id
    from progal.seeds import VALIDATION_SEED_BASE
    from progal.utils.render import keep_render_context, setup_render_env

    setup_render_env()
    keep_render_context("cpu")
    pooled: dict[str, dict[str, list]] = {n: defaultdict(list) for n in detectors}
    for suite in suites:
        env = gym.make(
            env_id(suite),
            obs_mode="rgb+depth+segmentation",
            render_backend="cpu",
            camera_resolution=resolution,
            perturbation=perturbation,
        )
        u = env.unwrapped
        try:
            seeds = range(VALIDATION_SEED_BASE, VALIDATION_SEED_BASE + episodes)
            for seed in tqdm(seeds, desc=f"detector-eval {suite}", unit="scene", leave=False):
                obs, _ = env.reset(seed=seed)
                expert = ScriptedExpert(env)
                for f in range(frames):
                    if f:
                        for _ in range(stride):
                            obs, *_ = env.step(expert.act())
                    frame = Frame.from_obs(obs)
                    entities = {e.segmentation_id: e for e in u.entities()}
                    priv = u.privileged_state()
                    poses = {k: true_position(e, priv) for k, e in entities.items()}
                    calib = u.policy_camera_params()
                    for name, make in detectors.items():
                        det = make(env)
                        t0 = time.perf_counter()
                        dets = det.detect(frame)
                        pooled[name]["ms"].append(1000 * (time.perf_counter() - t0))
                        for k, v in score_frame(
                            dets, frame, entities, poses, calib, min_pixels
                        ).items():
                            pooled[name][k].extend(v)
        finally:
            env.close()
    return pooled


def true_position(entity: Any, privileged: dict[str, Any]) -> np.ndarray:
    """An entity's true 3-D position from the env's privileged state (for scoring only)."""
    key = "object_poses" if entity.role == "object" else "receptacle_poses"
    return np.asarray(privileged[key][entity.index][:3], np.float64)


def summarise(pooled: dict[str, list]) -> dict[str, float]:
    """The table row of one detector (module docstring)."""
    tp, fp, gt = (float(np.sum(pooled[k])) for k in ("tp", "fp", "gt"))
    err = np.asarray(pooled["centroid_mm"], float)

    def acc(key: str) -> float:
        v = pooled.get(key, [])
        return float(np.mean(v)) if len(v) else float("nan")

    return {
        "frames": len(pooled["ms"]),
        "instances": int(gt),
        "precision": tp / (tp + fp) if tp + fp else float("nan"),
        "recall": tp / gt if gt else float("nan"),
        "category_acc": acc("category_ok"),
        "colour_acc": acc("colour_ok"),
        "size_acc": acc("size_ok"),
        "centroid_mean_mm": float(err.mean()) if len(err) else float("nan"),
        "centroid_p95_mm": float(np.percentile(err, 95)) if len(err) else float("nan"),
        "ms_per_frame": float(np.mean(pooled["ms"])),
    }
