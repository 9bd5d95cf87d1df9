"""Back-projection of depth pixels to world-frame 3-D with the NOMINAL calibration.

The GSM lifts with the nominal intrinsics/extrinsics, never the perturbed
ones, so a camera shift moves g_t (Prop. 2). Conventions (ManiSkill 3): depth is
int16 millimetres along the camera's optical axis; ``intrinsic_cv`` is the OpenCV K;
``extrinsic_cv`` maps world to camera (OpenCV axes, 3x4 or 4x4). Pixel (u, v) has its centre at
(u + 0.5, v + 0.5): without the offset a 25 mm sphere measured about 4 mm off.
"""

from __future__ import annotations

import numpy as np


def backproject(
    depth_mm: np.ndarray, intrinsic: np.ndarray, extrinsic: np.ndarray, mask: np.ndarray | None
) -> np.ndarray:
    """World-frame points (M, 3) in metres of the pixels in ``mask`` with depth > 0."""
    depth = np.asarray(depth_mm).reshape(depth_mm.shape[0], depth_mm.shape[1]).astype(np.float64)
    sel = depth > 0 if mask is None else (np.asarray(mask, bool) & (depth > 0))
    v, u = np.nonzero(sel)
    z = depth[v, u] / 1000.0
    fx, fy, cx, cy = intrinsic[0, 0], intrinsic[1, 1], intrinsic[0, 2], intrinsic[1, 2]
    cam = np.stack([(u + 0.5 - cx) / fx * z, (v + 0.5 - cy) / fy * z, z], axis=1)
    ext = np.eye(4)
    ext[:3, :4] = np.asarray(extrinsic, np.float64)[:3, :4]
    cam2world = np.linalg.inv(ext)
    return cam @ cam2world[:3, :3].T + cam2world[:3, 3]


def camera_position(extrinsic: np.ndarray) -> np.ndarray:
    ext = np.eye(4)
    ext[:3, :4] = np.asarray(extrinsic, np.float64)[:3, :4]
    return np.linalg.inv(ext)[:3, 3]


# Visible-surface bias factor: the mean of the visible points lies SURFACE_BIAS x (half the
# smallest extent) in front of the centre along the view ray. A visible hemisphere's
# projected-area-weighted mean lies 2/3 r in front; a face-on cube face r; flat plates show
# their top face. Fitted by least squares (0.9) on 57 objects and plates of object-suite
# seeds 1000-1011, disjoint from the evaluation seeds of ``progal gsm-error`` (0, 1, ...).
SURFACE_BIAS = 0.9


#: Points farther than this many robust standard deviations (1.4826 x MAD) plus
#: :data:`INLIER_FLOOR_M` from the mask's median point, on any axis, are not the object's.
INLIER_SIGMAS = 4.0
INLIER_FLOOR_M = 0.03


def inlier_points(
    points: np.ndarray, camera: np.ndarray, sigmas: float = INLIER_SIGMAS
) -> np.ndarray:
    """The points of a mask that lie on one object: those whose range from the camera is
    within ``sigmas`` robust standard deviations (1.4826 x the median absolute deviation) plus
    3 cm of the median range.

    A detector's mask bleeds at its border: a few pixels of the gripper in front of an object,
    or of the table behind it, lift to points centimetres nearer or farther along the view and
    drag the centroid and the extent (measured on validation frames: 8-40 such pixels gave
    30-50 mm centroid errors). Range is the axis along which such pixels differ; along the
    world axes the rule also cut a block's side faces (its top face holds most of its points,
    so the robust spread of its heights collapses) and shrank the perceived size."""
    rng = np.linalg.norm(points - camera, axis=1)
    dev = np.abs(rng - np.median(rng))
    keep = dev <= sigmas * 1.4826 * np.median(dev) + INLIER_FLOOR_M
    return points[keep] if keep.sum() >= 1 else points


def corrected_centroid(
    points: np.ndarray, camera: np.ndarray, bias: float = SURFACE_BIAS
) -> tuple[np.ndarray, np.ndarray]:
    """Centroid and extent of an object from its visible surface points.

    The visible surface's mean lies between the camera and the object's centre (measured:
    12-29 mm, mostly in z). We push the mean away from the camera along the view ray by
    ``bias`` x half the smallest extent of the points (the object's depth along the ray,
    estimated from its thinnest side: primitives are about as deep as their narrowest
    dimension, a plate as its thickness): a first-order correction (module constant doc).
    """
    mean = points.mean(0)
    extent = points.max(0) - points.min(0)
    ray = mean - camera
    ray /= np.linalg.norm(ray) + 1e-12
    return mean + bias * 0.5 * float(extent.min()) * ray, extent
