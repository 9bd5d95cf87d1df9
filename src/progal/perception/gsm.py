"""The Grounded State Module (paper section 3, eq. 2-4; supplement "Entity Memory Update").

Per frame: the detector's instances G_t (:mod:`progal.perception.detector`) are lifted to
world-frame 3-D with the calibration the caller passes (the NOMINAL one,
``env.unwrapped.policy_camera_params()`` or a demo's ``nominal_camera``; the true one only in
the labelled "recalibrated" mode), turned into entity nodes
(:mod:`progal.perception.features`), associated with the memory M_{t-1} (FIFO, N_max = 16,
EMA smoothing: :mod:`progal.perception.memory`), and E_t = Concat(G_t, Retrieve(M_{t-1}, O_t))
(eq. 4) is returned with stable track ids.

Node features of a detection with mask m:

- category one-hot: the detector's label; colour probabilities and mean RGB from the mask's
  pixels (:mod:`progal.perception.attributes`); confidence: the detector's.
- centroid: the visible points' mean (after dropping the points that lie off the object,
  :func:`progal.perception.lifting.inlier_points`: a mask's border pixels of the gripper or the
  table) pushed along the view ray
  (:func:`progal.perception.lifting.corrected_centroid`: a visible-surface mean is 12-29 mm
  too close to the camera).
- extent: the points' axis-aligned extent, plus one pixel footprint (median range / f) on
  the two horizontal axes: pixel centres span one pixel less than the silhouette.
- yaw: the grasp orientation perceived from the points (a block's minimum-area footprint, a
  mug's principal axis; :func:`progal.perception.attributes.perceived_yaw`). Measured on 25-60
  nominal Object-suite frames: block median error 0.6 deg (p90 1.4), mug 7.6 deg (p90 15).

Retrieve: a remembered node not detected now is kept (and returned, its confidence decayed
by ``occluded_decay`` per step unseen) while it may be hidden: its centroid projects outside
the image, or the observed depth there is not farther than the centroid plus
``vanish_margin``. When the camera sees *behind* where the node should be, the entity has
left (it was carried away and re-detected elsewhere, or it was a false positive): the node is
forgotten. The paper's Retrieve is "entities occluded in O_t"; this depth test is how we
decide occluded (a departure in detail: the paper does not say).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from progal.config import ConfigError
from progal.envs.vocabulary import COLOURS
from progal.perception.attributes import (
    colour_probabilities,
    measured_dimension,
    perceived_size,
    perceived_yaw,
)
from progal.perception.detector import Detection, Detector, Frame
from progal.perception.features import ENTITY_CATEGORIES, ENTITY_FEATURE_DIM, SLICES
from progal.perception.lifting import (
    SURFACE_BIAS,
    backproject,
    camera_position,
    corrected_centroid,
    inlier_points,
    lies_flat,
)
from progal.perception.memory import EntityMemory


@dataclass(frozen=True)
class GSMConfig:
    """GSM settings (module docstring). ``n_max`` is the paper's N_max = 16 (supplement)."""

    n_max: int = 16
    assoc_radius: float = 0.04
    ema: float = 0.5
    min_points: int = 4
    surface_bias: float = SURFACE_BIAS
    occluded_decay: float = 0.9
    vanish_margin: float = 0.01
    #: Self-calibration (:mod:`progal.perception.self_calibration`): lift with the camera
    #: fitted to the robot instead of the calibration passed in. OFF by default: every
    #: committed result lifts with the nominal calibration (the canonical run decides).
    self_calibrate: bool = False
    #: The first ``calib_frames`` frames of an episode feed the fit; it runs at the first
    #: (so lifting starts calibrated) and again at the last of them (more arm poses).
    calib_frames: int = 3
    #: Drop a detection whose points lie flat on the surface around it
    #: (:func:`progal.perception.lifting.lies_flat`: a texture or shadow taken for an object).
    #: OFF by default: every committed result keeps every detection (the canonical run decides).
    reject_flat: bool = False

    def __post_init__(self) -> None:
        if not 1 <= self.n_max <= 256:
            raise ConfigError(f"GSMConfig.n_max={self.n_max!r} must be in [1, 256]")
        if not self.assoc_radius > 0:
            raise ConfigError(f"GSMConfig.assoc_radius={self.assoc_radius!r} must be > 0")
        if not 0.0 < self.ema <= 1.0:
            raise ConfigError(f"GSMConfig.ema={self.ema!r} must be in (0, 1]")
        if self.min_points < 1:
            raise ConfigError(f"GSMConfig.min_points={self.min_points!r} must be >= 1")
        if not 0.0 <= self.surface_bias <= 3.0:
            raise ConfigError(f"GSMConfig.surface_bias={self.surface_bias!r} must be in [0, 3]")
        if not 0.0 < self.occluded_decay <= 1.0:
            raise ConfigError(f"GSMConfig.occluded_decay={self.occluded_decay!r} must be in (0, 1]")
        if self.vanish_margin < 0:
            raise ConfigError(f"GSMConfig.vanish_margin={self.vanish_margin!r} must be >= 0")
        if self.calib_frames < 1:
            raise ConfigError(f"GSMConfig.calib_frames={self.calib_frames!r} must be >= 1")


