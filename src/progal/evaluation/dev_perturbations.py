"""The development perturbation set: what design choices are tuned on, never the evaluation's.

The evaluation's perturbations (:mod:`progal.envs.perturbations`) are read by the canonical
run only; a choice tuned on them would be tuned on the test. This set is separate: its own
generators, shapes and magnitudes, written without importing that package or reading its
parameters (tests/test_dev_perturbations.py guards both ways), used on *validation* seeds only
(:data:`progal.seeds.VALIDATION_SEED_BASE`). Each entry is an
:class:`~progal.envs.hooks.IdentityHooks` object the envs take as ``perturbation=``.

Camera (``dev/camera:<shape>``): one joint random draw per episode, differently shaped from the
evaluation's one-axis-per-sub-dimension schedules. Each component's magnitude is uniform in
[``lo`` x max, max] (so most draws are near the stated ranges), its direction uniform:

- ``orbit``: about the point the optical axis meets the table, in a random direction on the
  sphere (azimuth and elevation mixed, elevation kept between 10 and 85 degrees), up to 30 deg;
- ``translate``: the camera shifted along a random 3-D direction, up to 10 cm;
- ``rotate``: the camera turned in place about a random 3-D axis (roll about the optical axis
  included), up to 8 deg;
- ``fov``: the focal length scaled by 1 +- up to 10 %;
- ``mixed``: all four at once, each uniform in [0, max];
- ``wide``: all four at once at 1.5 x the ranges (45 deg, 15 cm, 12 deg, 15 %), each in
  [0.5 max, max]: larger shifts, reported beside the target ranges.

Light (``dev/light:1..3``): a colour-temperature shift (gains (1 + a, 1, 1 - a) on red and blue,
a warm or cool cast) and a global intensity gain on every light and the ambient term.
Texture (``dev/texture:1..3``): a procedural pattern (sinusoidal stripes at a random angle and
period mixed with value noise, in two random colours) composited over the table's and the
floor's pixels in the image. Noise (``dev/noise:1..3``): signal-dependent shot noise and a
horizontal motion blur on RGB; multiplicative depth noise and dropped depth pixels.
"""

from __future__ import annotations

import math
import weakref
from typing import Any

import numpy as np
import sapien

from progal.envs.hooks import IdentityHooks
from progal.errors import UserError

#: The target ranges of issue 39 (orbit deg, translation m, rotation deg, focal fraction).
CAMERA_RANGES = {"orbit_deg": 30.0, "translation_m": 0.10, "rotation_deg": 8.0, "fov_frac": 0.10}
#: The camera shapes: (components used, fraction of the ranges, lowest fraction of a draw).
CAMERA_SHAPES: dict[str, tuple[tuple[str, ...], float, float]] = {
    "orbit": (("orbit_deg",), 1.0, 0.5),
    "translate": (("translation_m",), 1.0, 0.5),
    "rotate": (("rotation_deg",), 1.0, 0.5),
    "fov": (("fov_frac",), 1.0, 0.5),
    "mixed": (tuple(CAMERA_RANGES), 1.0, 0.0),
    "wide": (tuple(CAMERA_RANGES), 1.5, 0.5),
}
#: Light: (largest colour-temperature gain a, intensity gain k: x k or / k) per level.
LIGHT_LEVELS = ((0.15, 1.5), (0.3, 2.0), (0.45, 3.0))
#: Texture: opacity of the pattern over table and floor per level.
TEXTURE_LEVELS = (0.35, 0.6, 0.85)
#: Noise: (shot-noise gain, blur length px, depth relative sigma, depth dropout) per level.
NOISE_LEVELS = ((0.04, 2, 0.004, 0.01), (0.08, 3, 0.008, 0.03), (0.14, 5, 0.015, 0.06))


class DevPerturbationError(UserError, ValueError):
    """An unknown development perturbation name."""


def _unit(rng: np.random.Generator, n: int = 3) -> np.ndarray:
    v = rng.normal(size=n)
    return v / np.linalg.norm(v)


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def _cameras(env: Any) -> list[Any]:
    from mani_skill.sensors.camera import Camera

    return [s for s in env.unwrapped._sensors.values() if isinstance(s, Camera)]


