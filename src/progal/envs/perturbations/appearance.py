"""Light and Background: what the scene looks like, changed per episode.

Light (LIBERO-Plus: diffuse, direction, specular, shadows); the scene has ManiSkill's default
rig, an ambient term and two directional lights, the first of them the key light:

- ``intensity``: every light and the ambient term x k or / k (brighter or dimmer, drawn per
  episode), k = 1.4, 2.0, 2.8, 4.0, 6.0 (a lux-like irradiance factor).
- ``direction``: the key light's direction turned by 15 l deg (l = level) towards a random
  side, kept pointing down.
- ``colour``: every light tinted by an RGB gain ``1 + d u`` with u a random unit direction
  orthogonal to grey (hue shift at constant mean), d = 0.1, 0.2, 0.3, 0.45, 0.6.
- ``shadows``: the key light casts shadows, lowered to an elevation of 60 - 6 l deg (longer
  shadows), the ambient term x 0.8, 0.6, 0.45, 0.3, 0.2 (darker shadows).

Background (LIBERO-Plus: table surface texture; table and wall theme; our scene has a floor,
no wall, so the floor stands for the wall):

- ``table``: the table's surface texture blended with a random colour pattern (stripes,
  checks or noise), blend weight 0.2 l.
- ``theme``: the same on the table and the floor together, one colour theme for both.

Applied at ``on_episode`` without a reconfigure: light colour, pose, shadow flag and ambient term,
and material textures set first and ``base_color`` last (a set texture hides ``base_color``). The
nominal values are recorded on the first episode of each scene (:func:`nominal`) and restored before
every change (:func:`restore_nominal`), so a perturbation sets absolute values and never accumulates
across resets. With
``render_backend="none"`` there is nothing to change and nothing is done.
"""

from __future__ import annotations

import math
import weakref
from typing import Any

import numpy as np
import sapien

from progal.envs.perturbations.camera import rotation_matrix
from progal.envs.perturbations.registry import Perturbation, register

TEXTURE_SIZE = 256


def _lights(env: Any) -> list[Any]:
    scene = env.unwrapped.scene.sub_scenes[0]
    kinds = (
        sapien.render.RenderDirectionalLightComponent,
        sapien.render.RenderPointLightComponent,
        sapien.render.RenderSpotLightComponent,
    )
    return [c for e in scene.entities for c in e.components if isinstance(c, kinds)]


def _can_render(env: Any) -> bool:
    return bool(getattr(env.unwrapped, "can_render", True)) and env.unwrapped.scene.can_render()


_NOMINAL: weakref.WeakKeyDictionary[Any, dict[str, Any]] = weakref.WeakKeyDictionary()
BACKGROUND_ACTORS: tuple[str, ...] = ("table", "ground")


