"""The Detector interface, the oracle :class:`SimDetector` and its noise model.

The paper's GSM runs YOLO-World "as released" on each frame and lifts the boxes with
Metric3D depth (section 3, "Grounded State Module"). Two detectors stand behind one interface:

- ``learned`` (the default of every GSM-reading variant):
  :class:`progal.perception.learned_detector.LearnedDetector`, instances from RGB-D pixels only
  through the backbone pretrained once per profile (:mod:`progal.perception.backbone`).
- ``oracle``: :class:`SimDetector` reads the simulator's instance segmentation: every actor has
  its own id, and the env says which ids are scene objects or plates and what category each is
  (``env.unwrapped.entities()``, or the ``entities`` list of a demo's json). It is a labelled
  control ("oracle perception" rows), never the main rows: with it, the detections ignore every
  Light, Background and Sensor perturbation.

Colour and size are never the detector's: the GSM perceives them from pixels and depth
(:mod:`progal.perception.attributes`) whichever detector runs. Table, ground and robot links
are background for both.

:class:`DetectorNoise` degrades the oracle, seeded: misses, false positives (random blobs, or
a true mask with a wrong label), mask erosion, label flips and confidence noise. The default
is no noise; the knobs exist for the detector-noise ablation and the tests.

Both detectors are made by :func:`progal.perception.detector_factory.make_detector`, which sits
above this module and :mod:`progal.perception.learned_detector` (which imports this interface),
so that neither of the two imports the other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from progal.config import ConfigError
from progal.perception.features import ENTITY_CATEGORIES

FP_KINDS = ("blob", "relabel")
# A true detection's confidence before noise; below 1 so that noise can move it both ways.
BASE_CONFIDENCE = 0.95


@dataclass(frozen=True)
class Frame:
    """One camera observation: RGB (H, W, 3) uint8, depth (H, W) int16 mm, per-actor ids (H, W)."""

    rgb: np.ndarray
    depth: np.ndarray
    segmentation: np.ndarray

    @classmethod
    def from_obs(cls, obs: dict[str, Any], camera: str = "base_camera") -> Frame:
        """From a ManiSkill observation dict (batched torch tensors, batch size 1)."""
        cam = obs["sensor_data"][camera]
        arr = {
            k: np.asarray(cam[k][0].cpu().numpy() if hasattr(cam[k], "cpu") else cam[k][0])
            for k in ("rgb", "depth", "segmentation")
        }
        return cls(arr["rgb"], arr["depth"][..., 0], arr["segmentation"][..., 0])

    @classmethod
    def from_demo(cls, traj: Any, t: int, camera: str = "base_camera") -> Frame:
        """Frame ``t`` of a demo trajectory group (``obs/sensor_data/<camera>``, demos.py)."""
        cam = traj["obs"]["sensor_data"][camera]
        return cls(cam["rgb"][t], cam["depth"][t][..., 0], cam["segmentation"][t][..., 0])


@dataclass(frozen=True)
class Detection:
    """One detected instance: boolean mask, box (u0, v0, u1, v1) exclusive, label, confidence."""

    mask: np.ndarray
    box: tuple[int, int, int, int]
    category: str
    confidence: float


@runtime_checkable
class Detector(Protocol):
    """Frame -> detections; ``reset`` at each episode start (re-seeds any noise)."""

    def detect(self, frame: Frame) -> list[Detection]: ...

    def reset(self, seed: int) -> None: ...


@dataclass(frozen=True)
class DetectorNoise:
    """Detector noise knobs (all off by default; module docstring).

    - ``miss_prob``: each true instance is dropped with this probability.
    - ``false_positive_rate``: the expected number of false positives a frame (Poisson).
      ``fp_kind="blob"``: a disc of radius 2-5 px at a random pixel with valid depth, random
      label; ``"relabel"``: a copy of a true instance's mask with another label.
    - ``erosion_px``: masks are eroded by this many pixels (4-neighbourhood); an instance
      eroded to nothing is missed.
    - ``label_flip_prob``: a true instance gets a uniformly drawn other category.
    - ``confidence_std``: Gaussian noise on the confidence (clipped to [0.05, 1]).
    """

    miss_prob: float = 0.0
    false_positive_rate: float = 0.0
    fp_kind: str = "blob"
    erosion_px: int = 0
    label_flip_prob: float = 0.0
    confidence_std: float = 0.0

    def __post_init__(self) -> None:
        for key in ("miss_prob", "label_flip_prob"):
            v = getattr(self, key)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"DetectorNoise.{key}={v!r} must be in [0, 1]")
        if not 0.0 <= self.false_positive_rate <= 20.0:
            raise ConfigError(
                f"DetectorNoise.false_positive_rate={self.false_positive_rate!r} must be in [0, 20]"
            )
        if self.fp_kind not in FP_KINDS:
            raise ConfigError(f"DetectorNoise.fp_kind={self.fp_kind!r}: choose one of {FP_KINDS}")
        if not isinstance(self.erosion_px, int) or not 0 <= self.erosion_px <= 10:
            raise ConfigError(f"DetectorNoise.erosion_px={self.erosion_px!r}: an int in [0, 10]")
        if not 0.0 <= self.confidence_std <= 1.0:
            raise ConfigError(
                f"DetectorNoise.confidence_std={self.confidence_std!r} must be in [0, 1]"
            )

    @property
    def active(self) -> bool:
        return self != DetectorNoise(fp_kind=self.fp_kind)


def erode(mask: np.ndarray, pixels: int) -> np.ndarray:
    """Binary erosion by ``pixels`` steps of the 4-neighbourhood (pixels outside = False)."""
    m = np.asarray(mask, bool)
    for _ in range(pixels):
        p = np.pad(m, 1, constant_values=False)
        m = p[1:-1, 1:-1] & p[:-2, 1:-1] & p[2:, 1:-1] & p[1:-1, :-2] & p[1:-1, 2:]
    return m


def mask_box(mask: np.ndarray) -> tuple[int, int, int, int]:
    v, u = np.nonzero(mask)
    return int(u.min()), int(v.min()), int(u.max()) + 1, int(v.max()) + 1


class SimDetector:
    """The oracle detector: instance masks from the simulator's segmentation (module doc).

    ``labels`` maps a segmentation id to its category (objects and plates only); build it with
    :func:`labels_from_env` or :func:`labels_from_demo`. Detections come out in increasing
    segmentation-id order (then false positives), so the output is deterministic.
    """

    def __init__(
        self, labels: dict[int, str], noise: DetectorNoise | None = None, seed: int = 0
    ) -> None:
        bad = {k: v for k, v in labels.items() if v not in ENTITY_CATEGORIES}
        if bad:
            raise ConfigError(f"SimDetector labels {bad!r}: categories must be {ENTITY_CATEGORIES}")
        self.labels = dict(sorted(labels.items()))
        self.noise = noise or DetectorNoise()
        self.reset(seed)

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 31]))

    def detect(self, frame: Frame) -> list[Detection]:
        n, rng = self.noise, self.rng
        out: list[Detection] = []
        for seg_id, category in self.labels.items():
            mask = frame.segmentation == seg_id
            if n.erosion_px:
                mask = erode(mask, n.erosion_px)
            if not mask.any() or (n.miss_prob and rng.random() < n.miss_prob):
                continue
            if n.label_flip_prob and rng.random() < n.label_flip_prob:
                category = _other_category(category, rng)
            out.append(Detection(mask, mask_box(mask), category, self._confidence()))
        if n.false_positive_rate:
            for _ in range(int(rng.poisson(n.false_positive_rate))):
                fp = self._false_positive(frame, out)
                if fp is not None:
                    out.append(fp)
        return out

    def _confidence(self) -> float:
        c = BASE_CONFIDENCE
        if self.noise.confidence_std:
            c += float(self.rng.normal(0.0, self.noise.confidence_std))
        return float(np.clip(c, 0.05, 1.0))

    def _false_positive(self, frame: Frame, true: list[Detection]) -> Detection | None:
        rng = self.rng
        if self.noise.fp_kind == "relabel":
            if not true:
                return None
            src = true[int(rng.integers(len(true)))]
            return Detection(
                src.mask.copy(),
                src.box,
                _other_category(src.category, rng),
                float(rng.uniform(0.3, 0.8)),
            )
        h, w = frame.depth.shape
        valid = np.argwhere(frame.depth > 0)
        if len(valid) == 0:
            return None
        cv, cu = valid[int(rng.integers(len(valid)))]
        radius = float(rng.uniform(2.0, 5.0))
        vv, uu = np.mgrid[0:h, 0:w]
        mask = ((vv - cv) ** 2 + (uu - cu) ** 2 <= radius**2) & (frame.depth > 0)
        category = ENTITY_CATEGORIES[int(rng.integers(len(ENTITY_CATEGORIES)))]
        return Detection(mask, mask_box(mask), category, float(rng.uniform(0.3, 0.8)))


def _other_category(category: str, rng: np.random.Generator) -> str:
    others = [c for c in ENTITY_CATEGORIES if c != category]
    return others[int(rng.integers(len(others)))]


def labels_from_env(env: Any) -> dict[int, str]:
    """Segmentation id -> category of the current episode's objects and plates."""
    return {e.segmentation_id: e.spec.category for e in env.unwrapped.entities()}


def labels_from_demo(meta: dict[str, Any]) -> dict[int, str]:
    """The same table from a demo episode's json (``entities``, progal.envs.demos)."""
    return {int(e["segmentation_id"]): e["category"] for e in meta["entities"]}