@dataclass
class EntityState:
    """E_t: ``feats`` (N, 19) float32, one stable ``track`` id per row, ``visible`` (detected
    in this frame, else retrieved from memory), ``masks`` (the detection's mask or None)."""

    feats: np.ndarray
    tracks: list[int]
    visible: list[bool]
    masks: list[np.ndarray | None] = field(repr=False)

    def __len__(self) -> int:
        return len(self.tracks)

    def padded(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(feats (n, 19) float32, mask (n,) bool)``: zero rows past the entities."""
        if len(self) > n:
            raise ValueError(f"{len(self)} entities do not fit in {n} slots")
        out = np.zeros((n, ENTITY_FEATURE_DIM), np.float32)
        out[: len(self)] = self.feats
        return out, np.arange(n) < len(self)


def entity_category(feats: np.ndarray) -> str:
    return ENTITY_CATEGORIES[int(np.argmax(feats[SLICES["category"]]))]


def entity_colour(feats: np.ndarray) -> str:
    return COLOURS[int(np.argmax(feats[SLICES["colour"]]))]


def entity_size(feats: np.ndarray) -> str:
    cat = entity_category(feats)
    return perceived_size(cat, measured_dimension(cat, feats[SLICES["extent"]]))


def entity_features(
    det: Detection,
    frame: Frame,
    calib: dict[str, Any],
    bias: float,
    min_points: int,
    reject_flat: bool = False,
) -> np.ndarray | None:
    """The node vector of one detection (module docstring), or None with < min_points depth
    (or, with ``reject_flat``, when its points lie flat on the surface around it)."""
    k = np.asarray(calib["intrinsic_cv"], np.float64)
    ext = np.asarray(calib["extrinsic_cv"], np.float64)
    pts = backproject(frame.depth, k, ext, det.mask)
    if len(pts) < min_points:
        return None
    if reject_flat and lies_flat(frame.depth, k, det.mask):
        return None
    cam = camera_position(ext)
    pts = inlier_points(pts, cam)
    centroid, extent = corrected_centroid(pts, cam, bias)
    depth = frame.depth[det.mask]
    pixel_m = float(np.median(depth[depth > 0])) / 1000.0 / float(k[0, 0])
    extent = extent + np.array([pixel_m, pixel_m, 0.0])
    rgb = frame.rgb[det.mask]
    f = np.zeros(ENTITY_FEATURE_DIM, np.float64)
    f[SLICES["category"].start + ENTITY_CATEGORIES.index(det.category)] = 1.0
    f[SLICES["colour"]] = colour_probabilities(rgb)
    f[SLICES["rgb"]] = rgb.reshape(-1, 3).mean(0) / 255.0
    f[SLICES["centroid"]] = centroid
    f[SLICES["extent"]] = extent
    f[SLICES["yaw"]] = perceived_yaw(det.category, pts)
    f[SLICES["confidence"]] = det.confidence
    return f


class GroundedStateModule:
    """Detector -> lifting -> entity memory -> E_t (module docstring). One per episode stream:
    call :meth:`reset` at each episode start."""

    def __init__(self, detector: Detector, config: GSMConfig | None = None) -> None:
        self.detector = detector
        self.config = config or GSMConfig()
        self.calibrator: Any = None
        self.reset(0)

    def reset(self, seed: int, calibrator: Any = None) -> None:
        """Start an episode; ``calibrator``: a fresh
        :class:`~progal.perception.self_calibration.SelfCalibrator` for it (used only with
        ``config.self_calibrate``)."""
        c = self.config
        self.memory = EntityMemory(n_max=c.n_max, assoc_radius=c.assoc_radius, ema=c.ema)
        self.detector.reset(seed)
        self.step = 0
        self.calibrator = calibrator if c.self_calibrate else None
        self.calibration: Any = None  # the CalibrationEstimate in use (None: the one passed)

    def _self_calibrate(self, frame: Frame, qpos: np.ndarray | None) -> None:
        """Feed the episode's first frames to the calibrator; fit at the first and the last
        of them. A fit that is not accepted keeps the calibration passed in (its record says
        so); a new accepted one moves the remembered centroids with the camera."""
        n = self.config.calib_frames
        if self.calibrator is None or qpos is None or self.step >= n:
            return
        self.calibrator.observe(frame, qpos)
        if self.step not in (0, n - 1):
            return
        old = self.calibration
        est = self.calibrator.fit()
        self.calibration = est
        if old is not None and old.used == "self" and est.used == "self":
            self.memory.transform_centroids(old.extrinsic_cv, est.extrinsic_cv)

    def calibration_record(self) -> dict[str, Any] | None:
        """What the episode's record keeps of the self-calibration (None when off)."""
        return None if self.calibration is None else self.calibration.record()

    def update(
        self, frame: Frame, calib: dict[str, Any], qpos: np.ndarray | None = None
    ) -> EntityState:
        """Process one frame with calibration ``calib`` (intrinsic_cv, extrinsic_cv) -> E_t;
        ``qpos``: the observed joints, which the self-calibration reads (when on)."""
        import time

        c = self.config
        self._self_calibrate(frame, qpos)
        if self.calibration is not None and self.calibration.used == "self":
            calib = self.calibration.calib()
        dets, feats = [], []
        t0 = time.perf_counter()
        detections = self.detector.detect(frame)
        t1 = time.perf_counter()
        for det in detections:
            f = entity_features(det, frame, calib, c.surface_bias, c.min_points, c.reject_flat)
            if f is not None:
                dets.append(det)
                feats.append(f)
        current = self.memory.update(feats, self.step)
        kept = {n.track for n in self.memory.nodes}
        rows = [(n, d) for n, d in zip(current, dets, strict=True) if n.track in kept]
        missing = self.memory.retrieve(current)
        gone = {n.track for n in missing if self._vanished(n.feats, frame, calib)}
        self.memory.forget(gone)
        retrieved = self.memory.retrieve(current)
        out_feats, tracks, visible, masks = [], [], [], []
        for node, det in rows:
            out_feats.append(node.feats)
            tracks.append(node.track)
            visible.append(True)
            masks.append(det.mask)
        for node in retrieved:
            f = node.feats.copy()
            f[SLICES["confidence"]] *= c.occluded_decay ** (self.step - node.last_seen)
            out_feats.append(f)
            tracks.append(node.track)
            visible.append(False)
            masks.append(None)
        self.step += 1
        self.last_timing = {
            "detector_ms": 1e3 * (t1 - t0),
            "gsm_ms": 1e3 * (time.perf_counter() - t1),
        }
        arr = np.zeros((len(out_feats), ENTITY_FEATURE_DIM), np.float32)
        if out_feats:
            arr[:] = np.stack(out_feats)
        return EntityState(arr, tracks, visible, masks)

    def _vanished(self, feats: np.ndarray, frame: Frame, calib: dict[str, Any]) -> bool:
        """Whether the camera sees behind the node's centroid (module docstring)."""
        k = np.asarray(calib["intrinsic_cv"], np.float64)
        ext = np.eye(4)
        ext[:3, :4] = np.asarray(calib["extrinsic_cv"], np.float64)[:3, :4]
        cam = ext[:3, :3] @ feats[SLICES["centroid"]] + ext[:3, 3]
        if cam[2] <= 0:
            return False
        u = int(np.floor(k[0, 0] * cam[0] / cam[2] + k[0, 2]))
        v = int(np.floor(k[1, 1] * cam[1] / cam[2] + k[1, 2]))
        h, w = frame.depth.shape
        if not (1 <= u < w - 1 and 1 <= v < h - 1):
            return False
        patch = frame.depth[v - 1 : v + 2, u - 1 : u + 2].astype(np.float64)
        patch = patch[patch > 0]
        if len(patch) == 0:
            return False
        return float(np.median(patch)) / 1000.0 > cam[2] + self.config.vanish_margin
