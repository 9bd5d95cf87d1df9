"""Image and depth corruptions on observation arrays (the Sensor-noise dimension).

ImageNet-C style (Hendrycks & Dietterich, 2019; the corruptions LIBERO-Plus applies to its
camera streams): Gaussian noise, motion blur, zoom blur, fog and glass blur,
with ImageNet-C's own five severity parameters, plus a depth-noise model for the depth stream
that LIBERO-Plus lacks. Everything is torch on the batched observation tensors ManiSkill
returns (``rgb`` uint8 ``(B, H, W, 3)``, ``depth`` int16 millimetres ``(B, H, W, 1)``); all
randomness comes from a numpy ``Generator`` so that one episode seed replays one frame.

Departures from ImageNet-C, and why:
- ImageNet-C's pixel-sized parameters (blur radii, glass-blur displacement) are for 224 px
  images; ours are 64-256 px, so they are scaled by ``width / 224`` (:func:`scaled`).
- Glass blur: ImageNet-C swaps pixels one at a time in a Python loop (sequential swaps,
  O(H W) interpreter steps a frame); we displace every pixel by an independent random offset
  in ``[-delta, delta]`` in one gather (a local shuffle of the same extent), which costs one
  tensor op and keeps the blur's statistics.
- Motion blur: ImageNet-C calls ImageMagick's motion blur (a one-sided Gaussian-weighted line
  kernel); we build that kernel ourselves (no new package).
- Fog: the plasma fractal is generated at the next power of two above the image size instead
  of ImageNet-C's fixed 256, so its spatial frequency per image is the same at every resolution.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

IMAGENET_C_WIDTH = 224


def scaled(pixels: float, width: int) -> float:
    """An ImageNet-C pixel length (defined at 224 px) at an image ``width`` pixels wide."""
    return pixels * width / IMAGENET_C_WIDTH


def to_float(rgb: torch.Tensor) -> torch.Tensor:
    """uint8 ``(B, H, W, 3)`` -> float ``(B, 3, H, W)`` in [0, 1]."""
    return rgb.permute(0, 3, 1, 2).float() / 255.0


def to_uint8(x: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`to_float`, clipping to [0, 1] and rounding."""
    return (x.clamp(0.0, 1.0) * 255.0).round().to(torch.uint8).permute(0, 2, 3, 1).contiguous()


def _randn(rng: np.random.Generator, shape: tuple[int, ...], like: torch.Tensor) -> torch.Tensor:
    return torch.from_numpy(rng.standard_normal(shape).astype(np.float32)).to(like.device)


def _filter2d(x: torch.Tensor, kernel: torch.Tensor) -> torch.Tensor:
    """Depthwise 2-D correlation of ``(B, C, H, W)`` with one ``(k, k)`` kernel, reflect-padded."""
    k = kernel.shape[-1]
    c = x.shape[1]
    weight = kernel.to(x).expand(c, 1, k, k)
    pad = k // 2
    mode = "reflect" if pad < min(x.shape[-2:]) else "replicate"
    return F.conv2d(F.pad(x, (pad, pad, pad, pad), mode=mode), weight, groups=c)


def gaussian_kernel(sigma: float) -> torch.Tensor:
    """A normalised 2-D Gaussian kernel of radius ``ceil(3 sigma)``."""
    radius = max(1, math.ceil(3.0 * sigma))
    t = torch.arange(-radius, radius + 1, dtype=torch.float32)
    g = torch.exp(-(t**2) / (2.0 * sigma**2))
    k = torch.outer(g, g)
    return k / k.sum()


def gaussian_noise(x: torch.Tensor, sigma: float, rng: np.random.Generator) -> torch.Tensor:
    """Additive pixel noise N(0, sigma^2) on [0, 1] intensities (ImageNet-C ``gaussian_noise``)."""
    return x + sigma * _randn(rng, tuple(x.shape), x)


def motion_kernel(radius: float, sigma: float, angle_deg: float) -> torch.Tensor:
    """A one-sided line kernel of length ``radius`` px, Gaussian weights ``sigma``, at an angle.

    The weights ``exp(-t^2 / 2 sigma^2)`` for ``t = 0..radius`` are splatted bilinearly along
    the direction ``angle_deg``, as ImageMagick's ``-motion-blur radius x sigma + angle``.
    """
    r = max(1, math.ceil(radius))
    size = 2 * r + 1
    kernel = torch.zeros(size, size)
    cos, sin = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    for step in range(4 * r + 1):
        t = step / 4.0
        w = math.exp(-(t**2) / (2.0 * max(sigma, 1e-3) ** 2))
        u, v = r + t * cos, r - t * sin  # column, row (image rows grow downwards)
        u0, v0 = math.floor(u), math.floor(v)
        for du, dv in ((0, 0), (1, 0), (0, 1), (1, 1)):
            cu, cv = u0 + du, v0 + dv
            if 0 <= cu < size and 0 <= cv < size:
                kernel[cv, cu] += w * (1 - abs(u - cu)) * (1 - abs(v - cv))
    return kernel / kernel.sum()


def motion_blur(
    x: torch.Tensor, radius: float, sigma: float, rng: np.random.Generator
) -> torch.Tensor:
    """ImageNet-C ``motion_blur``: a line blur at a random angle in [-45, 45] degrees."""
    angle = float(rng.uniform(-45.0, 45.0))
    return _filter2d(x, motion_kernel(radius, sigma, angle))


