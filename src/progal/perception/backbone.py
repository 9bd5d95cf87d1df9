"""The shared visual backbone: a small dense network pretrained once per profile.

The paper's models all perceive through pretrained networks: the GSM through YOLO-World and
Metric3D "as released" (section 3), OpenVLA through SigLIP and DINOv2. No model hub is
reachable here, so every model gets the same stand-in: a small U-Net over RGB-D, pretrained
once per profile on rendered frames of *training* scenes (the stored demo frames) with dense
labels derived from the stored segmentation and entity table, for every object in the frame:

- per-pixel class: background, then :data:`progal.perception.features.ENTITY_CATEGORIES`
  (block, mug, bottle, fruit, plate);
- per-pixel colour (objects and plates) and size (objects), ignored elsewhere;
- an object-centre heatmap: a Gaussian of width ``centre_sigma`` px around the pixel nearest
  the mean of each instance's visible mask, exactly 1 there (CenterNet's target and
  penalty-reduced focal loss, Zhou et al. 2019, whose positives are the pixels where the
  target is 1), which lets the detector split touching objects.

Never which object an instruction names: the labels are the same for every instruction.
Augmentation is one generic recipe (random crops and horizontal flips; brightness, contrast and
saturation jitter; Gaussian pixel noise), chosen before any robustness number was measured; the
evaluation's perturbation generators are never used in training. Hue is not jittered: it is what
a colour word means.

Who reads it: :class:`progal.perception.learned_detector.LearnedDetector` (the default detector
of every GSM-reading variant) and the image baselines and ``no_gsm``, whose patch tokens start
from :meth:`DenseBackbone.tokens` (:mod:`progal.models.vision`). Being below all of them, it
reads demos through :mod:`progal.envs.demos` and raises :class:`progal.errors.CheckpointError`,
importing no model, detector or alignment module.
Departure (paper/departures.md): a 120k-parameter U-Net trained on our own frames stands in for
open-vocabulary detectors and web-scale encoders; it knows only this benchmark's categories.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from progal.config import BackboneConfig
from progal.envs.vocabulary import COLOURS, SIZES
from progal.errors import CheckpointError
from progal.perception.features import ENTITY_CATEGORIES

#: The per-pixel classes: 0 is background, then the entity categories in their feature order.
CLASSES: tuple[str, ...] = ("background", *ENTITY_CATEGORIES)
#: The extra pixel class of a backbone pretrained with ``BackboneConfig.robot_class``: the
#: robot's links, after :data:`CLASSES` (index ``len(CLASSES)``), never an entity.
ROBOT = "robot"
IGNORE = -1
#: Depth enters as metres minus this offset (the tabletop lies about 0.5-1.2 m away).
DEPTH_OFFSET_M = 1.0
#: The image policies' token grid: 8 x 8 cells of 16 px on the 128 px camera.
TOKEN_GRID = 8
#: Channels of :func:`oracle_maps`: the one-hot pixel classes and the depth.
ORACLE_DIM = len(CLASSES) + 1
#: Channels of :func:`subcell_pool`: the centre peak's offset in its cell (u, v), the depth
#: there and the peak's centre logit.
SUBCELL_DIM = 4


def pixel_classes(robot_class: bool) -> tuple[str, ...]:
    """The class head's labels: :data:`CLASSES`, and :data:`ROBOT` after them if asked."""
    return (*CLASSES, ROBOT) if robot_class else CLASSES


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, padding=1),
        nn.GroupNorm(4, cout),
        nn.ReLU(),
        nn.Conv2d(cout, cout, 3, padding=1),
        nn.GroupNorm(4, cout),
        nn.ReLU(),
    )