def _record(env: Any) -> dict[str, Any]:
    """The scene's nominal lights and table/floor materials (textures downsampled to blend)."""
    base = env.unwrapped
    materials: dict[str, list[tuple[Any, Any, list[float], np.ndarray | None]]] = {}
    for name in BACKGROUND_ACTORS:
        materials[name] = []
        for m in _materials(getattr(base.table_scene, name)):
            tex = m.base_color_texture
            pixels = None
            if tex is not None:
                data = np.asarray(tex.download())
                step = max(1, data.shape[0] // TEXTURE_SIZE)
                pixels = data[::step, ::step][:TEXTURE_SIZE, :TEXTURE_SIZE, :3] / 255.0
            materials[name].append((m, tex, list(m.base_color), pixels))
    return {
        "ambient": np.array(base.scene.sub_scenes[0].render_system.ambient_light),
        "lights": [(c, np.array(c.color), c.entity_pose, bool(c.shadow)) for c in _lights(env)],
        "materials": materials,
    }


def nominal(env: Any) -> dict[str, Any]:
    """The nominal appearance of ``env``'s scene, recorded the first time it is asked for
    (a reconfigure makes a new scene, recorded anew)."""
    scene = env.unwrapped.scene
    if scene not in _NOMINAL:
        _NOMINAL[scene] = _record(env)
    return _NOMINAL[scene]


def restore_nominal(env: Any) -> None:
    """Put the nominal lights, ambient term and table/floor materials back.

    Every Light and Background perturbation calls it first. Code that swaps
    ``env.unwrapped.hooks`` between episodes of one env (the gallery, tests) calls it too, so
    that a previous episode's light or background does not carry over.
    """
    if not _can_render(env):
        return
    state = nominal(env)
    env.unwrapped.scene.sub_scenes[0].render_system.ambient_light = state["ambient"].tolist()
    for light, colour, pose, shadow in state["lights"]:
        light.color = colour.tolist()
        light.entity_pose = pose
        light.shadow = shadow
    for mats in state["materials"].values():
        for material, tex, base_colour, _ in mats:
            if tex is not None:
                material.base_color_texture = tex
            material.base_color = base_colour


class LightPerturbation(Perturbation):
    """Base: restore the nominal appearance, then :meth:`change` the lights."""

    dimension = "light"

    def on_episode(self, env: Any, rng: np.random.Generator) -> None:
        if not _can_render(env):
            return
        restore_nominal(env)
        render_system = env.unwrapped.scene.sub_scenes[0].render_system
        self.change(render_system, [item[0] for item in nominal(env)["lights"]], rng)

    def change(self, render_system: Any, lights: list[Any], rng: np.random.Generator) -> None:
        raise NotImplementedError


def light_direction(light: Any) -> np.ndarray:
    """A light's direction of travel (its local +x axis)."""
    return light.entity_pose.to_transformation_matrix()[:3, 0]


def _point_light(light: Any, direction: np.ndarray) -> None:
    light.entity_pose = sapien.Pose(
        light.entity_pose.p, sapien.math.shortest_rotation([1, 0, 0], direction)
    )


@register
class Intensity(LightPerturbation):
    sub = "intensity"
    description = "all lights and the ambient term brighter or dimmer"
    schedule = tuple({"factor": k} for k in (1.4, 2.0, 2.8, 4.0, 6.0))
    magnitude_format = "irradiance x or / {factor:g}"

    def change(self, render_system: Any, lights: list[Any], rng: np.random.Generator) -> None:
        gain = self.params["factor"] if rng.random() < 0.5 else 1.0 / self.params["factor"]
        render_system.ambient_light = (np.array(render_system.ambient_light) * gain).tolist()
        for light in lights:
            light.color = (np.array(light.color) * gain).tolist()
        self.applied = {"gain": gain}


@register
class Direction(LightPerturbation):
    sub = "direction"
    description = "the key light's direction turned towards a random side"
    schedule = tuple({"angle_deg": 15 * lv} for lv in range(1, 6))
    magnitude_format = "key light turned {angle_deg} deg"

    def change(self, render_system: Any, lights: list[Any], rng: np.random.Generator) -> None:
        d = light_direction(lights[0])
        angle = math.radians(self.params["angle_deg"])
        best = None
        for _ in range(32):  # the turned light must still point down (z < -0.2)
            axis = np.cross(d, rng.standard_normal(3))
            new = rotation_matrix(axis, angle) @ d
            if new[2] < -0.2:
                best = new
                break
            best = new if best is None or new[2] < best[2] else best
        _point_light(lights[0], best)
        self.applied = {"direction": best.tolist()}


@register
class Colour(LightPerturbation):
    sub = "colour"
    description = "lights tinted (hue shift at constant mean intensity)"
    schedule = tuple({"tint": d} for d in (0.1, 0.2, 0.3, 0.45, 0.6))
    magnitude_format = "RGB gain 1 + {tint:g} u, u orthogonal to grey"

    def change(self, render_system: Any, lights: list[Any], rng: np.random.Generator) -> None:
        u = rng.standard_normal(3)
        u -= u.mean()
        gain = 1.0 + self.params["tint"] * u / np.linalg.norm(u)
        render_system.ambient_light = (np.array(render_system.ambient_light) * gain).tolist()
        for light in lights:
            light.color = (np.array(light.color) * gain).tolist()
        self.applied = {"rgb_gain": gain.tolist()}


@register
class Shadows(LightPerturbation):
    sub = "shadows"
    description = "the key light casts shadows, lower and against a darker ambient term"
    schedule = tuple(
        {"elevation_deg": 60 - 6 * lv, "ambient": a}
        for lv, a in zip(range(1, 6), (0.8, 0.6, 0.45, 0.3, 0.2), strict=True)
    )
    magnitude_format = (
        "shadows on, key light at {elevation_deg} deg elevation, ambient x{ambient:g}"
    )

    def change(self, render_system: Any, lights: list[Any], rng: np.random.Generator) -> None:
        key = lights[0]
        d = light_direction(key)
        azimuth = math.atan2(d[1], d[0])
        elevation = math.radians(self.params["elevation_deg"])
        new = np.array(
            [
                math.cos(elevation) * math.cos(azimuth),
                math.cos(elevation) * math.sin(azimuth),
                -math.sin(elevation),
            ]
        )
        _point_light(key, new)
        key.shadow = True
        ambient = np.array(render_system.ambient_light) * self.params["ambient"]
        render_system.ambient_light = ambient.tolist()
        self.applied = {"direction": new.tolist()}


# ---- Background ---------------------------------------------------------------------------
def _materials(actor: Any) -> list[Any]:
    out = []
    for obj in actor._objs:
        body = obj.find_component_by_type(sapien.render.RenderBodyComponent)
        for shape in body.render_shapes:
            parts = shape.parts if hasattr(shape, "parts") else [shape]
            out += [p.material for p in parts]
    return out


def pattern(rng: np.random.Generator, size: int = TEXTURE_SIZE) -> np.ndarray:
    """A random colour pattern ``(size, size, 3)`` in [0, 1]: stripes, checks or noise."""
    a, b = rng.uniform(0.05, 0.95, 3), rng.uniform(0.05, 0.95, 3)
    kind = int(rng.integers(3))
    yy, xx = np.mgrid[0:size, 0:size] / size
    period = rng.uniform(0.05, 0.25)
    if kind == 0:
        angle = rng.uniform(0, math.pi)
        mask = (np.cos(angle) * xx + np.sin(angle) * yy) / period % 1.0 < 0.5
    elif kind == 1:
        mask = ((xx // period + yy // period) % 2).astype(bool)
    else:
        coarse = rng.random((8, 8))
        mask = np.kron(coarse, np.ones((size // 8, size // 8)))[:size, :size] > 0.5
    return np.where(mask[..., None], a, b)


class BackgroundPerturbation(Perturbation):
    """Base: blend each named actor's textures with one random pattern, weight 0.2 level."""

    dimension = "background"
    actors: tuple[str, ...] = ()

    def on_episode(self, env: Any, rng: np.random.Generator) -> None:
        if not _can_render(env):
            return
        restore_nominal(env)
        w = self.params["blend"]
        theme = pattern(rng)
        for name in self.actors:
            for material, tex, base_colour, pixels in nominal(env)["materials"][name]:
                if pixels is None:
                    colour = (1 - w) * np.array(base_colour[:3]) + w * theme.mean(axis=(0, 1))
                    material.base_color = [*colour.tolist(), base_colour[3]]
                    continue
                blended = (1 - w) * pixels + w * theme[: pixels.shape[0], : pixels.shape[1]]
                rgba = np.concatenate([blended, np.ones((*blended.shape[:2], 1))], axis=-1)
                material.base_color_texture = sapien.render.RenderTexture2D(
                    np.ascontiguousarray((rgba * 255).round().astype(np.uint8)),
                    "R8G8B8A8Unorm",
                    srgb=bool(tex.is_srgb),
                )
                material.base_color = base_colour  # textures first, base_color last
        self.applied = {"blend": w}


@register
class TableSurface(BackgroundPerturbation):
    sub = "table"
    description = "table surface texture/colour blended with a random pattern"
    actors = ("table",)
    schedule = tuple({"blend": round(0.2 * lv, 2)} for lv in range(1, 6))
    magnitude_format = "table texture {blend:.0%} replaced"


@register
class Theme(BackgroundPerturbation):
    sub = "theme"
    description = "table and floor (our wall) together in one random colour theme"
    actors = ("table", "ground")
    schedule = tuple({"blend": round(0.2 * lv, 2)} for lv in range(1, 6))
    magnitude_format = "table and floor textures {blend:.0%} replaced"
