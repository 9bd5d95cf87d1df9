"""The learned detector: instances from RGB-D pixels only, through the pretrained backbone.

The default detector of every GSM-reading variant (the stand-in for YOLO-World + Metric3D,
paper section 3). It reads the frame's RGB and depth, never its segmentation or the scene's
id table (the oracle :class:`progal.perception.detector.SimDetector` does; it stays as a
labelled control). Per frame:

1. the :class:`progal.perception.backbone.DenseBackbone` gives per-pixel class probabilities
   and an object-centre heatmap;
2. the pixels labelled as any object category form connected components (8-neighbourhood),
   and so do the plate pixels: objectness is decided first, the category later, so an object
   whose pixels disagree on their category is still one instance;
3. a component holding two or more centre peaks (local maxima over ``peak_window`` px above
   ``peak_threshold``) is split between them, each pixel to its nearest peak: touching objects
   are the errors a component-only detector makes;
4. a component with no centre peak and fewer than ``fragment_pixels`` pixels is dropped (a
   border fragment); masks under ``min_pixels`` are dropped too;
5. an object's category is the object class with the largest summed probability over its
   mask; confidence = that class's mean probability over the mask.

Colour and size are not the detector's: the GSM perceives them from the mask's pixels and
lifted points for every detector alike (:mod:`progal.perception.attributes`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy import ndimage

from progal.config import ConfigError
from progal.perception.backbone import CLASSES, ROBOT, DenseBackbone, backbone_input
from progal.perception.detector import Detection, Frame, mask_box


@dataclass(frozen=True)
class LearnedDetectorConfig:
    """Post-processing of the backbone's maps (module docstring, steps 3-4)."""

    peak_threshold: float = 0.3
    peak_window: int = 5
    min_pixels: int = 8
    fragment_pixels: int = 40

    def __post_init__(self) -> None:
        if not 0.0 < self.peak_threshold < 1.0:
            raise ConfigError(f"peak_threshold={self.peak_threshold!r} must be in (0, 1)")
        if self.peak_window < 3 or self.peak_window % 2 == 0:
            raise ConfigError(f"peak_window={self.peak_window!r}: an odd number >= 3")
        if self.min_pixels < 1 or self.fragment_pixels < self.min_pixels:
            raise ConfigError("need 1 <= min_pixels <= fragment_pixels")


