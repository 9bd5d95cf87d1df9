"""Self-calibration from the robot: the camera's extrinsics (and a focal scale) per episode.

A moved camera moves every lifted centroid (the GSM lifts with the nominal calibration,
:mod:`progal.perception.lifting`). A real robot answers this with hand-eye calibration, and the
robot is always in view: we register the robot's pixels, back-projected with depth, to points
sampled on its link meshes placed by forward kinematics of the observed joints q_t. This is
our own step beyond the paper (paper/departures.md, "Self-calibration from the robot").

The fit, for each focal scale s tried (the intrinsics ``f -> s f``, the principal point kept):

1. **The table plane fixes roll, pitch and height.** The largest plane among the non-robot
   pixels (RANSAC, normals within :data:`PLANE_MAX_TILT_DEG` of the nominal table normal, then
   a least-squares refit on its inliers) is the table top, z = 0 in the world. Its normal n and
   distance h in the camera frame give the camera-to-world rotation's third row (n) and the
   camera's height (h): three of the six degrees of freedom, from thousands of pixels.
2. **The robot fixes yaw and x, y.** What is left is a planar rigid motion. From
   :data:`YAW_STARTS` starting yaws about the plane-aligned nominal pose (the translation of
   each start put where the robot points' centroid meets the model's), an ICP with trimmed
   nearest-neighbour matches (scipy ``cKDTree``, one tree per frame and link) solves a 2-D
   Kabsch each iteration; the start with the lowest trimmed residual is kept. Many starts
   matter: the visible robot is mostly the compact, near-symmetric hand (links 0-6 are out of
   frame), so a single ICP from the nominal pose falls into a wrong minimum beyond about 10 cm.
3. **Frames accumulate over the episode** (the camera does not move within one): each frame
   adds its robot points, matched to the links placed at that frame's q_t, so that several arm
   poses constrain the fit.
4. **Focal scale**: the rigid fit is repeated from the best pose over a grid of scales
   (:data:`FOCAL_SCALES`) and the scale of the lowest residual kept. The hand alone pins it
   poorly; frames with the hand at several places across the image pin it better.

Accept or fall back: the fit is used when its trimmed residual is below
:data:`RESIDUAL_MAX_M` and enough points lie within :data:`INLIER_M` of the model; else the
nominal calibration is kept (as under robot drift, where q_t no longer places the links where
the camera sees them). :class:`CalibrationEstimate` records which was used and why.

Where the robot's pixels come from is an interface (:class:`RobotPixels`): the oracle reads
them from the segmentation's link ids (:class:`OracleRobotPixels`); a learned robot mask plugs
in by returning a mask with no link labels (``links=None``), in which case each point is matched
against all links of its frame. Nothing here reads the evaluation's perturbations or their
parameters (tests/test_dev_perturbations.py guards it).
"""

from __future__ import annotations

import math
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from progal.perception.detector import Frame

#: Starting yaws (degrees, about the world z axis, relative to the plane-aligned nominal pose).
YAW_STARTS: tuple[float, ...] = tuple(float(a) for a in range(-60, 61, 10))
#: The focal scales tried first (intrinsics f -> s f; 1.0 is the rigid fit's), then
#: :data:`FOCAL_STEPS` either side of the best so far, coarse to fine.
FOCAL_SCALES: tuple[float, ...] = (0.85, 0.9, 0.95, 1.05, 1.1, 1.15)
FOCAL_STEPS: tuple[float, ...] = (0.025, 0.0125)
#: RANSAC plane: inlier distance (m), hypotheses, largest tilt from the nominal normal.
PLANE_INLIER_M = 0.004
PLANE_ITERATIONS = 200
PLANE_MAX_TILT_DEG = 35.0
#: ICP: iterations per start, the fraction of matches kept (trimmed), points per frame.
ICP_ITERATIONS = 30
REFINE_ITERATIONS = 16
ICP_KEEP = 0.8
POINTS_PER_FRAME = 250
#: The multi-start search runs on every COARSE_STEP-th model point; its best REFINE_BEST
#: starts are refined on all of them.
COARSE_STEP = 6
REFINE_BEST = 3
PLANE_POINTS = 3000
#: Acceptance: trimmed-mean residual (m) and the fraction of points within INLIER_M.
RESIDUAL_MAX_M = 0.006
INLIER_M = 0.01
MIN_INLIER_FRACTION = 0.6
MIN_ROBOT_POINTS = 150
#: Model sampling: one point per this many square metres of link surface (2.5 mm spacing).
SAMPLE_AREA_M2 = 2.5e-3**2