class DevCamera(IdentityHooks):
    """A joint random camera move (module docstring); ``applied`` keeps the draw."""

    def __init__(self, shape: str) -> None:
        if shape not in CAMERA_SHAPES:
            raise DevPerturbationError(f"dev/camera:{shape}: shapes are {', '.join(CAMERA_SHAPES)}")
        self.shape = shape
        self.name = f"dev/camera:{shape}"
        comps, frac, lo = CAMERA_SHAPES[shape]
        self.ranges = {k: frac * CAMERA_RANGES[k] for k in comps}
        self.lo = lo
        self.applied: dict[str, Any] = {}

    def draw(self, rng: np.random.Generator) -> dict[str, float]:
        return {k: float(rng.uniform(self.lo, 1.0)) * m for k, m in self.ranges.items()}

    def move(self, m: np.ndarray, draw: dict[str, float], rng: np.random.Generator) -> np.ndarray:
        """The camera-to-world matrix (SAPIEN axes: +x forward) after the draw."""
        m = m.copy()
        if "orbit_deg" in draw:
            fwd = m[:3, 0]
            pivot = m[:3, 3] - fwd * (m[2, 3] / fwd[2])  # where the optical axis meets z = 0
            v = m[:3, 3] - pivot
            dist = np.linalg.norm(v)
            az0, el0 = math.atan2(v[1], v[0]), math.asin(v[2] / dist)
            phi = rng.uniform(0, 2 * math.pi)
            ang = math.radians(draw["orbit_deg"])
            el = float(np.clip(el0 + ang * math.sin(phi), math.radians(10), math.radians(85)))
            az = az0 + ang * math.cos(phi)
            rot = _rot([0, 0, 1], az - az0) @ _rot(np.cross(v, [0, 0, 1]), el - el0)
            m[:3, :3] = rot @ m[:3, :3]
            m[:3, 3] = pivot + rot @ v
            self.applied["orbit_dir_deg"] = math.degrees(phi)
        if "rotation_deg" in draw:
            m[:3, :3] = _rot(_unit(rng), math.radians(draw["rotation_deg"])) @ m[:3, :3]
        if "translation_m" in draw:
            m[:3, 3] = m[:3, 3] + draw["translation_m"] * _unit(rng)
        return m

    def on_episode(self, env: Any, rng: np.random.Generator) -> None:
        if not getattr(env.unwrapped, "can_render", True):
            return
        draw = self.draw(rng)
        self.applied = {"draw": draw}
        seed = int(rng.integers(2**63))
        focal = 1.0
        if "fov_frac" in draw:
            focal = 1.0 + (draw["fov_frac"] if rng.random() < 0.5 else -draw["fov_frac"])
        self.applied["focal_scale"] = focal
        for cam in _cameras(env):
            raw = cam.config.pose.raw_pose.reshape(-1, 7)[0].cpu().numpy().astype(float)
            m = sapien.Pose(raw[:3], raw[3:]).to_transformation_matrix()
            cam.camera.set_local_pose(sapien.Pose(self.move(m, draw, np.random.default_rng(seed))))
            if focal != 1.0:
                fovy = cam.config.fov
                cam.camera.set_fovy(2.0 * math.atan(math.tan(fovy / 2.0) / focal), compute_x=True)
                cam.camera._cached_intrinsic_matrix = None


# ------------------------------------------------------------------------- appearance
_LIGHT_STATE: weakref.WeakKeyDictionary[Any, dict[str, Any]] = weakref.WeakKeyDictionary()


def _light_components(env: Any) -> list[Any]:
    scene = env.unwrapped.scene.sub_scenes[0]
    kinds = (
        sapien.render.RenderDirectionalLightComponent,
        sapien.render.RenderPointLightComponent,
        sapien.render.RenderSpotLightComponent,
    )
    return [c for e in scene.entities for c in e.components if isinstance(c, kinds)]