class LearnedDetector:
    """:class:`progal.perception.detector.Detector` over a pretrained backbone (module doc).
    Deterministic: ``reset`` has nothing to re-seed."""

    def __init__(self, backbone: DenseBackbone, config: LearnedDetectorConfig | None = None):
        self.backbone = backbone.eval()
        self.config = config or LearnedDetectorConfig()

    def reset(self, seed: int) -> None:
        return None

    def maps(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """Per-pixel class probabilities (C, H, W) and the centre heatmap (H, W)."""
        prob, centre = self.maps_batch(frame.rgb[None], frame.depth[None])
        return prob[0], centre[0]

    def maps_batch(
        self, rgb: np.ndarray, depth: np.ndarray, batch: int = 64, grid: int | None = None
    ) -> tuple[np.ndarray, ...]:
        """:meth:`maps` of N frames at once, (N, C, H, W) and (N, H, W): one batched forward
        pass, the same numbers frame by frame (GroupNorm: no statistic crosses frames); with
        ``grid``, also the frames' patch tokens (N, grid^2, token_dim) float16 from the same
        pass (:meth:`progal.perception.backbone.DenseBackbone.tokens`)."""
        probs, centres, tokens = [], [], []
        for i in range(0, len(rgb), batch):
            rgb_t = torch.as_tensor(np.ascontiguousarray(rgb[i : i + batch]))
            x = backbone_input(rgb_t, torch.as_tensor(np.ascontiguousarray(depth[i : i + batch])))
            with torch.inference_mode():
                if grid is None:
                    out = self.backbone(x)
                else:
                    out, tok = self.backbone.heads_and_tokens(x, grid)
                    tokens.append(tok.half())
            probs.append(out["class"].softmax(1).numpy())
            centres.append(torch.sigmoid(out["centre"][:, 0]).numpy())
        maps = (np.concatenate(probs), np.concatenate(centres))
        return maps if grid is None else (*maps, torch.cat(tokens))

    def detect(self, frame: Frame) -> list[Detection]:
        return self.from_maps(*self.maps(frame))

    @property
    def finds_robot(self) -> bool:
        """Whether the backbone has the ``robot`` pixel class (``BackboneConfig.robot_class``)."""
        return ROBOT in self.backbone.classes

    def robot_mask(self, frame: Frame) -> np.ndarray:
        """(H, W) bool: the pixels whose most probable class is the robot."""
        if not self.finds_robot:
            raise ValueError("this backbone has no robot class (BackboneConfig.robot_class)")
        prob, _ = self.maps(frame)
        return prob.argmax(0) == self.backbone.classes.index(ROBOT)

    def from_maps(self, prob: np.ndarray, centre: np.ndarray) -> list[Detection]:
        """Instances from one frame's maps (module docstring, steps 2-5)."""
        c = self.config
        label = prob.argmax(0)
        peaks = (centre == ndimage.maximum_filter(centre, size=c.peak_window)) & (
            centre > c.peak_threshold
        )
        plate = CLASSES.index("plate")
        objects = [k for k in range(1, len(CLASSES)) if k != plate]
        out: list[Detection] = []
        for region, candidates in ((np.isin(label, objects), objects), (label == plate, [plate])):
            comps, n = ndimage.label(region, structure=np.ones((3, 3), bool))
            for j in range(1, n + 1):
                comp = comps == j
                for mask in self._split(comp, np.argwhere(peaks & comp)):
                    if mask.sum() < c.min_pixels:
                        continue
                    mass = [prob[k][mask].sum() for k in candidates]
                    k = candidates[int(np.argmax(mass))]
                    conf = float(prob[k][mask].mean())
                    out.append(Detection(mask, mask_box(mask), CLASSES[k], conf))
        return out

    def _split(self, comp: np.ndarray, peaks: np.ndarray) -> list[np.ndarray]:
        if len(peaks) == 0:
            return [comp] if comp.sum() >= self.config.fragment_pixels else []
        if len(peaks) == 1:
            return [comp]
        pix = np.argwhere(comp)
        nearest = ((pix[:, None, :] - peaks[None]) ** 2).sum(-1).argmin(1)
        masks = []
        for i in range(len(peaks)):
            m = np.zeros_like(comp)
            sel = pix[nearest == i]
            m[sel[:, 0], sel[:, 1]] = True
            masks.append(m)
        return masks


class StoredFramesDetector:
    """A :class:`LearnedDetector` over a stored frame sequence (a demo): the backbone runs once,
    batched, over every frame; ``detect`` then answers the frames in order. The detections
    equal the per-frame detector's."""

    def __init__(
        self, detector: LearnedDetector, rgb: np.ndarray, depth: np.ndarray, grid: int | None = None
    ) -> None:
        self.detector = detector
        out = detector.maps_batch(rgb, depth, grid=grid)
        self.prob, self.centre = out[:2]
        #: with ``grid``: the frames' patch tokens from the same pass, else None
        self.tokens = out[2] if grid is not None else None
        self.next = 0

    def reset(self, seed: int) -> None:
        self.detector.reset(seed)
        self.next = 0

    def detect(self, frame: Frame) -> list[Detection]:
        if self.next >= len(self.prob):
            raise IndexError("more frames asked of a stored sequence than it holds")
        i, self.next = self.next, self.next + 1
        return self.detector.from_maps(self.prob[i], self.centre[i])


class LearnedRobotPixels:
    """The robot's pixels as the learned detector sees them (its ``robot`` class), for the
    self-calibration (:class:`progal.perception.self_calibration.RobotPixels`): a mask with no
    link labels, so each point is matched against every link of its frame."""

    def __init__(self, detector: LearnedDetector) -> None:
        if not detector.finds_robot:
            raise ValueError("this backbone has no robot class (BackboneConfig.robot_class)")
        self.detector = detector

    def __call__(self, frame: Frame) -> tuple[np.ndarray, None]:
        return self.detector.robot_mask(frame), None