# ---------------------------------------------------------------------------- kinematics
def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _origin(el: ET.Element | None) -> np.ndarray:
    m = np.eye(4)
    if el is not None:
        m[:3, :3] = _rpy(*(float(v) for v in el.get("rpy", "0 0 0").split()))
        m[:3, 3] = [float(v) for v in el.get("xyz", "0 0 0").split()]
    return m


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: the 3x3 rotation by ``angle`` (rad) about ``axis``."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


@dataclass
class _Joint:
    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray


class RobotModel:
    """A URDF's kinematic tree and points sampled on its visual meshes, per link.

    ``joint_names``: the movable joints in document order (ManiSkill's active-joint order for
    the Panda: joints 1-7, then the two fingers), the order :meth:`link_poses` reads q in.
    ``base``: the robot's mounting pose in the world (4x4), known like the table's."""

    def __init__(self, urdf: str | Path, base: np.ndarray, seed: int = 0) -> None:
        import trimesh

        root = ET.parse(str(urdf)).getroot()
        self.base = np.asarray(base, float)
        self.joints = [
            _Joint(
                j.get("name"),
                j.get("type"),
                j.find("parent").get("link"),
                j.find("child").get("link"),
                _origin(j.find("origin")),
                np.array(
                    [
                        float(v)
                        for v in (
                            j.find("axis").get("xyz") if j.find("axis") is not None else "1 0 0"
                        ).split()
                    ]
                ),
            )
            for j in root.findall("joint")
        ]
        self.joint_names = [j.name for j in self.joints if j.kind != "fixed"]
        children = {j.child for j in self.joints}
        self.root = next(
            lk.get("name") for lk in root.findall("link") if lk.get("name") not in children
        )
        rng = np.random.default_rng(seed)
        self.points: dict[str, np.ndarray] = {}
        self.normals: dict[str, np.ndarray] = {}
        for link in root.findall("link"):
            clouds, normals = [], []
            for vis in link.findall("visual"):
                mesh_el = vis.find("geometry/mesh")
                if mesh_el is None:
                    continue
                mesh = trimesh.load(mesh_el.get("filename"), force="mesh")
                n = int(np.clip(mesh.area / SAMPLE_AREA_M2, 200, 20000))
                pts, face = trimesh.sample.sample_surface(mesh, n, seed=int(rng.integers(2**31)))
                m = _origin(vis.find("origin"))
                clouds.append(np.asarray(pts) @ m[:3, :3].T + m[:3, 3])
                normals.append(np.asarray(mesh.face_normals)[face] @ m[:3, :3].T)
            if clouds:
                self.points[link.get("name")] = np.concatenate(clouds)
                self.normals[link.get("name")] = np.concatenate(normals)

    def link_poses(self, qpos: np.ndarray) -> dict[str, np.ndarray]:
        """World pose (4x4) of every link at joint positions ``qpos`` (``joint_names`` order)."""
        q = dict(zip(self.joint_names, np.asarray(qpos, float).reshape(-1), strict=False))
        poses = {self.root: self.base}
        pending = list(self.joints)
        while pending:
            rest = []
            for j in pending:
                if j.parent not in poses:
                    rest.append(j)
                    continue
                motion = np.eye(4)
                if j.kind in ("revolute", "continuous"):
                    motion[:3, :3] = axis_angle(j.axis, q.get(j.name, 0.0))
                elif j.kind == "prismatic":
                    motion[:3, 3] = j.axis * q.get(j.name, 0.0)
                poses[j.child] = poses[j.parent] @ j.origin @ motion
            if len(rest) == len(pending):
                raise ValueError(
                    f"URDF joints not connected to {self.root}: {[j.name for j in rest]}"
                )
            pending = rest
        return poses

    def world_points(
        self, qpos: np.ndarray, links: list[str] | None = None
    ) -> dict[str, np.ndarray]:
        """The sampled points of ``links`` (default all with meshes), placed at ``qpos``:
        (M, 6) rows of position and unit surface normal."""
        poses = self.link_poses(qpos)
        names = [n for n in (links or list(self.points)) if n in self.points]
        return {
            n: np.hstack(
                [
                    self.points[n] @ poses[n][:3, :3].T + poses[n][:3, 3],
                    self.normals[n] @ poses[n][:3, :3].T,
                ]
            )
            for n in names
        }


