"""Camera: viewpoint shift, distance, rotation in place, FOV change.

LIBERO-Plus moves its camera by azimuth up to +-75 deg, elevation up to +15 deg, distance
x1.15-2.0 and yaw/pitch 2-10 deg. We split those into named sub-dimensions so that the
paper's breakdown (tab:robustness_breakdown: "viewpoint shift", "FOV change") reads off one
sub-dimension each:

- ``viewpoint``: the camera orbits the point it looks at (its optical axis meets the table,
  z = 0): azimuth +-15 l deg about the world z axis (sign drawn per episode) and elevation
  +3 l deg, at constant distance, still looking at that point (level l = 1..5).
- ``distance``: the camera moves along its line of sight, the distance to that point x1.15,
  1.35, 1.55, 1.75, 2.0.
- ``rotation``: the camera turns in place by 2 l deg about a random axis orthogonal to the
  optical axis (a mix of yaw and pitch, the direction drawn per episode).
- ``fov``: zoom in or out (drawn per episode): the focal length x s or / s,
  s = 1.1, 1.2, 1.35, 1.5, 1.7, through ``set_fovy(..., compute_x=True)``. LIBERO-Plus has no
  FOV change; the paper's breakdown reports one.

All act at ``on_episode`` on the env's sensor cameras, from the config's nominal pose, without a
reconfigure (ManiSkill allows pose and FOV changes per reset). The policy is never told:
``policy_camera_params()`` stays the nominal calibration; with ``recalibrated=True`` the evaluation
gives the GSM the true one.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import sapien

from progal.envs.perturbations.registry import Perturbation, register


def rotation_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: the rotation by ``angle`` (rad) about the unit ``axis``."""
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def look_point(pose: sapien.Pose) -> np.ndarray:
    """Where the optical axis (SAPIEN camera +x) of ``pose`` meets the table plane z = 0."""
    forward = pose.to_transformation_matrix()[:3, 0]
    if forward[2] > -1e-3:
        raise ValueError(f"the camera at {pose} does not look down at the table")
    return pose.p - forward * (pose.p[2] / forward[2])


def _compose(rot: np.ndarray, pivot: np.ndarray, pose: sapien.Pose) -> sapien.Pose:
    """The rigid motion "rotate by ``rot`` about ``pivot``" applied to ``pose``."""
    m = pose.to_transformation_matrix()
    out = np.eye(4)
    out[:3, :3] = rot @ m[:3, :3]
    out[:3, 3] = pivot + rot @ (m[:3, 3] - pivot)
    return sapien.Pose(out)


def sensor_cameras(env: Any) -> dict[str, Any]:
    """The env's sensor cameras (empty with ``render_backend="none"``)."""
    from mani_skill.sensors.camera import Camera

    base = env.unwrapped
    return {uid: s for uid, s in base._sensors.items() if isinstance(s, Camera)}


def nominal_pose(cam: Any) -> sapien.Pose:
    """The camera's nominal pose: its config's (the env restores it every episode)."""
    raw = cam.config.pose.raw_pose.reshape(-1, 7)[0].cpu().numpy().astype(float)
    return sapien.Pose(raw[:3], raw[3:])


class CameraPerturbation(Perturbation):
    """Base: move each sensor camera at ``on_episode``; subclasses define :meth:`move`."""

    dimension = "camera"

    def move(self, pose: sapien.Pose, rng: np.random.Generator) -> sapien.Pose:
        raise NotImplementedError

    def on_episode(self, env: Any, rng: np.random.Generator) -> None:
        seed = int(rng.integers(2**63))  # the same motion for every camera of the episode
        for uid, cam in sensor_cameras(env).items():
            pose = self.move(nominal_pose(cam), np.random.default_rng(seed))
            cam.camera.set_local_pose(pose)
            self.applied[uid] = {"p": pose.p.tolist(), "q": pose.q.tolist()}


@register
class Viewpoint(CameraPerturbation):
    sub = "viewpoint"
    description = "camera orbits its look-at point: azimuth and elevation"
    schedule = tuple({"azimuth_deg": 15 * lv, "elevation_deg": 3 * lv} for lv in range(1, 6))
    magnitude_format = "azimuth +-{azimuth_deg} deg, elevation +{elevation_deg} deg"
    MAX_ELEVATION_DEG = 85.0

    def move(self, pose: sapien.Pose, rng: np.random.Generator) -> sapien.Pose:
        pivot = look_point(pose)
        v = pose.p - pivot
        sign = 1.0 if rng.random() < 0.5 else -1.0
        azimuth = sign * math.radians(self.params["azimuth_deg"])
        elevation0 = math.asin(v[2] / np.linalg.norm(v))
        top = math.radians(self.MAX_ELEVATION_DEG)
        elevation = min(math.radians(self.params["elevation_deg"]), top - elevation0)
        tilt = rotation_matrix(np.cross(v, [0.0, 0.0, 1.0]), elevation)
        rot = rotation_matrix(np.array([0.0, 0.0, 1.0]), azimuth) @ tilt
        self.applied["azimuth_deg"] = math.degrees(azimuth)
        self.applied["elevation_deg"] = math.degrees(elevation)
        return _compose(rot, pivot, pose)


@register
class Distance(CameraPerturbation):
    sub = "distance"
    description = "camera moves along its line of sight, away from its look-at point"
    schedule = tuple({"factor": f} for f in (1.15, 1.35, 1.55, 1.75, 2.0))
    magnitude_format = "distance x{factor:g}"

    def move(self, pose: sapien.Pose, rng: np.random.Generator) -> sapien.Pose:
        pivot = look_point(pose)
        m = pose.to_transformation_matrix()
        m[:3, 3] = pivot + self.params["factor"] * (pose.p - pivot)
        return sapien.Pose(m)


@register
class Rotation(CameraPerturbation):
    sub = "rotation"
    description = "camera turns in place (yaw/pitch about a random axis across the view)"
    schedule = tuple({"angle_deg": 2 * lv} for lv in range(1, 6))
    magnitude_format = "{angle_deg} deg yaw/pitch"

    def move(self, pose: sapien.Pose, rng: np.random.Generator) -> sapien.Pose:
        m = pose.to_transformation_matrix()
        phi = rng.uniform(0.0, 2.0 * math.pi)
        axis = math.cos(phi) * m[:3, 1] + math.sin(phi) * m[:3, 2]  # camera left / up
        self.applied["axis_phi_deg"] = math.degrees(phi)
        rot = rotation_matrix(axis, math.radians(self.params["angle_deg"]))
        return _compose(rot, pose.p, pose)


@register
class FieldOfView(Perturbation):
    dimension = "camera"
    sub = "fov"
    description = "zoom in or out: the renderer's focal length scaled (FOV change)"
    schedule = tuple({"focal_scale": s} for s in (1.1, 1.2, 1.35, 1.5, 1.7))
    magnitude_format = "focal length x or / {focal_scale:g}"

    def on_episode(self, env: Any, rng: np.random.Generator) -> None:
        zoom_in = rng.random() < 0.5
        scale = self.params["focal_scale"] if zoom_in else 1.0 / self.params["focal_scale"]
        for uid, cam in sensor_cameras(env).items():
            fovy = cam.config.fov
            new = 2.0 * math.atan(math.tan(fovy / 2.0) / scale)
            cam.camera.set_fovy(new, compute_x=True)
            cam.camera._cached_intrinsic_matrix = None  # else intrinsic_cv stays stale
            self.applied[uid] = {"focal_scale": scale, "fovy_deg": math.degrees(new)}
