"""Sensor noise: ImageNet-C corruptions on every camera's RGB, and depth noise.

Severity parameters per level are ImageNet-C's (Hendrycks & Dietterich, 2019, its
``make_imagenet_c.py``), pixel lengths given at 224 px and scaled to the image width
(:func:`progal.envs.perturbations.image.scaled`). LIBERO-Plus draws from 10 severities; we
keep ImageNet-C's five, one per level. A fresh corruption is drawn for every frame (a noisy
sensor), from the episode's generator, so a seed replays the same frames.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from progal.envs.perturbations import image
from progal.envs.perturbations.registry import Perturbation, register


def camera_streams(obs: Any, key: str) -> list[tuple[dict, str]]:
    """The ``(camera dict, key)`` pairs of ``obs["sensor_data"]`` that hold ``key``."""
    if not isinstance(obs, dict) or "sensor_data" not in obs:
        return []
    return [(cam, key) for cam in obs["sensor_data"].values() if key in cam]


class RGBCorruption(Perturbation):
    """Base for corruptions of the RGB stream; subclasses define :meth:`corrupt`."""

    dimension = "sensor"

    def corrupt(self, x: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
        raise NotImplementedError

    def on_obs(self, env: Any, obs: Any, rng: np.random.Generator) -> Any:
        for cam, key in camera_streams(obs, "rgb"):
            cam[key] = image.to_uint8(self.corrupt(image.to_float(cam[key]), rng))
        return obs


@register
class GaussianNoise(RGBCorruption):
    sub = "gaussian"
    description = "additive Gaussian pixel noise on RGB (ImageNet-C gaussian_noise)"
    schedule = tuple({"sigma": s} for s in (0.08, 0.12, 0.18, 0.26, 0.38))
    magnitude_format = "sigma {sigma:g} (intensity in [0, 1])"

    def corrupt(self, x: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
        return image.gaussian_noise(x, self.params["sigma"], rng)


@register
class MotionBlur(RGBCorruption):
    sub = "motion_blur"
    description = "line blur at a random angle in [-45, 45] deg (ImageNet-C motion_blur)"
    schedule = tuple(
        {"radius_px": r, "sigma_px": s} for r, s in ((10, 3), (15, 5), (15, 8), (15, 12), (20, 15))
    )
    magnitude_format = "kernel radius {radius_px} px, sigma {sigma_px} px (at 224 px)"

    def corrupt(self, x: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
        w = x.shape[-1]
        radius = image.scaled(self.params["radius_px"], w)
        sigma = image.scaled(self.params["sigma_px"], w)
        return image.motion_blur(x, radius, sigma, rng)


@register
class ZoomBlur(RGBCorruption):
    sub = "zoom_blur"
    description = "mean of centre zooms up to a factor (ImageNet-C zoom_blur)"
    schedule = tuple(
        {"max_zoom": top, "step": step}
        for top, step in ((1.10, 0.01), (1.15, 0.01), (1.20, 0.02), (1.24, 0.02), (1.30, 0.03))
    )
    magnitude_format = "zooms 1.0-{max_zoom:.2f} in steps of {step:g}"

    def corrupt(self, x: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
        zooms = np.arange(1.0, self.params["max_zoom"] + 1e-9, self.params["step"])
        return image.zoom_blur(x, zooms)


@register
class Fog(RGBCorruption):
    sub = "fog"
    description = "plasma-fractal haze (ImageNet-C fog)"
    schedule = tuple(
        {"strength": c, "wibbledecay": d}
        for c, d in ((1.5, 2.0), (2.0, 2.0), (2.5, 1.7), (2.5, 1.5), (3.0, 1.4))
    )
    magnitude_format = "haze strength {strength:g}, fractal decay {wibbledecay:g}"

    def corrupt(self, x: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
        return image.fog(x, self.params["strength"], self.params["wibbledecay"], rng)


@register
class GlassBlur(RGBCorruption):
    sub = "glass_blur"
    description = "blur, local pixel shuffle, blur (ImageNet-C glass_blur)"
    schedule = tuple(
        {"sigma_px": s, "delta_px": d, "iterations": i}
        for s, d, i in ((0.7, 1, 2), (0.9, 2, 1), (1.0, 2, 3), (1.1, 3, 2), (1.5, 4, 2))
    )
    magnitude_format = (
        "blur sigma {sigma_px:g} px, shuffle +-{delta_px} px x {iterations} (at 224 px)"
    )

    def corrupt(self, x: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
        w = x.shape[-1]
        sigma = max(0.3, image.scaled(self.params["sigma_px"], w))
        delta = max(1, math.ceil(image.scaled(self.params["delta_px"], w)))
        return image.glass_blur(x, sigma, delta, self.params["iterations"], rng)


@register
class DepthNoise(Perturbation):
    dimension = "sensor"
    sub = "depth"
    description = "depth-squared axial noise and dropped pixels on the depth stream"
    schedule = tuple(
        {"sigma_mm_at_1m": s, "dropout": p}
        for s, p in ((2.0, 0.005), (4.0, 0.01), (8.0, 0.02), (12.0, 0.04), (20.0, 0.08))
    )
    magnitude_format = "sigma {sigma_mm_at_1m:g} mm at 1 m (x z^2), {dropout:.1%} pixels dropped"

    def on_obs(self, env: Any, obs: Any, rng: np.random.Generator) -> Any:
        for cam, key in camera_streams(obs, "depth"):
            cam[key] = image.depth_noise(
                cam[key], self.params["sigma_mm_at_1m"], self.params["dropout"], rng
            )
        return obs