def panda_lite_model(base: np.ndarray) -> RobotModel:
    """The model of ``panda_lite`` (:mod:`progal.envs.robot`), whose visual meshes are the ones
    the renderer draws."""
    from progal.envs.robot import lite_urdf_path

    return RobotModel(lite_urdf_path(), base)


# --------------------------------------------------------------------------- robot pixels
class RobotPixels(Protocol):
    """Where the robot is in a frame: ``(mask (H, W) bool, links)``; ``links`` is None (a mask
    with no per-link labels, as a learned robot detector gives) or a list of link names and an
    (H, W) int array indexing it (-1 off the robot)."""

    def __call__(self, frame: Frame) -> tuple[np.ndarray, tuple[list[str], np.ndarray] | None]: ...


class OracleRobotPixels:
    """The oracle's robot pixels: the segmentation's link ids (``{seg_id: link name}``)."""

    def __init__(self, link_of_id: dict[int, str]) -> None:
        self.names = sorted(set(link_of_id.values()))
        self.lut_ids = np.array(sorted(link_of_id), np.int64)
        self.lut_idx = np.array([self.names.index(link_of_id[i]) for i in self.lut_ids], np.int64)

    def __call__(self, frame: Frame) -> tuple[np.ndarray, tuple[list[str], np.ndarray] | None]:
        seg = np.asarray(frame.segmentation).astype(np.int64)
        pos = np.searchsorted(self.lut_ids, seg).clip(0, len(self.lut_ids) - 1)
        hit = self.lut_ids[pos] == seg
        idx = np.where(hit, self.lut_idx[pos], -1)
        return hit, (self.names, idx)


def robot_links_from_env(env: Any) -> dict[int, str]:
    """``{segmentation id: link name}`` of the env's robot (the oracle's table)."""
    robot = env.unwrapped.agent.robot
    return {int(link.per_scene_id[0]): link.name for link in robot.links}


def robot_base_from_env(env: Any) -> np.ndarray:
    """The robot's mounting pose (4x4) in the world."""
    raw = np.asarray(env.unwrapped.agent.robot.pose.raw_pose).reshape(-1, 7)[0].astype(float)
    m = np.eye(4)
    w, x, y, z = raw[3:]
    m[:3, :3] = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    m[:3, 3] = raw[:3]
    return m


# ------------------------------------------------------------------------------ the fit
@dataclass
class CalibrationEstimate:
    """One episode's calibration: what the GSM lifts with and how it was obtained."""

    used: str  # "self" (the fit) or "nominal" (fallback)
    reason: str
    intrinsic_cv: np.ndarray = field(repr=False)
    extrinsic_cv: np.ndarray = field(repr=False)
    focal_scale: float = 1.0
    residual_mm: float = float("nan")
    inlier_fraction: float = float("nan")
    robot_points: int = 0
    frames: int = 0
    seconds: float = 0.0

    def calib(self) -> dict[str, np.ndarray]:
        return {"intrinsic_cv": self.intrinsic_cv, "extrinsic_cv": self.extrinsic_cv}

    def record(self) -> dict[str, Any]:
        """The JSON-able summary an episode's record keeps."""
        d = asdict(self)
        d.pop("intrinsic_cv")
        d["extrinsic_cv"] = np.asarray(self.extrinsic_cv, float).round(6).tolist()
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}


