"""``progal calib-eval``: how well the GSM's self-calibration recovers the camera.

On validation scenes (:data:`progal.seeds.VALIDATION_SEED_BASE`; the evaluation block is never
read), nominal and under each development camera shift
(:mod:`progal.evaluation.dev_perturbations`), the scripted expert runs and a frame is taken at
its first observation and every ``stride`` steps; the self-calibration
(:mod:`progal.perception.self_calibration`, oracle robot pixels from the segmentation's link
ids) fits the accumulated frames once per episode. Per episode:

- rotation (degrees) and camera-position (cm) error of the calibration the GSM would lift with
  (the fit, or the nominal one where the fit fell back) against the true one;
- whether it fell back, the focal scale found against the true one, the fit's seconds;
- the GSM's centroid error (mm) of every object and plate the oracle detector finds in the
  episode's frames, lifted with that calibration, beside the nominal and the true calibration.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

SHIFTS = ("nominal", "dev/camera:orbit", "dev/camera:translate", "dev/camera:rotate",
          "dev/camera:fov", "dev/camera:mixed", "dev/camera:wide")  # fmt: skip


def centroid_errors(frames: list, env: Any, calib: dict, truth: list[dict]) -> list[float]:
    """Centroid errors (mm) of the oracle detector's entities in ``frames``, lifted with
    ``calib``."""
    from progal.perception.detector import labels_from_env
    from progal.perception.detector_factory import make_detector
    from progal.perception.features import SLICES
    from progal.perception.gsm import GSMConfig, entity_features

    det = make_detector("oracle", labels=labels_from_env(env))
    cfg = GSMConfig()
    out = []
    for frame, poses in zip(frames, truth, strict=True):
        for d in det.detect(frame):
            k = int(np.bincount(frame.segmentation[d.mask].astype(np.int64).ravel()).argmax())
            if k not in poses:
                continue
            f = entity_features(d, frame, calib, cfg.surface_bias, cfg.min_points)
            if f is not None:
                out.append(1000 * float(np.linalg.norm(f[SLICES["centroid"]] - poses[k])))
    return out


def run_calibration(
    suites: list[str],
    episodes: int,
    frames: int,
    stride: int,
    resolution: int,
    shifts: tuple[str, ...] = SHIFTS,
    fit_focal: bool = True,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """One record per (shift, suite, validation scene): module docstring."""
    import gymnasium as gym
    from tqdm import tqdm

    import progal.envs.tasks  # noqa: F401  (registers the suites)
    from progal.envs.expert import ScriptedExpert
    from progal.envs.tasks import env_id
    from progal.evaluation.dev_perturbations import make_dev_perturbation
    from progal.perception.detector import Frame
    from progal.perception.detector_eval import true_position
    from progal.perception.self_calibration import (
        OracleRobotPixels,
        SelfCalibrator,
        panda_lite_model,
        pose_error,
        robot_base_from_env,
        robot_links_from_env,
    )
    from progal.seeds import VALIDATION_SEED_BASE, check_scene_seeds
    from progal.utils.render import keep_render_context, setup_render_env

    setup_render_env()
    keep_render_context("cpu")
    seeds = list(range(VALIDATION_SEED_BASE, VALIDATION_SEED_BASE + episodes))
    check_scene_seeds(seeds, "validation")
    records = []
    model = None
    for shift in shifts:
        hooks = None if shift == "nominal" else make_dev_perturbation(shift)
        for suite in suites:
            env = gym.make(
                env_id(suite),
                obs_mode="rgb+depth+segmentation",
                render_backend="cpu",
                camera_resolution=resolution,
                perturbation=hooks,
            )
            u = env.unwrapped
            try:
                for seed in tqdm(seeds, desc=f"calib-eval {shift} {suite}", disable=not progress):
                    obs, _ = env.reset(seed=seed)
                    if model is None:
                        model = panda_lite_model(robot_base_from_env(env))
                    nominal = u.policy_camera_params()
                    true = u.policy_camera_params(recalibrated=True)
                    cal = SelfCalibrator(
                        model, OracleRobotPixels(robot_links_from_env(env)), nominal,
                        fit_focal=fit_focal, seed=seed,
                    )  # fmt: skip
                    expert = ScriptedExpert(env)
                    shots, truth = [], []
                    for f in range(frames):
                        if f:
                            for _ in range(stride):
                                obs, *_ = env.step(expert.act())
                        frame = Frame.from_obs(obs)
                        qpos = np.asarray(obs["agent"]["qpos"]).reshape(-1)
                        cal.observe(frame, qpos)
                        priv = u.privileged_state()
                        shots.append(frame)
                        truth.append(
                            {e.segmentation_id: true_position(e, priv) for e in u.entities()}
                        )
                    t0 = time.perf_counter()
                    est = cal.fit()
                    fit_s = time.perf_counter() - t0
                    rot, trans = pose_error(est.extrinsic_cv, true["extrinsic_cv"])
                    f_true = float(true["intrinsic_cv"][0, 0] / nominal["intrinsic_cv"][0, 0])
                    records.append(
                        {
                            "shift": shift,
                            "suite": suite,
                            "seed": seed,
                            "used": est.used,
                            "reason": est.reason,
                            "rotation_deg": rot,
                            "translation_cm": 100 * trans,
                            "focal_scale": est.focal_scale,
                            "focal_scale_true": f_true,
                            "residual_mm": est.residual_mm,
                            "inlier_fraction": est.inlier_fraction,
                            "robot_points": est.robot_points,
                            "fit_s": fit_s,
                            "nominal_rotation_deg": pose_error(
                                nominal["extrinsic_cv"], true["extrinsic_cv"]
                            )[0],
                            "nominal_translation_cm": 100
                            * pose_error(nominal["extrinsic_cv"], true["extrinsic_cv"])[1],
                            "centroid_mm": centroid_errors(shots, env, est.calib(), truth),
                            "centroid_nominal_mm": centroid_errors(shots, env, nominal, truth),
                            "centroid_true_mm": centroid_errors(shots, env, true, truth),
                        }
                    )
            finally:
                env.close()
    return records


def _p(v: list[float], q: float) -> float:
    return float(np.percentile(v, q)) if len(v) else float("nan")


def summarise(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per shift: p50/p95 of the pose errors, fallback rate, centroid error p95."""
    rows = []
    for shift in dict.fromkeys(r["shift"] for r in records):
        rs = [r for r in records if r["shift"] == shift]
        rot = [r["rotation_deg"] for r in rs]
        tr = [r["translation_cm"] for r in rs]
        cen = [e for r in rs for e in r["centroid_mm"]]
        rows.append(
            {
                "shift": shift,
                "episodes": len(rs),
                "rot_p50_deg": _p(rot, 50),
                "rot_p95_deg": _p(rot, 95),
                "trans_p50_cm": _p(tr, 50),
                "trans_p95_cm": _p(tr, 95),
                "fallback_rate": float(np.mean([r["used"] == "nominal" for r in rs])),
                "focal_err_p95": _p(
                    [abs(r["focal_scale"] - r["focal_scale_true"]) for r in rs], 95
                ),
                "centroid_p50_mm": _p(cen, 50),
                "centroid_p95_mm": _p(cen, 95),
                "centroid_nominal_p95_mm": _p(
                    [e for r in rs for e in r["centroid_nominal_mm"]], 95
                ),
                "centroid_true_p95_mm": _p([e for r in rs for e in r["centroid_true_mm"]], 95),
                "fit_s_mean": float(np.mean([r["fit_s"] for r in rs])),
            }
        )
    return rows
