"""The factory of the GSM's detectors: a kind name (:data:`~progal.perception.features.
DETECTOR_KINDS`) -> the oracle :class:`~progal.perception.detector.SimDetector` or the
:class:`~progal.perception.learned_detector.LearnedDetector` over the pretrained backbone.

It has its own module because it names both detectors: :mod:`progal.perception.detector` holds
the interface that :mod:`progal.perception.learned_detector` imports, so the factory sits above
the two (and imports the learned one, with torch, only when it is asked for).
"""

from __future__ import annotations

from pathlib import Path

from progal.config import ConfigError
from progal.perception.detector import Detector, DetectorNoise, SimDetector
from progal.perception.features import DETECTOR_KINDS


def make_detector(
    kind: str,
    *,
    labels: dict[int, str] | None = None,
    backbone: str | Path | None = None,
    noise: DetectorNoise | None = None,
    seed: int = 0,
) -> Detector:
    """The detector ``kind`` (:data:`DETECTOR_KINDS`): ``oracle`` needs the scene's id table
    ``labels``; ``learned`` needs the path of the profile's pretrained ``backbone`` and reads
    pixels only. Noise knobs degrade the oracle only."""
    if kind == "oracle":
        if labels is None:
            raise ConfigError("the oracle detector needs the scene's segmentation-id table")
        return SimDetector(labels, noise, seed=seed)
    if kind != "learned":
        raise ConfigError(f"detector={kind!r}: choose one of {DETECTOR_KINDS}")
    if noise is not None and noise.active:
        raise ConfigError("DetectorNoise degrades the oracle detector only (detector: oracle)")
    if backbone is None:
        raise ConfigError(
            "the learned detector needs the profile's pretrained backbone: run "
            "`progal pretrain-backbone --profile ...` and pass its path"
        )
    from progal.perception.backbone import load_backbone
    from progal.perception.learned_detector import LearnedDetector

    return LearnedDetector(load_backbone(backbone))