class DevLight(IdentityHooks):
    """Colour temperature and intensity of every light (module docstring)."""

    def __init__(self, level: int) -> None:
        self.level = _level("light", level, LIGHT_LEVELS)
        self.name = f"dev/light:{level}"
        self.applied: dict[str, Any] = {}

    def on_episode(self, env: Any, rng: np.random.Generator) -> None:
        if not getattr(env.unwrapped, "can_render", True):
            return
        rs = env.unwrapped.scene.sub_scenes[0].render_system
        lights = _light_components(env)
        scene = env.unwrapped.scene
        if scene not in _LIGHT_STATE:  # the nominal state, put back every episode
            _LIGHT_STATE[scene] = {
                "ambient": np.array(rs.ambient_light),
                "colours": [np.array(c.color) for c in lights],
            }
        state = _LIGHT_STATE[scene]
        a_max, k_max = LIGHT_LEVELS[self.level - 1]
        a = float(rng.uniform(0.5, 1.0)) * a_max * (1 if rng.random() < 0.5 else -1)
        k = float(np.exp(rng.uniform(0.5, 1.0) * math.log(k_max)))
        k = k if rng.random() < 0.5 else 1.0 / k
        gain = k * np.array([1 + a, 1.0, 1 - a])
        rs.ambient_light = (state["ambient"] * gain).tolist()
        for c, colour in zip(lights, state["colours"], strict=True):
            c.color = (colour * gain).tolist()
        self.applied = {"temperature": a, "intensity": k}


def _seg_ids_of(env: Any, names: tuple[str, ...]) -> list[int]:
    ts = env.unwrapped.table_scene
    out = []
    for n in names:
        actor = getattr(ts, n, None)
        if actor is not None:
            out.append(int(actor.per_scene_id[0]))
    return out


def _streams(obs: Any, key: str) -> list[dict]:
    if not isinstance(obs, dict) or "sensor_data" not in obs:
        return []
    return [cam for cam in obs["sensor_data"].values() if key in cam]


def _as_np(x: Any) -> tuple[np.ndarray, Any]:
    if hasattr(x, "cpu"):
        return x.cpu().numpy(), x
    return np.asarray(x), None


def _back(arr: np.ndarray, like: Any) -> Any:
    if like is None:
        return arr
    import torch

    return torch.as_tensor(arr, dtype=like.dtype, device=like.device)