def backbone_input(rgb: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
    """RGB (B, H, W, 3) uint8 and depth (B, H, W) int16 millimetres -> (B, 4, H, W) float:
    intensities in [0, 1] and depth in metres minus :data:`DEPTH_OFFSET_M` (missing depth,
    0 mm, becomes -1)."""
    x = rgb.permute(0, 3, 1, 2).float() / 255.0
    d = depth.float()[:, None] / 1000.0 - DEPTH_OFFSET_M
    return torch.cat([x, d], 1)


class DenseBackbone(nn.Module):
    """A three-level U-Net (GroupNorm, so a frame's output does not depend on its batch) with
    four 1x1 heads: class, colour, size and centre logits, at the input's resolution.
    ``robot_class``: the class head also has the :data:`ROBOT` class (the last channel)."""

    def __init__(
        self, channels: tuple[int, int, int] = (16, 32, 64), robot_class: bool = False
    ) -> None:
        super().__init__()
        c1, c2, c3 = channels
        self.channels = tuple(channels)
        self.classes = pixel_classes(robot_class)
        self.HEADS: dict[str, int] = {
            "class": len(self.classes),
            "colour": len(COLOURS),
            "size": len(SIZES),
            "centre": 1,
        }
        self.enc1, self.enc2, self.enc3 = _block(4, c1), _block(c1, c2), _block(c2, c3)
        self.up2, self.dec2 = nn.ConvTranspose2d(c3, c2, 2, stride=2), _block(2 * c2, c2)
        self.up1, self.dec1 = nn.ConvTranspose2d(c2, c1, 2, stride=2), _block(2 * c1, c1)
        self.head = nn.Conv2d(c1, sum(self.HEADS.values()), 1)

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The encoder's maps at 1, 1/2 and 1/4 resolution (input sides: multiples of 4)."""
        f1 = self.enc1(x)
        f2 = self.enc2(F.max_pool2d(f1, 2))
        return f1, f2, self.enc3(F.max_pool2d(f2, 2))

    def decode(self, f1: torch.Tensor, f2: torch.Tensor, f3: torch.Tensor) -> torch.Tensor:
        """The last decoder map (B, c1, H, W), before the heads."""
        d2 = self.dec2(torch.cat([self.up2(f3), f2], 1))
        return self.dec1(torch.cat([self.up1(d2), f1], 1))

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        out = self.head(self.decode(*self.encode(x)))
        return dict(zip(self.HEADS, out.split(list(self.HEADS.values()), 1), strict=True))

    @property
    def token_dim(self) -> int:
        """Channels of :meth:`tokens`: the bottleneck, the four heads' outputs and the
        :func:`subcell_pool` channels."""
        return self.channels[2] + sum(self.HEADS.values()) + SUBCELL_DIM

    def tokens(self, x: torch.Tensor, grid: int) -> torch.Tensor:
        """(B, grid * grid, token_dim) patch tokens for the image policies: the 1/4-resolution
        bottleneck and the heads' logits, each average-pooled to a ``grid`` x ``grid`` grid,
        and where in its cell the centre heatmap peaks (:func:`subcell_pool`). The heads'
        channels carry what pretraining made explicit (class, colour, size, centre); the
        bottleneck carries the rest."""
        return self.heads_and_tokens(x, grid)[1]

    def heads_and_tokens(
        self, x: torch.Tensor, grid: int
    ) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """:meth:`forward` and :meth:`tokens` from one pass (the detector and the image
        policies read the same frames)."""
        f1, f2, f3 = self.encode(x)
        heads = self.head(self.decode(f1, f2, f3))
        maps = [F.adaptive_avg_pool2d(f3, grid), F.adaptive_avg_pool2d(heads, grid)]
        out = dict(zip(self.HEADS, heads.split(list(self.HEADS.values()), 1), strict=True))
        pooled = torch.cat(maps, 1).flatten(2).transpose(1, 2)
        return out, torch.cat([pooled, subcell_pool(out["centre"], x[:, 3:4], grid)], -1)


def subcell_pool(centre: torch.Tensor, depth: torch.Tensor, grid: int) -> torch.Tensor:
    """Where in each token cell the object-centre heatmap peaks: (B, grid * grid, 4).

    Average pooling to the 8 x 8 token grid keeps *what* is in a 16-px cell but not *where*:
    on our camera a cell spans several centimetres of table, more than a grasp tolerates, and
    the first Base OFT sweep (average-pooled tokens only) fit its translation actions at
    training R^2 <= 0.5 and never succeeded on validation. A ViT's patch embedding (the
    baselines' encoders in the paper) sees every pixel of its patch; this gives the frozen
    tokens the same: a spatial soft-argmax (Levine et al. 2016) of the full-resolution centre
    logits inside each cell, i.e. the expected offset (u, v) from the cell's centre in cell
    units (-0.5..0.5), the expected input depth channel under the same weights, and the
    cell's largest centre logit (how sure the cell holds a centre at all). Category-agnostic,
    the same for every instruction, like the rest of the tokens.

    ``centre``: (B, 1, H, W) logits; ``depth``: (B, 1, H, W), the backbone's depth input;
    H and W multiples of ``grid``."""
    b, _, h, w = centre.shape
    if h % grid or w % grid:
        raise ValueError(f"frame {h}x{w} px is not a multiple of the {grid}x{grid} token grid")
    ch, cw = h // grid, w // grid

    def cells(m: torch.Tensor) -> torch.Tensor:  # (B, 1, H, W) -> (B, grid^2, ch * cw)
        m = m.reshape(b, grid, ch, grid, cw).permute(0, 1, 3, 2, 4)
        return m.reshape(b, grid * grid, ch * cw)

    logits = cells(centre.float())
    weights = logits.softmax(-1)
    ys = ((torch.arange(ch, dtype=torch.float32) + 0.5) / ch - 0.5).repeat_interleave(cw)
    xs = ((torch.arange(cw, dtype=torch.float32) + 0.5) / cw - 0.5).repeat(ch)
    u, v = (weights * xs).sum(-1), (weights * ys).sum(-1)
    d = (weights * cells(depth.float())).sum(-1)
    return torch.stack([u, v, d, logits.amax(-1)], -1)


@torch.inference_mode()
def frame_tokens(
    net: DenseBackbone, rgb: np.ndarray, depth: np.ndarray, grid: int = TOKEN_GRID, batch: int = 64
) -> torch.Tensor:
    """Frozen-backbone patch tokens of frames (N, H, W, 3) uint8 / (N, H, W) int16 mm ->
    (N, grid * grid, token_dim) float16 (:meth:`DenseBackbone.tokens`); cached once in the
    training arrays and computed the same way on every test frame."""
    out = []
    for i in range(0, len(rgb), batch):
        x = backbone_input(
            torch.as_tensor(np.asarray(rgb[i : i + batch])),
            torch.as_tensor(np.asarray(depth[i : i + batch])),
        )
        out.append(net.eval().tokens(x, grid).half())
    return torch.cat(out) if out else torch.zeros(0, grid * grid, net.token_dim).half()


def oracle_maps(
    segmentation: np.ndarray, labels: dict[int, str], depth: np.ndarray, grid: int = TOKEN_GRID
) -> torch.Tensor:
    """The oracle's per-pixel knowledge for ``base_oft_oracle`` (N frames): the one-hot class of
    every pixel from the simulator's segmentation and id table, and the depth (metres minus
    :data:`DEPTH_OFFSET_M`), each average-pooled to the token grid: (N, grid * grid, 7) float16.
    The same information the oracle detector hands the GSM, as extra channels of the image."""
    seg = torch.as_tensor(np.asarray(segmentation))
    cls = torch.zeros(seg.shape, dtype=torch.long)
    for k, cat in labels.items():
        cls[seg == int(k)] = CLASSES.index(cat)
    onehot = F.one_hot(cls, len(CLASSES)).permute(0, 3, 1, 2).float()
    d = torch.as_tensor(np.asarray(depth)).float()[:, None] / 1000.0 - DEPTH_OFFSET_M
    maps = F.adaptive_avg_pool2d(torch.cat([onehot, d], 1), grid)
    return maps.flatten(2).transpose(1, 2).half()


def dense_targets(
    segmentation: np.ndarray,
    entities: Iterable[dict[str, Any]],
    sigma: float,
    min_pixels: int,
    robot_ids: Iterable[int] | None = None,
    surface_ids: Iterable[int] | None = None,
) -> dict[str, np.ndarray]:
    """Per-pixel labels of one frame from its segmentation ids and the demo's entity table
    (``meta["entities"]``: segmentation_id, category, colour, size).

    Returns ``class`` (H, W) uint8, ``colour`` and ``size`` (H, W) int8 with :data:`IGNORE`
    where undefined (background; plates have no size), ``centre`` (H, W) uint8 (the heatmap
    x 255: the maximum over instances of exp(-r^2 / 2 sigma^2)). Robot, table and ground are
    not in the entity table, so they are background; with ``robot_ids`` (the robot's link
    ids) the robot's pixels are class :data:`ROBOT` instead, and with ``surface_ids`` (table
    and floor) ``surface`` (H, W) uint8 marks their pixels (where pretraining composites its
    textures).
    """
    h, w = segmentation.shape
    cls = np.zeros((h, w), np.uint8)
    if robot_ids is not None:
        cls[np.isin(segmentation, [int(i) for i in robot_ids])] = len(CLASSES)
    colour = np.full((h, w), IGNORE, np.int8)
    size = np.full((h, w), IGNORE, np.int8)
    heat = np.zeros((h, w), np.float32)
    vv, uu = np.mgrid[0:h, 0:w]
    for e in entities:
        mask = segmentation == int(e["segmentation_id"])
        n = int(mask.sum())
        if not n:
            continue
        cls[mask] = CLASSES.index(e["category"])
        colour[mask] = COLOURS.index(e["colour"])
        if e["category"] != "plate" and e.get("size") in SIZES:
            size[mask] = SIZES.index(e["size"])
        if n >= min_pixels:  # the peak on the pixel nearest the mask's mean, exactly 1 there
            cv, cu = np.round(np.argwhere(mask).mean(0))
            heat = np.maximum(heat, np.exp(-((vv - cv) ** 2 + (uu - cu) ** 2) / (2 * sigma**2)))
    out = {
        "class": cls,
        "colour": colour,
        "size": size,
        "centre": np.round(heat * 255).astype(np.uint8),
    }
    if surface_ids is not None:
        out["surface"] = np.isin(segmentation, [int(i) for i in surface_ids]).astype(np.uint8)
    return out


def pretraining_frames(
    demo_paths: list[str | Path], cfg: BackboneConfig
) -> dict[str, torch.Tensor]:
    """Every ``frame_stride``-th stored frame of the demos with its dense labels (at most
    ``max_frames``, evenly thinned): ``rgb`` (N, H, W, 3) uint8, ``depth`` (N, H, W) int16,
    ``class`` / ``colour`` / ``size`` / ``centre`` as :func:`dense_targets`, and ``surface``
    when ``cfg.randomise`` composites textures there. Deterministic."""
    from progal.envs.demos import iter_demo_files

    keys = ["rgb", "depth", "class", "colour", "size", "centre"]
    if cfg.randomise > 0:
        keys.append("surface")
    cols: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    for meta, traj in iter_demo_files(demo_paths):
        cam = traj["obs"]["sensor_data"]["base_camera"]
        step = cfg.frame_stride
        rgb, depth = np.asarray(cam["rgb"][::step]), np.asarray(cam["depth"][::step])
        seg = np.asarray(cam["segmentation"][::step])
        ids = _label_ids(meta, cfg)
        for i in range(len(rgb)):
            lab = dense_targets(
                seg[i, ..., 0], meta["entities"], cfg.centre_sigma, cfg.min_pixels, *ids
            )
            cols["rgb"].append(rgb[i].astype(np.uint8))
            cols["depth"].append(depth[i, ..., 0].astype(np.int16))
            for k, v in lab.items():
                cols[k].append(v)
    if not cols["rgb"]:
        raise ValueError(f"no demo frames in {[str(p) for p in demo_paths]}: make the demos first")
    keep = np.arange(len(cols["rgb"]))
    if len(keep) > cfg.max_frames:
        keep = np.linspace(0, len(keep) - 1, cfg.max_frames).round().astype(int)
    return {k: torch.from_numpy(np.stack([v[i] for i in keep])) for k, v in cols.items()}


def _label_ids(meta: dict, cfg: BackboneConfig) -> tuple[list[int] | None, list[int] | None]:
    """(robot link ids or None, table and floor ids or None) of a demo, as ``cfg`` needs them;
    a clear error for demos recorded before their metadata held them."""
    need = {
        "robot_segmentation_ids": cfg.robot_class,
        "surface_segmentation_ids": cfg.randomise > 0,
    }
    missing = [k for k, wanted in need.items() if wanted and k not in meta]
    if missing:
        raise ValueError(
            f"the demos' metadata has no {', '.join(missing)} (recorded before the backbone's "
            f"robot class and texture randomisation): record the demos again (progal demos)"
        )
    robot = [int(k) for k in meta["robot_segmentation_ids"]] if cfg.robot_class else None
    surface = [int(k) for k in meta["surface_segmentation_ids"]] if cfg.randomise > 0 else None
    return robot, surface


def class_weights(cls: torch.Tensor, n_classes: int = len(CLASSES)) -> torch.Tensor:
    """Square-root inverse-frequency weights of the ``n_classes`` pixel classes, mean 1 over
    the classes present (background is 85-90% of the pixels; an object class 1-2%)."""
    counts = torch.bincount(cls.flatten().long(), minlength=n_classes).double()
    w = torch.where(counts > 0, counts.sum() / counts.clamp(min=1), torch.zeros_like(counts))
    w = w.sqrt()
    return (w / w[counts > 0].mean()).float()


def centre_focal_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss (alpha 2, beta 4) on a Gaussian heatmap target,
    normalised by the number of peaks (pixels where the target is 1)."""
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    pos = target >= 0.999
    pos_loss = -(torch.log(p) * (1 - p) ** 2)[pos].sum()
    neg_loss = -(torch.log(1 - p) * p**2 * (1 - target) ** 4)[~pos].sum()
    return (pos_loss + neg_loss) / pos.sum().clamp(min=1)


#: Offset of the domain-randomisation generator's seed from the mild recipe's.
DR_STREAM = 7_919_000_000


@dataclass(frozen=True)
class Randomisation:
    """The domain-randomisation recipe of ``BackboneConfig.randomise`` (Tobin et al. 2017's
    generic families): for each operation the chance it applies to a randomised crop and its
    range. Chosen from the standard families before any development or evaluation number was
    read; none of the evaluation's generators, textures or parameters (those blend stripes,
    checks and value noise into the table's texture and shift the camera along one axis) nor
    the development set's (stripes mixed with value noise): the textures here are Voronoi
    mosaics and Gaussian blobs, the scale a zoom of the crop.

    - ``scale``: the crop's content magnified by s (a region c / s px wide resized to c), the
      depth divided by s, as if the camera were s times closer;
    - ``texture``: a procedural texture composited over the table's and floor's pixels with
      opacity in ``texture_alpha``;
    - ``exposure`` (stops), ``white_balance`` (red and blue gains 1 +- x), ``gamma``;
    - ``blur``: a Gaussian blur of sigma in ``blur_sigma`` px;
    - ``noise``: Gaussian pixel noise up to ``noise_std``, depth noise (relative sigma
      ``depth_noise``) and dropped depth pixels (``depth_dropout``);
    - ``rgb_dropout``: the RGB replaced by mid grey (depth carries the geometry; the colour
      loss skips the crop).
    """

    scale: tuple[float, float] = (0.7, 1.4)
    p_texture: float = 0.6
    texture_alpha: tuple[float, float] = (0.3, 1.0)
    p_exposure: float = 0.5
    exposure: tuple[float, float] = (-1.0, 0.8)
    p_white_balance: float = 0.5
    white_balance: float = 0.2
    p_gamma: float = 0.5
    gamma: tuple[float, float] = (0.6, 1.6)
    p_blur: float = 0.3
    blur_sigma: tuple[float, float] = (0.5, 1.5)
    p_noise: float = 0.5
    noise_std: float = 0.1
    depth_noise: float = 0.01
    depth_dropout: float = 0.03
    p_rgb_dropout: float = 0.1


RECIPE = Randomisation()


def _uniform(lo: float, hi: float, g: torch.Generator) -> float:
    return lo + (hi - lo) * float(torch.rand((), generator=g))


def _resize(t: torch.Tensor, c: int, mode: str) -> torch.Tensor:
    """(C, r, r) -> (C, c, c); bilinear with antialiasing, or nearest (labels, depth)."""
    x = t[None].float()
    if mode == "nearest":
        return F.interpolate(x, size=(c, c), mode="nearest")[0]
    return F.interpolate(x, size=(c, c), mode="bilinear", align_corners=False, antialias=True)[0]


def zoom_crop(
    x: torch.Tensor, labels: dict[str, torch.Tensor], c: int, flip: bool, g: torch.Generator
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """A crop of one full frame ``x`` (4, H, W) whose content is magnified by s in
    ``RECIPE.scale``: a random region of side c / s (at most the frame) resized to c x c,
    depth divided by the side ratio (missing depth stays missing), class, colour, size and
    surface labels by nearest neighbour, the centre heatmap bilinear with each instance's peak
    (the focal loss's positives, value 255) moved to the pixel its position maps to."""
    _, h, w = x.shape
    s = _uniform(*RECIPE.scale, g)
    r = int(min(h, w, max(16, round(c / s))))
    v = int(torch.randint(0, h - r + 1, (), generator=g))
    u = int(torch.randint(0, w - r + 1, (), generator=g))
    win = (slice(None), slice(v, v + r), slice(u, u + r))
    ratio = c / r
    rgb = _resize(x[win][:3], c, "bilinear")
    depth = _resize(x[win][3:], c, "nearest")
    metres = depth + DEPTH_OFFSET_M
    depth = torch.where(metres > 0, metres / ratio - DEPTH_OFFSET_M, depth)
    out = {}
    for k, t in labels.items():
        t2 = t[None] if t.dim() == 2 else t
        if k == "centre":
            heat = _resize(t2[win].float(), c, "bilinear")[0].clamp(max=254)
            for pv, pu in (t2[0][win[1:]] == 255).nonzero().tolist():  # each peak, moved
                heat[min(c - 1, int((pv + 0.5) * ratio)), min(c - 1, int((pu + 0.5) * ratio))] = 255
            out[k] = heat.round().to(t.dtype)
        else:
            out[k] = _resize(t2[win], c, "nearest")[0].to(t.dtype)
    img = torch.cat([rgb, depth], 0)
    if flip:
        img, out = img.flip(-1), {k: t.flip(-1) for k, t in out.items()}
    return img, out


def procedural_texture(c: int, g: torch.Generator) -> torch.Tensor:
    """A (3, c, c) texture in [0, 1]: a Voronoi mosaic of 4-24 random colours, or 3-8 Gaussian
    blobs of random colours over a random base colour (one or the other, even odds)."""
    vv, uu = torch.meshgrid(torch.arange(c).float(), torch.arange(c).float(), indexing="ij")
    if float(torch.rand((), generator=g)) < 0.5:
        n = int(torch.randint(4, 25, (), generator=g))
        sites = torch.rand(n, 2, generator=g) * c
        colours = torch.rand(n, 3, generator=g)
        d = (vv[..., None] - sites[:, 0]) ** 2 + (uu[..., None] - sites[:, 1]) ** 2
        return colours[d.argmin(-1)].permute(2, 0, 1)
    tex = torch.rand(3, 1, 1, generator=g).expand(3, c, c).clone()
    for _ in range(int(torch.randint(3, 9, (), generator=g))):
        cv, cu = (torch.rand(2, generator=g) * c).tolist()
        sigma = _uniform(c / 16, c / 4, g)
        a = torch.exp(-((vv - cv) ** 2 + (uu - cu) ** 2) / (2 * sigma**2))
        tex = tex * (1 - a) + torch.rand(3, 1, 1, generator=g) * a
    return tex


def _gaussian_blur(rgb: torch.Tensor, sigma: float) -> torch.Tensor:
    k = int(2 * math.ceil(2 * sigma) + 1)
    t = torch.arange(k).float() - k // 2
    w = torch.exp(-(t**2) / (2 * sigma**2))
    w = w / w.sum()
    x = F.pad(rgb[None], (k // 2,) * 4, mode="replicate")
    x = F.conv2d(x, w.view(1, 1, 1, k).expand(3, 1, 1, k), groups=3)
    return F.conv2d(x, w.view(1, 1, k, 1).expand(3, 1, k, 1), groups=3)[0]


def randomise(
    rgb: torch.Tensor, depth: torch.Tensor, surface: torch.Tensor, g: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor, bool]:
    """The photometric and depth part of :class:`Randomisation` on one crop: RGB (3, c, c) in
    [0, 1], the depth channel (1, c, c), the table and floor pixels ``surface`` (c, c) bool.
    Returns (rgb, depth, whether the RGB was dropped)."""
    p = RECIPE

    def happens(prob: float) -> bool:
        return float(torch.rand((), generator=g)) < prob

    c = rgb.shape[-1]
    if happens(p.p_texture):
        alpha = _uniform(*p.texture_alpha, g)
        tex = procedural_texture(c, g)
        rgb = torch.where(surface[None], (1 - alpha) * rgb + alpha * tex, rgb)
    if happens(p.p_exposure):
        rgb = rgb * 2.0 ** _uniform(*p.exposure, g)
    if happens(p.p_white_balance):
        a = p.white_balance
        gains = torch.tensor([1 + _uniform(-a, a, g), 1.0, 1 + _uniform(-a, a, g)])
        rgb = rgb * gains.view(3, 1, 1)
    rgb = rgb.clamp(0, 1)
    if happens(p.p_gamma):
        rgb = rgb ** _uniform(*p.gamma, g)
    if happens(p.p_blur):
        rgb = _gaussian_blur(rgb, _uniform(*p.blur_sigma, g))
    if happens(p.p_noise):
        sigma = _uniform(0.0, p.noise_std, g)
        rgb = rgb + torch.randn(rgb.shape, generator=g) * sigma
        metres = depth + DEPTH_OFFSET_M
        noisy = metres * (1 + torch.randn(depth.shape, generator=g) * p.depth_noise)
        keep = (torch.rand(depth.shape, generator=g) >= p.depth_dropout) & (metres > 0)
        depth = torch.where(keep, noisy - DEPTH_OFFSET_M, torch.full_like(depth, -DEPTH_OFFSET_M))
    drop = happens(p.p_rgb_dropout)
    if drop:
        rgb = torch.full_like(rgb, 0.5)
    return rgb.clamp(0, 1), depth, drop


class BackbonePretraining(nn.Module):
    """The pretraining objective around a :class:`DenseBackbone`, in the trainer's protocol
    (``forward(batch) -> (loss, loss_dict)``, :func:`progal.training.trainer.train`).

    A batch holds full stored frames; the random crop, flip and photometric jitter are drawn
    here from a generator seeded by (config seed, step), the step kept as a buffer in the
    state dict, so a resumed pretraining equals an unbroken one.
    Loss = class CE (sqrt inverse-frequency weights) + colour CE + size CE + ``centre_weight`` x
    the centre focal loss.
    """

    def __init__(self, cfg: BackboneConfig, weights: torch.Tensor) -> None:
        super().__init__()
        self.cfg = cfg
        self.net = DenseBackbone(cfg.channels, cfg.robot_class)
        self.register_buffer("weights", weights.float())
        self.register_buffer("step", torch.zeros((), dtype=torch.long))

    def augment(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        cfg = self.cfg
        g = torch.Generator().manual_seed(cfg.seed * 1_000_003 + int(self.step))
        x = backbone_input(batch["rgb"], batch["depth"])
        b, _, h, w = x.shape
        c = min(cfg.crop, h, w)
        v0 = torch.randint(0, h - c + 1, (b,), generator=g)
        u0 = torch.randint(0, w - c + 1, (b,), generator=g)
        flip = torch.rand(b, generator=g) < 0.5

        def crop(t: torch.Tensor) -> torch.Tensor:
            out = torch.stack([t[i, ..., v0[i] : v0[i] + c, u0[i] : u0[i] + c] for i in range(b)])
            return torch.where(flip.view(-1, *[1] * (out.dim() - 1)), out.flip(-1), out)

        full = x
        x = crop(x)
        labels = {k: crop(batch[k]) for k in ("class", "colour", "size", "centre")}
        chosen, g_dr = torch.zeros(b, dtype=torch.bool), None
        if cfg.randomise > 0:  # its own stream: the mild recipe's draws stay those without it
            g_dr = torch.Generator().manual_seed(cfg.seed * 1_000_003 + int(self.step) + DR_STREAM)
            chosen = torch.rand(b, generator=g_dr) < cfg.randomise
            surface = crop(batch["surface"])
            for i in map(int, chosen.nonzero().flatten()):
                frame = {k: batch[k][i] for k in (*labels, "surface")}
                x[i], lab = zoom_crop(full[i], frame, c, bool(flip[i]), g_dr)
                for k in labels:
                    labels[k][i] = lab[k]
                surface[i] = lab["surface"]
        rgb, depth = x[:, :3], x[:, 3:]
        jitter = lambda s: 1 + (torch.rand(b, 1, 1, 1, generator=g) * 2 - 1) * s  # noqa: E731
        rgb = rgb * jitter(cfg.brightness)
        mean = rgb.mean((1, 2, 3), keepdim=True)
        rgb = (rgb - mean) * jitter(cfg.contrast) + mean
        grey = rgb.mean(1, keepdim=True)
        rgb = (rgb - grey) * jitter(cfg.saturation) + grey
        sigma = torch.rand(b, 1, 1, 1, generator=g) * cfg.noise_std
        rgb = (rgb + torch.randn(rgb.shape, generator=g) * sigma).clamp(0, 1)
        for i in map(int, chosen.nonzero().flatten()):
            rgb[i], depth[i], drop = randomise(rgb[i], depth[i], surface[i].bool(), g_dr)
            if drop:  # no colour to learn from a frame without RGB
                labels["colour"][i] = IGNORE
        return torch.cat([rgb, depth], 1), labels

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        x, lab = self.augment(batch)
        if self.training:
            self.step += 1
        out = self.net(x)
        l_cls = F.cross_entropy(out["class"], lab["class"].long(), weight=self.weights)
        l_col = F.cross_entropy(out["colour"], lab["colour"].long(), ignore_index=IGNORE)
        l_size = F.cross_entropy(out["size"], lab["size"].long(), ignore_index=IGNORE)
        l_ctr = centre_focal_loss(out["centre"][:, 0], lab["centre"].float() / 255.0)
        # a crop with no object pixels has no colour/size target: CE of an empty set is NaN
        l_col, l_size = torch.nan_to_num(l_col), torch.nan_to_num(l_size)
        loss = l_cls + l_col + l_size + self.cfg.centre_weight * l_ctr
        return loss, {
            "loss": loss.detach(),
            "class": l_cls.detach(),
            "colour": l_col.detach(),
            "size": l_size.detach(),
            "centre": l_ctr.detach(),
        }


def save_backbone(path: str | Path, net: DenseBackbone, cfg: BackboneConfig, meta: dict) -> Path:
    """The pretrained weights with their config and provenance (atomic)."""
    from progal.utils.io import atomic_save

    state = {"model": net.state_dict(), "config": cfg.to_dict(), **meta}
    return atomic_save(path, lambda p: torch.save(state, p))


_LOADED: dict[str, DenseBackbone] = {}


def load_backbone(path: str | Path) -> DenseBackbone:
    """The pretrained backbone at ``path`` in eval mode (cached per process), or a clear error."""
    key = str(Path(path).resolve())
    if key in _LOADED:
        return _LOADED[key]
    p = Path(path)
    if not p.exists():
        raise CheckpointError(
            f"no pretrained backbone at {p}: run `progal pretrain-backbone --profile ...` "
            f"(the workflow's pretrain_backbone rule) first"
        )
    try:
        state = torch.load(p, map_location="cpu", weights_only=False)
        cfg = BackboneConfig(**{**state["config"], "channels": tuple(state["config"]["channels"])})
        net = DenseBackbone(cfg.channels, cfg.robot_class)
        net.load_state_dict(state["model"])
    except Exception as err:
        raise CheckpointError(
            f"{p} is not a readable backbone ({type(err).__name__}: {err}): delete it and rerun "
            f"`progal pretrain-backbone`"
        ) from err
    _LOADED[key] = net.eval()
    return _LOADED[key]