def zoom_blur(x: torch.Tensor, zooms: np.ndarray) -> torch.Tensor:
    """ImageNet-C ``zoom_blur``: the mean of the image and its centre zooms by each factor."""
    b = x.shape[0]
    out = x.clone()
    for z in zooms:
        theta = torch.tensor([[1.0 / z, 0.0, 0.0], [0.0, 1.0 / z, 0.0]], dtype=x.dtype)
        grid = F.affine_grid(theta.expand(b, 2, 3), list(x.shape), align_corners=False)
        out = out + F.grid_sample(x, grid.to(x.device), mode="bilinear", align_corners=False)
    return out / (len(zooms) + 1)


def plasma_fractal(size: int, wibbledecay: float, rng: np.random.Generator) -> np.ndarray:
    """Diamond-square height map in [0, 1], ``size`` a power of two (ImageNet-C's fog)."""
    assert size & (size - 1) == 0, size
    maparray = np.zeros((size, size), dtype=np.float64)
    stepsize = size
    wibble = 100.0

    def wibbledmean(array: np.ndarray) -> np.ndarray:
        return array / 4 + wibble * rng.uniform(-wibble, wibble, array.shape)

    while stepsize >= 2:
        half = stepsize // 2
        # squares: the corner means set each square's centre
        corners = maparray[0:size:stepsize, 0:size:stepsize]
        sq = corners + np.roll(corners, -1, axis=0)
        sq = sq + np.roll(sq, -1, axis=1)
        maparray[half:size:stepsize, half:size:stepsize] = wibbledmean(sq)
        # diamonds: the neighbouring centres and corners set each edge midpoint
        corner = maparray[0:size:stepsize, 0:size:stepsize]
        centre = maparray[half:size:stepsize, half:size:stepsize]
        ltsum = corner + np.roll(corner, -1, axis=0) + centre + np.roll(centre, 1, axis=1)
        maparray[half:size:stepsize, 0:size:stepsize] = wibbledmean(ltsum)
        ttsum = corner + np.roll(corner, -1, axis=1) + centre + np.roll(centre, 1, axis=0)
        maparray[0:size:stepsize, half:size:stepsize] = wibbledmean(ttsum)
        stepsize //= 2
        wibble /= wibbledecay
    maparray -= maparray.min()
    return maparray / maparray.max()


def fog(
    x: torch.Tensor, strength: float, wibbledecay: float, rng: np.random.Generator
) -> torch.Tensor:
    """ImageNet-C ``fog``: add ``strength`` x a plasma fractal, renormalise by the image max."""
    b, _, h, w = x.shape
    size = 1 << max(1, math.ceil(math.log2(max(h, w))))
    maps = np.stack([plasma_fractal(size, wibbledecay, rng)[:h, :w] for _ in range(b)])
    haze = torch.from_numpy(maps.astype(np.float32)).to(x.device)[:, None]
    peak = x.amax(dim=(1, 2, 3), keepdim=True)
    return (x + strength * haze) * peak / (peak + strength)


def glass_blur(
    x: torch.Tensor, sigma: float, delta: int, iterations: int, rng: np.random.Generator
) -> torch.Tensor:
    """ImageNet-C ``glass_blur``: Gaussian blur, local pixel shuffles of extent ``delta``, blur.

    The shuffle is vectorised (every pixel gathers from an independent offset in
    ``[-delta, delta]``), a departure named in the module docstring.
    """
    b, c, h, w = x.shape
    kernel = gaussian_kernel(sigma)
    out = _filter2d(x, kernel)
    rows = torch.arange(h).view(1, h, 1)
    cols = torch.arange(w).view(1, 1, w)
    for _ in range(iterations):
        dy = torch.from_numpy(rng.integers(-delta, delta + 1, (b, h, w)))
        dx = torch.from_numpy(rng.integers(-delta, delta + 1, (b, h, w)))
        src = (rows + dy).clamp(0, h - 1) * w + (cols + dx).clamp(0, w - 1)
        flat = out.reshape(b, c, h * w)
        index = src.reshape(b, 1, h * w).expand(b, c, h * w).to(x.device)
        out = torch.gather(flat, 2, index).reshape(b, c, h, w)
    return _filter2d(out, kernel)


def depth_noise(
    depth: torch.Tensor, sigma_mm_at_1m: float, dropout: float, rng: np.random.Generator
) -> torch.Tensor:
    """Structured-light depth noise on int16 millimetre depth ``(B, H, W, 1)``.

    Axial noise grows with the square of depth (the Kinect-style model of Nguyen et al.,
    2012): ``sigma(z) = sigma_mm_at_1m * (z / 1 m)^2``; a fraction ``dropout`` of pixels reads 0
    (no return), as real depth sensors do at edges and on dark surfaces. Invalid (0) pixels
    stay 0.
    """
    z = depth.float()
    valid = z > 0
    sigma = sigma_mm_at_1m * (z / 1000.0) ** 2
    noisy = z + sigma * _randn(rng, tuple(z.shape), z)
    drop = torch.from_numpy(rng.random(tuple(z.shape)) < dropout).to(z.device)
    noisy = torch.where(valid & ~drop, noisy.clamp(min=1.0), torch.zeros_like(noisy))
    return noisy.round().clamp(max=torch.iinfo(torch.int16).max).to(depth.dtype)
