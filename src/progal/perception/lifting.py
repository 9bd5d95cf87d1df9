"""Back-projection of depth pixels to world-frame 3-D with the NOMINAL calibration.

The GSM lifts with the nominal intrinsics/extrinsics, never the perturbed
ones, so a camera shift moves g_t (Prop. 2). Conventions (ManiSkill 3): depth is
int16 millimetres along the camera's optical axis; ``intrinsic_cv`` is the OpenCV K;
``extrinsic_cv`` maps world to camera (OpenCV axes, 3x4 or 4x4). Pixel (u, v) has its centre at
(u + 0.5, v + 0.5): without the offset a 25 mm sphere measured about 4 mm off.
"""

from __future__ import annotations

import numpy as np


def camera_points(depth: np.ndarray, k: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """Camera-frame points (M, 3) in metres of the pixels ``sel`` of ``depth`` (mm, float)."""
    v, u = np.nonzero(sel)
    z = depth[v, u] / 1000.0
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    return np.stack([(u + 0.5 - cx) / fx * z, (v + 0.5 - cy) / fy * z, z], axis=1)


def backproject(
    depth_mm: np.ndarray, intrinsic: np.ndarray, extrinsic: np.ndarray, mask: np.ndarray | None
) -> np.ndarray:
    """World-frame points (M, 3) in metres of the pixels in ``mask`` with depth > 0."""
    depth = np.asarray(depth_mm).reshape(depth_mm.shape[0], depth_mm.shape[1]).astype(np.float64)
    sel = depth > 0 if mask is None else (np.asarray(mask, bool) & (depth > 0))
    cam = camera_points(depth, intrinsic, sel)
    ext = np.eye(4)
    ext[:3, :4] = np.asarray(extrinsic, np.float64)[:3, :4]
    cam2world = np.linalg.inv(ext)
    return cam @ cam2world[:3, :3].T + cam2world[:3, 3]


#: A mask whose points rise less than this above the surface around it lies flat on it (a
#: texture or a shadow, not an object: the thinnest entity, a plate, is 10 mm thick).
FLAT_MAX_M = 0.005
#: The ring of surrounding pixels the local surface is fitted to: from ``FLAT_RING_PX[0]`` to
#: ``FLAT_RING_PX[1]`` pixels outside the mask.
FLAT_RING_PX = (2, 7)


def lies_flat(
    depth_mm: np.ndarray, intrinsic: np.ndarray, mask: np.ndarray, flat_max: float = FLAT_MAX_M
) -> bool:
    """Whether a mask's points lie on the surface around it, within ``flat_max`` metres (its
    90th-percentile height above the plane fitted to a ring of pixels around it).

    The check needs no extrinsics: both the mask and its ring are back-projected in the
    camera frame, so it holds under a moved camera too. A pattern on the table that the
    detector takes for an object lies in the table's plane; every real entity rises above it.
    The plane is a least-squares fit (SVD) of the ring's points, refitted once on those within
    3 robust standard deviations (the ring may touch another object or the gripper). Too few
    ring or mask points with depth: not flat (nothing is rejected on too little evidence)."""
    from scipy import ndimage

    depth = np.asarray(depth_mm).reshape(depth_mm.shape[0], depth_mm.shape[1]).astype(np.float64)
    k = np.asarray(intrinsic, np.float64)
    mask = np.asarray(mask, bool)
    inner = ndimage.binary_dilation(mask, iterations=FLAT_RING_PX[0])
    outer = ndimage.binary_dilation(mask, iterations=FLAT_RING_PX[1])
    ring = camera_points(depth, k, outer & ~inner & (depth > 0))
    pts = camera_points(depth, k, mask & (depth > 0))
    if len(ring) < 20 or len(pts) < 4:
        return False

    def plane(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = p.mean(0)
        return c, np.linalg.svd(p - c, full_matrices=False)[2][-1]

    centre, normal = plane(ring)
    res = (ring - centre) @ normal
    keep = np.abs(res) <= 3 * (1.4826 * np.median(np.abs(res - np.median(res))) + 1e-4)
    if keep.sum() >= 20:  # refit once on the ring's inliers
        centre, normal = plane(ring[keep])
    height = np.abs((pts - centre) @ normal)
    return float(np.quantile(height, 0.9)) < flat_max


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