class DevTexture(IdentityHooks):
    """A procedural pattern composited over the table's and the floor's pixels."""

    def __init__(self, level: int) -> None:
        self.level = _level("texture", level, TEXTURE_LEVELS)
        self.name = f"dev/texture:{level}"
        self.applied: dict[str, Any] = {}

    def on_episode(self, env: Any, rng: np.random.Generator) -> None:
        self.ids = _seg_ids_of(env, ("table", "ground"))
        self.pattern_draw = {
            "angle": float(rng.uniform(0, math.pi)),
            "period": float(rng.uniform(6, 24)),
            "colours": rng.uniform(0, 255, (2, 3)),
            "noise_seed": int(rng.integers(2**31)),
        }
        self.applied = {"angle": self.pattern_draw["angle"], "period": self.pattern_draw["period"]}
        self._pattern: dict[tuple[int, int], np.ndarray] = {}

    def pattern(self, h: int, w: int) -> np.ndarray:
        if (h, w) not in self._pattern:
            p = self.pattern_draw
            v, u = np.mgrid[0:h, 0:w].astype(float)
            s = 0.5 + 0.5 * np.sin(
                2 * math.pi * (u * math.cos(p["angle"]) + v * math.sin(p["angle"])) / p["period"]
            )
            coarse = np.random.default_rng(p["noise_seed"]).random((h // 8 + 2, w // 8 + 2))
            noise = np.kron(coarse, np.ones((8, 8)))[:h, :w]
            t = (0.6 * s + 0.4 * noise)[..., None]
            self._pattern[(h, w)] = (1 - t) * p["colours"][0] + t * p["colours"][1]
        return self._pattern[(h, w)]

    def on_obs(self, env: Any, obs: Any, rng: np.random.Generator) -> Any:
        alpha = TEXTURE_LEVELS[self.level - 1]
        for cam in _streams(obs, "rgb"):
            if "segmentation" not in cam:
                continue
            rgb, like = _as_np(cam["rgb"])
            seg, _ = _as_np(cam["segmentation"])
            bg = np.isin(seg[..., 0], self.ids)[..., None]
            pat = self.pattern(rgb.shape[-3], rgb.shape[-2])
            out = np.where(bg, (1 - alpha) * rgb + alpha * pat, rgb)
            cam["rgb"] = _back(np.clip(out, 0, 255).astype(np.uint8), like)
        return obs


def _box_blur_rows(x: np.ndarray, n: int) -> np.ndarray:
    """A horizontal box blur of ``n`` pixels (axis -2 of (..., H, W, C)), edges clamped."""
    if n <= 1:
        return x
    left = n // 2
    pad = [(0, 0)] * x.ndim
    pad[-2] = (left, n - 1 - left)
    c = np.cumsum(np.pad(x, pad, mode="edge"), axis=-2)
    c = np.concatenate([np.zeros_like(c[..., :1, :]), c], axis=-2)
    w = x.shape[-2]
    return (c[..., n : n + w, :] - c[..., :w, :]) / n


class DevNoise(IdentityHooks):
    """Shot noise and motion blur on RGB, multiplicative noise and dropout on depth."""

    def __init__(self, level: int) -> None:
        self.level = _level("noise", level, NOISE_LEVELS)
        self.name = f"dev/noise:{level}"
        self.applied: dict[str, Any] = {}

    def on_obs(self, env: Any, obs: Any, rng: np.random.Generator) -> Any:
        gain, blur, dsig, drop = NOISE_LEVELS[self.level - 1]
        for cam in _streams(obs, "rgb"):
            rgb, like = _as_np(cam["rgb"])
            x = rgb.astype(np.float64) / 255.0
            x = x + gain * np.sqrt(np.clip(x, 0, 1)) * rng.normal(size=x.shape)
            x = _box_blur_rows(x, blur)
            cam["rgb"] = _back((np.clip(x, 0, 1) * 255).round().astype(np.uint8), like)
        for cam in _streams(obs, "depth"):
            d, like = _as_np(cam["depth"])
            z = d.astype(np.float64) * (1 + dsig * rng.normal(size=d.shape))
            z[rng.random(d.shape) < drop] = 0
            cam["depth"] = _back(z.round().astype(d.dtype), like)
        return obs


def _level(family: str, level: int, table: tuple) -> int:
    if not 1 <= int(level) <= len(table):
        raise DevPerturbationError(f"dev/{family}:{level}: levels are 1..{len(table)}")
    return int(level)


def dev_perturbation_names() -> list[str]:
    """Every development perturbation's name."""
    return (
        [f"dev/camera:{s}" for s in CAMERA_SHAPES]
        + [f"dev/light:{k + 1}" for k in range(len(LIGHT_LEVELS))]
        + [f"dev/texture:{k + 1}" for k in range(len(TEXTURE_LEVELS))]
        + [f"dev/noise:{k + 1}" for k in range(len(NOISE_LEVELS))]
    )


def is_dev_name(name: str | None) -> bool:
    return bool(name) and str(name).startswith("dev/")


def make_dev_perturbation(name: str) -> IdentityHooks:
    """``dev/camera:<shape>``, ``dev/light:<l>``, ``dev/texture:<l>`` or ``dev/noise:<l>``."""
    family, _, arg = str(name).removeprefix("dev/").partition(":")
    if family == "camera":
        return DevCamera(arg)
    makers = {"light": DevLight, "texture": DevTexture, "noise": DevNoise}
    if family not in makers or not arg.isdigit():
        raise DevPerturbationError(
            f"unknown development perturbation {name!r}: "
            f"one of {', '.join(dev_perturbation_names())}"
        )
    return makers[family](int(arg))
