"""Prop. 2's Assumption 2 (Lipschitz grounding) on a trained checkpoint.

``||g'_t - g_t||_2 <= L_Psi d_G(T, id)`` for camera motions ``T``: fixed validation scenes
(seeds of the validation block) are rendered at the nominal camera and under each level of a
camera perturbation (``camera/viewpoint`` by default, :mod:`progal.envs.perturbations.camera`);
on the first frame the GSM (learned detector, the *nominal* calibration, as at test time)
gives E_t and SACA of the checkpoint gives ``g_t`` for the first sub-goal of the plan
(:meth:`progal.models.modeling.ProgalModel.fast_inputs`). ``d_G(T, id)``: for ``viewpoint``
and ``rotation`` the geodesic angle (rad) of the camera's rotation ``R' R^T`` (the orbit about
the look-at point is a rigid motion whose rotation part is that angle); for ``distance`` the
camera centre's displacement (m); for ``fov`` ``|log(f'/f)|``. Its value comes from the pose
the perturbation applied (``Perturbation.applied``), not from the level's nominal
parameters, so the elevation clip near the zenith is included.

Fits (over every scene and level >= 1; 95% intervals from a bootstrap over *scenes*):

* ``slope``: least squares through the origin, ``sum d ||dg|| / sum d^2``.
* ``max_ratio``: ``max ||dg|| / d``, the smallest ``L_Psi`` the data allow (its bootstrap
  lower end is biased low, a maximum's bootstrap always is).

Per level: mean ``||dg||`` with its scene-bootstrap interval against the linear bound
``slope_hi * d``. ``verdict``: ``holds`` if the mean's upper end is at most the bound,
``fails`` if its lower end exceeds it (``||dg||`` grows faster than linearly there),
``inconclusive`` otherwise. ``vacuous``: the bound ``max_ratio * d`` is at least the scenes'
median *value gap* (the distance from the attended entity's SACA value to the nearest other
entity's): beyond it the bound no longer rules out that g_t has moved to another entity,
so it says nothing about grounding; ``vacuous_slope`` the same with ``slope_hi * d``.
``moved_5cm``: the fraction of scenes whose attended entity's perceived centroid moved by more
than 5 cm (an attention switch, or the GSM lifting the shifted view with the nominal
calibration, which displaces every centroid).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from progal.theory.trained import r6

SUITES = ("object", "spatial")
SWITCH_M = 0.05


def rotation_angle(r: np.ndarray) -> float:
    return float(math.acos(max(-1.0, min(1.0, (np.trace(r) - 1) / 2))))


def camera_distance(sub: str, nominal: Any, perturbed: Any, fov_ratio: float = 1.0) -> float:
    """``d_G(T, id)`` of one applied camera perturbation (module docstring)."""
    if sub == "fov":
        return abs(math.log(fov_ratio))
    m0, m1 = nominal.to_transformation_matrix(), perturbed.to_transformation_matrix()
    if sub == "distance":
        return float(np.linalg.norm(m1[:3, 3] - m0[:3, 3]))
    return rotation_angle(m1[:3, :3] @ m0[:3, :3].T)


@torch.no_grad()
def first_frame(env: Any, agent: Any, seed: int, perturbation: Any) -> dict[str, Any] | None:
    """Reset ``env`` to scene ``seed`` under ``perturbation`` (None: nominal) and return
    g_t, the attended entity's centroid, the value gap and the camera pose of its first frame
    (None when the plan fails or nothing is perceived)."""
    import sapien

    from progal.envs.perturbations.camera import nominal_pose, sensor_cameras
    from progal.evaluation.agents import proprio
    from progal.perception.dataset import MAX_ENTITIES
    from progal.perception.detector import Frame
    from progal.perception.features import SLICES

    u = env.unwrapped
    u.hooks = perturbation
    env.reset(seed=seed)
    agent.reset(env)
    if agent.planner_free or not agent.plan.ok:
        return None
    obs = u.observe()
    feats, mask = agent.gsm.update(Frame.from_obs(obs), agent.calib).padded(MAX_ENTITIES)
    if not mask.any():
        return None
    batch = {
        "instruction_emb": agent.instruction_emb,
        "q": torch.from_numpy(proprio(obs)),
        "template_tokens": agent.tokens[0],
        "entity_feats": torch.from_numpy(feats),
        "entity_mask": torch.from_numpy(mask),
    }
    batch = {k: v.unsqueeze(0) for k, v in batch.items()}
    model = agent.policy.model
    _, out, _ = model.fast_inputs(batch)
    _, values, _ = model.ground(batch)
    a = out.attention[0].numpy()
    top = int(np.argmax(a))
    v = values[0].numpy()
    others = [j for j in np.flatnonzero(mask) if j != top]
    gap = min(float(np.linalg.norm(v[top] - v[j])) for j in others) if others else float("nan")
    uid, cam = next(iter(sensor_cameras(env).items()))
    nominal = nominal_pose(cam)
    applied = perturbation.applied.get(uid) if perturbation is not None else None
    pose = sapien.Pose(applied["p"], applied["q"]) if applied else nominal
    return {
        "g": out.g[0].numpy().astype(np.float64),
        "centroid": feats[top, SLICES["centroid"]].astype(np.float64),
        "gap": gap,
        "pose": pose,
        "nominal": nominal,
        "entropy": float(out.entropy[0]),
    }


def _boot(stat, n_scenes: int, n_boot: int, seed: int) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    vals = [stat(rng.integers(0, n_scenes, n_scenes)) for _ in range(n_boot)]
    lo, hi = np.quantile(vals, [0.025, 0.975])
    return float(lo), float(hi)


def fit(d: np.ndarray, dg: np.ndarray, gap: np.ndarray, *, n_boot: int = 1000, seed: int = 0):
    """Fits and per-level rows from ``d`` and ``dg`` (scenes x levels, level 1..5) and each
    scene's nominal value gap (module docstring). Returns (summary, level rows)."""
    n_scenes, n_levels = d.shape

    def slope(ix):
        return float((d[ix] * dg[ix]).sum() / (d[ix] ** 2).sum())

    def max_ratio(ix):
        return float(np.max(dg[ix] / d[ix]))

    all_ix = np.arange(n_scenes)
    s, (s_lo, s_hi) = slope(all_ix), _boot(slope, n_scenes, n_boot, seed)
    m, (m_lo, m_hi) = max_ratio(all_ix), _boot(max_ratio, n_scenes, n_boot, seed + 1)
    gap_med = float(np.nanmedian(gap))
    summary = {
        "slope": r6(s),
        "slope_lo": r6(s_lo),
        "slope_hi": r6(s_hi),
        "max_ratio": r6(m),
        "max_ratio_lo": r6(m_lo),
        "max_ratio_hi": r6(m_hi),
        "gap_median": r6(gap_med),
        "scenes": n_scenes,
    }
    rows = []
    for lv in range(n_levels):
        mean = float(dg[:, lv].mean())
        lo, hi = _boot(lambda ix, lv=lv: float(dg[ix, lv].mean()), n_scenes, n_boot, seed + lv)
        dl = float(d[:, lv].mean())
        bound = s_hi * dl
        v = "holds" if hi <= bound else ("fails" if lo > bound else "inconclusive")
        rows.append(
            {
                "level": lv + 1,
                "d": r6(dl),
                "dg_mean": r6(mean),
                "dg_lo": r6(lo),
                "dg_hi": r6(hi),
                "dg_max": r6(float(dg[:, lv].max())),
                "ratio_mean": r6(float((dg[:, lv] / d[:, lv]).mean())),
                "bound_slope_hi": r6(bound),
                "bound_max_ratio": r6(m * dl),
                "vacuous": bool(m * dl >= gap_med),
                "vacuous_slope": bool(bound >= gap_med),
                "verdict": v,
            }
        )
    return summary, rows


