"""Perceived attributes of an entity: colour from its pixels, size from its lifted extent.

The GSM never reads colour or size from the simulator; they are the
"semantic descriptors" of the paper's entity node (section 3), perceived here:

- Colour: the saturation-weighted circular mean hue of the mask's pixels (HSV), turned into
  soft probabilities over red/green/blue/yellow by a Gaussian kernel (width
  :data:`HUE_SIGMA`) around each colour word's prototype hue. The prototypes are the hues of
  the colour words' RGB definitions (``progal.envs.objects.RGBA``: what the words mean, not
  any object's state). Hue does not change when the light's intensity does (the Light
  perturbation), unlike mean RGB.
- Size: one measured dimension per category against the midpoint of that dimension for the
  small and the large geometry (``progal.envs.objects.geometry``). Blocks, mugs and bottles:
  the height (the vertical extent of the lifted points; the camera sees top and base edge).
  Fruit: the width (the larger horizontal extent; the GSM's extent already adds one pixel
  footprint horizontally, see :mod:`progal.perception.gsm`); their lower half is hidden, so
  the vertical extent under-reads. Plates come in one size.
"""

from __future__ import annotations

import colorsys

import numpy as np

from progal.envs.objects import RGBA, geometry
from progal.envs.vocabulary import COLOURS, SIZES, ObjectSpec

HUE_SIGMA = 0.05  # in hue units (1 = 360 degrees)
SIZE_AXIS: dict[str, str] = {
    "block": "height",
    "mug": "height",
    "bottle": "height",
    "fruit": "width",
    "plate": "width",
}
PROTOTYPE_HUES: np.ndarray = np.array([colorsys.rgb_to_hsv(*RGBA[c][:3])[0] for c in COLOURS])


def mean_hue(rgb_pixels: np.ndarray) -> float:
    """Saturation x value weighted circular mean hue (in [0, 1)) of (M, 3) uint8 pixels."""
    px = np.asarray(rgb_pixels, np.float64) / 255.0
    mx, mn = px.max(1), px.min(1)
    chroma = mx - mn
    safe = np.where(chroma > 0, chroma, 1.0)
    r, g, b = px[:, 0], px[:, 1], px[:, 2]
    h = np.where(
        mx == r, (g - b) / safe % 6, np.where(mx == g, (b - r) / safe + 2, (r - g) / safe + 4)
    )
    angle = h / 6.0 * 2 * np.pi
    weight = chroma  # = saturation x value
    if weight.sum() <= 0:
        return 0.0
    return float(
        np.arctan2((weight * np.sin(angle)).sum(), (weight * np.cos(angle)).sum())
        / (2 * np.pi)
        % 1.0
    )


def colour_probabilities(rgb_pixels: np.ndarray) -> np.ndarray:
    """Soft probabilities over :data:`COLOURS` (module docstring), shape (4,)."""
    h = mean_hue(rgb_pixels)
    d = np.abs(h - PROTOTYPE_HUES)
    d = np.minimum(d, 1.0 - d)
    logits = -0.5 * (d / HUE_SIGMA) ** 2
    p = np.exp(logits - logits.max())
    return p / p.sum()


def _nominal(category: str, size: str) -> float:
    geo = geometry(ObjectSpec(category, COLOURS[0], size))
    if SIZE_AXIS[category] == "height":
        return geo.height
    return 2 * geo.footprint if category == "fruit" else 2 * geo.dims[0]


def size_threshold(category: str) -> float:
    """The midpoint of the small and the large nominal dimension (m)."""
    return 0.5 * (_nominal(category, "small") + _nominal(category, "large"))


def measured_dimension(category: str, extent: np.ndarray) -> float:
    """The dimension :data:`SIZE_AXIS` names, from an entity's extent feature (m)."""
    if SIZE_AXIS[category] == "height":
        return float(extent[2])
    return float(max(extent[0], extent[1]))


def perceived_size(category: str, dimension: float) -> str:
    """``small`` or ``large`` (plates: always ``large``, their only size)."""
    if category == "plate":
        return "large"
    return SIZES[int(dimension > size_threshold(category))]


# Perceived grasp-relevant orientation, encoded as (cos 4t, sin 4t, cos 2t, sin 2t):
# a block's faces repeat every 90 deg (frequency 4), a mug's handle axis every 180 deg
# (frequency 2); round objects and plates have none (zeros).
YAW_DIM = 4
_ANGLES = np.deg2rad(np.arange(0.0, 90.0, 1.0))


def _min_area_angle(xy: np.ndarray) -> float:
    """The rotation in [0, pi/2) whose axis-aligned box around ``xy`` has the least area
    (a minimum-area rectangle by search): a block's face orientation from its visible points."""
    c, s = np.cos(_ANGLES), np.sin(_ANGLES)
    u = xy[:, :1] * c + xy[:, 1:] * s  # (P, A) coordinates along each candidate axis
    v = -xy[:, :1] * s + xy[:, 1:] * c
    area = np.ptp(u, axis=0) * np.ptp(v, axis=0)
    return float(_ANGLES[int(np.argmin(area))])


def _principal_angle(xy: np.ndarray) -> float:
    """The angle of the points' principal axis (mod pi): a mug's handle elongates it."""
    xy = xy - xy.mean(0)
    w, vec = np.linalg.eigh(xy.T @ xy)
    major = vec[:, int(np.argmax(w))]
    return float(np.arctan2(major[1], major[0]))


def perceived_yaw(category: str, points: np.ndarray) -> np.ndarray:
    """The orientation code (module constants) from an entity's lifted 3-D points.

    Only the upper half of the points is used (the top face and rim, which the oblique camera
    sees whole), so that the visible side walls do not skew the footprint. The expert grasps
    blocks across a face pair and mugs across the body, perpendicular to the handle
    (:func:`progal.envs.objects.grasp_yaw`): that angle is what pi_fast needs, and the GSM
    perceives it rather than reading the simulator's pose.
    """
    code = np.zeros(YAW_DIM)
    if category not in ("block", "mug") or len(points) < 8:
        return code
    z = points[:, 2]
    top = points[z >= np.median(z)][:, :2]
    if len(top) < 6:
        top = points[:, :2]
    if category == "block":
        t = _min_area_angle(top - top.mean(0))
        code[0:2] = np.cos(4 * t), np.sin(4 * t)
    else:
        t = _principal_angle(points[:, :2])
        code[2:4] = np.cos(2 * t), np.sin(2 * t)
    return code