def _rigid_to_extrinsic(r_cw: np.ndarray, t_cw: np.ndarray) -> np.ndarray:
    """World-to-camera 3x4 (OpenCV) of the camera-to-world (R, t)."""
    ext = np.zeros((3, 4))
    ext[:, :3] = r_cw.T
    ext[:, 3] = -r_cw.T @ t_cw
    return ext


def _cam_to_world(extrinsic: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ext = np.eye(4)
    ext[:3, :4] = np.asarray(extrinsic, float)[:3, :4]
    inv = np.linalg.inv(ext)
    return inv[:3, :3], inv[:3, 3]


def _rz(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit ``a`` to unit ``b``."""
    v = np.cross(a, b)
    s, c = np.linalg.norm(v), float(np.dot(a, b))
    if s < 1e-12:
        return np.eye(3)
    return axis_angle(v, math.atan2(s, c))


@dataclass
class _Observed:
    """One frame's pixels, kept focal-free: (u + 0.5 - cx, v + 0.5 - cy, z) per pixel."""

    robot: np.ndarray  # (N, 3)
    link: np.ndarray  # (N,) index into names, -1 unknown
    names: list[str]
    other: np.ndarray  # (M, 3) non-robot pixels (plane candidates)
    model: dict[str, np.ndarray]  # link -> world points at this frame's q_t


def _pixels(depth: np.ndarray, k: np.ndarray, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.nonzero(sel)
    z = depth[v, u].astype(np.float64) / 1000.0
    return np.stack([u + 0.5 - k[0, 2], v + 0.5 - k[1, 2], z], axis=1), (v, u)


def _scale(p: np.ndarray, f: float) -> np.ndarray:
    """Camera-frame points of focal-free pixels at focal length ``f``."""
    return np.stack([p[:, 0] * p[:, 2] / f, p[:, 1] * p[:, 2] / f, p[:, 2]], axis=1)


class SelfCalibrator:
    """Accumulates an episode's frames and fits the camera (module docstring).

    ``observe(frame, qpos)`` adds a frame; ``fit()`` returns a :class:`CalibrationEstimate`
    (the fit or, failing the acceptance test, the nominal calibration)."""

    def __init__(
        self,
        model: RobotModel,
        pixels: RobotPixels,
        nominal: dict[str, np.ndarray],
        *,
        fit_focal: bool = True,
        seed: int = 0,
    ) -> None:
        self.model = model
        self.pixels = pixels
        self.k_nom = np.asarray(nominal["intrinsic_cv"], float)
        self.ext_nom = np.asarray(nominal["extrinsic_cv"], float)[:3, :4]
        self.fit_focal = fit_focal
        self.rng = np.random.default_rng(seed)
        self.frames: list[_Observed] = []

    def observe(self, frame: Frame, qpos: np.ndarray) -> int:
        """Add one frame (its robot pixels and the links at ``qpos``); returns its robot points."""
        depth = np.asarray(frame.depth).reshape(frame.depth.shape[0], frame.depth.shape[1])
        mask, links = self.pixels(frame)
        valid = depth > 0
        robot, (v, u) = _pixels(depth, self.k_nom, mask & valid)
        if links is None:
            names, link = ["*"], np.zeros(len(robot), np.int64)
        else:
            names, idx = links
            link = idx[v, u]
        # a margin around the robot stays out of the plane candidates (mixed-depth edges)
        from scipy.ndimage import binary_dilation

        other, _ = _pixels(depth, self.k_nom, valid & ~binary_dilation(mask, iterations=2))
        if len(robot) > POINTS_PER_FRAME:
            keep = self.rng.choice(len(robot), POINTS_PER_FRAME, replace=False)
            robot, link = robot[keep], link[keep]
        if len(other) > PLANE_POINTS:
            other = other[self.rng.choice(len(other), PLANE_POINTS, replace=False)]
        seen = sorted({names[i] for i in np.unique(link) if i >= 0})
        if names == ["*"]:
            world = self.model.world_points(qpos)
            model = {"*": np.concatenate(list(world.values()))}
        else:
            model = self.model.world_points(qpos, seen)
            keep = np.array([names[i] in model if i >= 0 else False for i in link], bool)
            robot, link = robot[keep], link[keep]
        self.frames.append(_Observed(robot, link, names, other, model))
        return len(robot)

    # ---- the fit --------------------------------------------------------------------
    def _plane(self, pts: np.ndarray, normal_hint: np.ndarray) -> np.ndarray | None:
        """Inlier indices of the largest plane whose normal is near ``normal_hint``."""
        best, best_n = None, 0
        cos_max = math.cos(math.radians(PLANE_MAX_TILT_DEG))
        n_pts = len(pts)
        if n_pts < 50:
            return None
        tri = self.rng.integers(0, n_pts, (PLANE_ITERATIONS, 3))
        a, b, c = pts[tri[:, 0]], pts[tri[:, 1]], pts[tri[:, 2]]
        normals = np.cross(b - a, c - a)
        norm = np.linalg.norm(normals, axis=1)
        ok = norm > 1e-9
        normals[ok] /= norm[ok, None]
        for i in np.nonzero(ok)[0]:
            n = normals[i]
            if abs(float(n @ normal_hint)) < cos_max:
                continue
            inl = np.abs((pts - a[i]) @ n) < PLANE_INLIER_M
            cnt = int(inl.sum())
            if cnt > best_n:
                best, best_n = inl, cnt
        return None if best is None else np.nonzero(best)[0]

    @staticmethod
    def _plane_fit(pts: np.ndarray) -> tuple[np.ndarray, float]:
        """(unit normal pointing at the camera, distance of the camera) of points on a plane."""
        c = pts.mean(0)
        n = np.linalg.svd(pts - c, full_matrices=False)[2][2]
        if n @ c > 0:  # the camera (origin) lies on the normal's side
            n = -n
        return n, float(-(n @ c))

    @staticmethod
    def _icp(
        r_cw: np.ndarray,
        t: np.ndarray,
        pts: np.ndarray,
        groups: list[tuple[np.ndarray, Any, np.ndarray]],
        iterations: int,
        to_plane: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Planar ICP (yaw, x, y) from S starting poses at once: ``r_cw`` (S, 3, 3), ``t``
        (S, 3); returns (R, t, trimmed residual (S,), distances (S, N)). Point-to-point (a 2-D
        Kabsch per step: wide basins, for the search) or point-to-plane (``to_plane``: a
        Gauss-Newton step on n . (x - m), which slides along surfaces, for the refinement)."""
        s_n, n = len(r_cw), len(pts)
        dist = np.empty((s_n, n))
        match = np.empty((s_n, n, 6))
        for it in range(iterations + 1):
            world = np.einsum("sij,nj->sni", r_cw, pts) + t[:, None, :]
            for sel, tree, model in groups:
                d, j = tree.query(world[:, sel].reshape(-1, 3))
                dist[:, sel] = d.reshape(s_n, -1)
                match[:, sel] = model[j].reshape(s_n, -1, 6)
            cut = np.quantile(dist, ICP_KEEP, axis=1)
            keep = (dist <= cut[:, None]).astype(float)
            if it == iterations:
                break
            w = keep / keep.sum(1, keepdims=True)
            a, b = world[..., :2], match[..., :2]
            ca = np.einsum("sn,sni->si", w, a)
            if to_plane:
                nrm = match[..., 3:]
                res = np.einsum("sni,sni->sn", nrm, world - match[..., :3])
                x = a - ca[:, None]
                jac = np.stack([nrm[..., 1] * x[..., 0] - nrm[..., 0] * x[..., 1],
                                nrm[..., 0], nrm[..., 1]], axis=-1)  # fmt: skip
                lhs = np.einsum("sn,sni,snj->sij", w, jac, jac) + 1e-6 * np.eye(3)
                step = -np.linalg.solve(lhs, np.einsum("sn,sni,sn->si", w, jac, res)[..., None])
                theta, dxy = step[:, 0, 0], step[:, 1:, 0]
                shift_xy = ca + dxy
            else:
                cb = np.einsum("sn,sni->si", w, b)
                h = np.einsum("sn,sni,snj->sij", w, a - ca[:, None], b - cb[:, None])
                theta = np.arctan2(h[:, 0, 1] - h[:, 1, 0], h[:, 0, 0] + h[:, 1, 1])
                shift_xy = cb
            c, sn = np.cos(theta), np.sin(theta)
            rz = np.zeros((s_n, 3, 3))
            rz[:, 0, 0], rz[:, 0, 1], rz[:, 1, 0], rz[:, 1, 1], rz[:, 2, 2] = c, -sn, sn, c, 1
            shift = np.zeros((s_n, 3))
            shift[:, :2] = shift_xy - np.einsum("sij,sj->si", rz[:, :2, :2], ca)
            r_cw = rz @ r_cw
            t = np.einsum("sij,sj->si", rz, t) + shift
        trimmed = (dist * keep).sum(1) / keep.sum(1)
        return r_cw, t, trimmed, dist

    def _fit_scale(self, s: float, starts: list[tuple[np.ndarray, np.ndarray]] | None):
        """The best rigid fit at focal scale ``s``: (R, t, residual, distances) or None.
        Without ``starts``: the multi-start search (on a decimated model, the best
        :data:`REFINE_BEST` refined on the full one); with them, a refinement of each."""
        from scipy.spatial import cKDTree

        f = self.k_nom[0, 0] * s
        other = np.concatenate([_scale(o.other, f) for o in self.frames])
        r_nom, t_nom = _cam_to_world(self.ext_nom)
        hint = r_nom.T @ np.array([0.0, 0.0, 1.0])  # the nominal table normal, camera frame
        if self._plane_idx is None:
            self._plane_idx = self._plane(other, hint)
            if self._plane_idx is None:
                return None
        n_c, h = self._plane_fit(other[self._plane_idx])
        up = np.array([0.0, 0.0, 1.0])
        r_base = _min_rotation(r_nom @ n_c, up) @ r_nom
        pts, off = [], 0
        full, coarse = [], []
        for fr in self.frames:
            p = _scale(fr.robot, f)
            pts.append(p)
            for li, name in enumerate(fr.names):
                sel = np.nonzero(fr.link == li)[0] + off
                if len(sel) and name in fr.model:
                    m = fr.model[name]
                    full.append((sel, self._tree(m), m))
                    mc = m[::COARSE_STEP]
                    coarse.append((sel, cKDTree(mc[:, :3]), mc))
            off += len(p)
        pts = np.concatenate(pts)
        if starts is None:
            model_all = np.concatenate([g[2][:, :3] for g in coarse])
            rs, ts = [], []
            for yaw in YAW_STARTS:
                r = _rz(math.radians(yaw)) @ r_base
                w = pts @ r.T
                for centred in (True, False):
                    t = np.array([t_nom[0], t_nom[1], h])
                    if centred:
                        t[:2] = model_all[:, :2].mean(0) - w[:, :2].mean(0)
                    elif yaw:
                        continue  # the nominal position only with the nominal yaw
                    rs.append(r)
                    ts.append(t)
            r, t, res, _ = self._icp(np.stack(rs), np.stack(ts), pts, coarse, ICP_ITERATIONS)
            top = np.argsort(res)[:REFINE_BEST]
            r, t, res, dist = self._icp(r[top], t[top], pts, full, REFINE_ITERATIONS, True)
        else:  # re-level previous poses on this scale's plane, keep their yaw and x, y
            r = np.stack([_min_rotation(r0 @ n_c, up) @ r0 for r0, _ in starts])
            t = np.stack([np.array([t0[0], t0[1], h]) for _, t0 in starts])
            r, t, res, dist = self._icp(r, t, pts, full, REFINE_ITERATIONS // 2, True)
        i = int(np.argmin(res))
        return r[i], t[i], float(res[i]), dist[i]

    def _tree(self, m: np.ndarray):
        """A cKDTree of model points, cached per array (the scales share the frames' links)."""
        from scipy.spatial import cKDTree

        key = id(m)
        if key not in self._trees:
            self._trees[key] = cKDTree(m[:, :3])
        return self._trees[key]

    def fit(self) -> CalibrationEstimate:
        """Fit the accumulated frames; the nominal calibration when the fit is not accepted."""
        t0 = time.perf_counter()
        n_pts = sum(len(fr.robot) for fr in self.frames)

        def nominal(reason: str, **kw: Any) -> CalibrationEstimate:
            return CalibrationEstimate(
                "nominal",
                reason,
                self.k_nom.copy(),
                self.ext_nom.copy(),
                robot_points=n_pts,
                frames=len(self.frames),
                seconds=time.perf_counter() - t0,
                **kw,
            )

        if n_pts < MIN_ROBOT_POINTS:
            return nominal(f"{n_pts} robot points < {MIN_ROBOT_POINTS}")
        self._plane_idx = None
        self._trees: dict[int, Any] = {}
        best = self._fit_scale(1.0, None)
        if best is None:
            return nominal("no table plane near the nominal normal")
        scale = 1.0
        if self.fit_focal:
            rigid = (best[0], best[1])
            for s in FOCAL_SCALES:
                out = self._fit_scale(s, [rigid])
                if out is not None and out[2] < best[2]:
                    best, scale = out, s
            for step in FOCAL_STEPS:
                centre = scale
                for s in (centre - step, centre + step):
                    out = self._fit_scale(s, [(best[0], best[1])])
                    if out is not None and out[2] < best[2]:
                        best, scale = out, s
        r, t, resid, dist = best
        inliers = float(np.mean(dist < INLIER_M))
        k = self.k_nom.copy()
        k[0, 0] *= scale
        k[1, 1] *= scale
        est = CalibrationEstimate(
            "self",
            "fit accepted",
            k,
            _rigid_to_extrinsic(r, t),
            scale,
            1000 * resid,
            inliers,
            n_pts,
            len(self.frames),
            time.perf_counter() - t0,
        )
        if resid > RESIDUAL_MAX_M or inliers < MIN_INLIER_FRACTION:
            fall = nominal(
                f"residual {1000 * resid:.1f} mm (max {1000 * RESIDUAL_MAX_M:g}) or inliers "
                f"{inliers:.2f} (min {MIN_INLIER_FRACTION:g})",
                focal_scale=scale,
                residual_mm=1000 * resid,
                inlier_fraction=inliers,
            )
            return fall
        return est


def pose_error(est_extrinsic: np.ndarray, true_extrinsic: np.ndarray) -> tuple[float, float]:
    """(rotation error in degrees, camera-position error in metres) between two extrinsics."""
    r1, t1 = _cam_to_world(est_extrinsic)
    r2, t2 = _cam_to_world(true_extrinsic)
    c = (np.trace(r1.T @ r2) - 1) / 2
    return math.degrees(math.acos(float(np.clip(c, -1, 1)))), float(np.linalg.norm(t1 - t2))