def check_lipschitz(
    policy: torch.nn.Module,
    backbone: Path,
    *,
    sub: str = "viewpoint",
    suites: tuple[str, ...] = SUITES,
    scenes: int = 10,
    resolution: int = 128,
    n_boot: int = 1000,
    seed: int = 0,
    progress: bool = True,
) -> dict[str, Any]:
    """Render, run GSM + SACA, fit (module docstring); ``scenes`` split over ``suites``."""
    from progal.envs.perturbations import make_perturbation
    from progal.evaluation.agents import make_agent
    from progal.evaluation.rollout import make_eval_env
    from progal.seeds import VALIDATION_SEED_BASE

    agent = make_agent(policy, "progal", backbone=backbone)
    per = [scenes // len(suites) + (i < scenes % len(suites)) for i in range(len(suites))]
    records, d_rows, dg_rows, gaps, dg_parts = [], [], [], [], []
    for suite, count in zip(suites, per, strict=True):
        env = make_eval_env(suite, resolution)
        try:
            for i in range(count):
                scene = VALIDATION_SEED_BASE + 10_000 * seed + i
                base = first_frame(env, agent, scene, None)
                if base is None:
                    continue
                ds, dgs, parts = [], [], []
                for level in range(1, 6):
                    p = make_perturbation(f"camera/{sub}:{level}")
                    f = first_frame(env, agent, scene, p)
                    ratio = float(p.params.get("focal_scale", p.params.get("factor", 1.0)))
                    dist = camera_distance(sub, base["nominal"], f["pose"], ratio)
                    delta = f["g"] - base["g"]
                    dgn = float(np.linalg.norm(delta))
                    cd = policy.config.d
                    moved = float(np.linalg.norm(f["centroid"] - base["centroid"]))
                    ds.append(dist)
                    dgs.append(dgn)
                    parts.append(moved > SWITCH_M)
                    records.append(
                        {
                            "suite": suite,
                            "scene": scene,
                            "level": level,
                            "d": r6(dist),
                            "dg": r6(dgn),
                            "dg_embedding": r6(float(np.linalg.norm(delta[:cd]))),
                            "dg_geometry": r6(float(np.linalg.norm(delta[cd:]))),
                            "attended_moved_m": r6(moved),
                            "entropy": r6(f["entropy"]),
                            "entropy_nominal": r6(base["entropy"]),
                            "gap_nominal": r6(base["gap"]),
                        }
                    )
                    if progress:
                        print(
                            f"[theory lipschitz] {suite} {scene} level {level}: d={dist:.4f} "
                            f"|dg|={dgn:.4f}",
                            flush=True,
                        )
                d_rows.append(ds)
                dg_rows.append(dgs)
                dg_parts.append(parts)
                gaps.append(base["gap"])
        finally:
            env.close()
    d, dg = np.array(d_rows), np.array(dg_rows)
    summary, rows = fit(d, dg, np.array(gaps), n_boot=n_boot, seed=seed)
    switched = np.array(dg_parts).mean(0)
    for r, sw in zip(rows, switched, strict=True):
        r["moved_5cm"] = r6(float(sw))
    metric = {"fov": "|log focal ratio|", "distance": "camera centre displacement (m)"}
    return {
        "perturbation": f"camera/{sub}",
        "metric": metric.get(sub, "rotation angle (rad)"),
        "summary": summary,
        "rows": rows,
        "scenes": records,
    }
