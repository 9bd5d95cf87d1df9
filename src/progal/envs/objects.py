"""Object geometry from primitives: block, mug, bottle, fruit, and coloured plates.

Everything physical about an :class:`~progal.envs.vocabulary.ObjectSpec` is here once: its
shapes, footprint, resting height, grasp height and colour. The episode sampler
(:mod:`progal.envs.episode`) uses the footprints to place objects without overlap, the scene
(:mod:`progal.envs.tasks`) builds the actors from :func:`build_object`, and the expert
(:mod:`progal.envs.expert`) grasps at :attr:`Geometry.grasp_z`.

Sizes were chosen for the Panda gripper (8 cm maximum opening) and for the camera: a small object
covers >= 100 pixels of a 128 x 128 frame (``results/figures/suite_*.png``). The paper used LIBERO's
meshed household objects; primitives are our departure (paper/departures.md). A mug is one actor: a
cylinder body plus a box handle along the mug's local +x, so its instance mask is one segmentation
id. SAPIEN cylinders lie along +x, so they are rotated by (0, pi/2, 0) to stand up. Fruit get
angular damping (:data:`FRUIT_ANGULAR_DAMPING`) because PhysX has no rolling resistance and a
released sphere would otherwise roll off its plate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from progal.envs.vocabulary import CATEGORIES, COLOURS, SIZES, ObjectSpec

# Linear RGBA colours; distinct under the default lighting, and distinct from the wooden table.
RGBA: dict[str, tuple[float, float, float, float]] = {
    "red": (0.85, 0.10, 0.10, 1.0),
    "green": (0.10, 0.70, 0.15, 1.0),
    "blue": (0.10, 0.25, 0.90, 1.0),
    "yellow": (0.95, 0.80, 0.05, 1.0),
}
PLATE_RADIUS = 0.07
PLATE_THICKNESS = 0.01
# Plates are lighter than the objects so that an object on a plate stays visible.
PLATE_TINT = 0.45
# Rolling resistance for spheres (1/s); a departure from free rolling, stated in the doc.
FRUIT_ANGULAR_DAMPING = 4.0


@dataclass(frozen=True)
class Geometry:
    """The physical description of one (category, size).

    ``dims``: block (half size,), mug (radius, height, handle length), bottle (radius, height),
    fruit (radius,), plate (radius, thickness). ``footprint``: the radius of a disc that
    covers the object seen from above, plus nothing else (the sampler adds clearance).
    ``rest_z``: the height of the actor's origin when it stands on the table (z = 0).
    ``grasp_z``: the height above the object's bottom at which the gripper's TCP closes.
    """

    category: str
    size: str
    dims: tuple[float, ...]
    footprint: float
    rest_z: float
    grasp_z: float
    height: float


def geometry(spec: ObjectSpec) -> Geometry:
    """The :class:`Geometry` of an object or a plate."""
    large = spec.size == "large"
    c = spec.category
    if c == "block":
        h = 0.025 if large else 0.02
        return Geometry(c, spec.size, (h,), h * math.sqrt(2), h, h, 2 * h)
    if c == "mug":
        r, height, handle = (0.03, 0.075, 0.022) if large else (0.024, 0.06, 0.018)
        return Geometry(
            c, spec.size, (r, height, handle), r + handle, height / 2, 0.55 * height, height
        )
    if c == "bottle":
        r, height = (0.024, 0.13) if large else (0.019, 0.10)
        return Geometry(c, spec.size, (r, height), r, height / 2, 0.65 * height, height)
    if c == "fruit":
        r = 0.03 if large else 0.025
        return Geometry(c, spec.size, (r,), r, r, r, 2 * r)
    if c == "plate":
        return Geometry(
            c,
            spec.size,
            (PLATE_RADIUS, PLATE_THICKNESS),
            PLATE_RADIUS,
            PLATE_THICKNESS / 2,
            PLATE_THICKNESS,
            PLATE_THICKNESS,
        )
    raise ValueError(f"no geometry for category {c!r}")


def grasp_offset(spec: ObjectSpec) -> np.ndarray:
    """From the actor's origin to the point where the TCP grasps it (world z up)."""
    geo = geometry(spec)
    return np.array([0.0, 0.0, geo.grasp_z - geo.rest_z])


def grasp_yaw(spec: ObjectSpec, yaw: float) -> float | None:
    """The gripper yaw (world z, radians) that grasps this object, or None when any yaw does.

    Blocks: the nearest face pair (yaw modulo pi/2). Mugs: fingers close across the body,
    perpendicular to the handle (the handle lies along the mug's +x; the Panda's fingers close
    along the hand's y axis, so the hand's yaw equals the mug's yaw modulo pi). Bottles and
    fruit are round: None. This is the "grasp yaw" a learned policy needs as an input
    (without yaw alignment the expert itself drops to 8/10 mugs).
    """
    if spec.category == "block":
        return _wrap(yaw, math.pi / 2)
    if spec.category == "mug":
        return _wrap(yaw, math.pi)
    return None


def _wrap(angle: float, period: float) -> float:
    """``angle`` modulo ``period``, in [-period/2, period/2)."""
    return (angle + period / 2) % period - period / 2


def build_object(scene, spec: ObjectSpec, name: str, parked_xyz: tuple[float, float, float]):
    """Build the ManiSkill actor for ``spec`` (dynamic objects; plates are kinematic)."""
    import sapien

    geo = geometry(spec)
    rgba = RGBA[spec.colour]
    builder = scene.create_actor_builder()
    up = sapien.Pose(q=_euler_to_quat(0.0, math.pi / 2, 0.0))  # cylinders along +x -> up
    if spec.category == "plate":
        rgba = (*(PLATE_TINT + (1 - PLATE_TINT) * v for v in rgba[:3]), 1.0)
        mat = sapien.render.RenderMaterial(base_color=rgba, roughness=0.7)
        r, t = geo.dims
        builder.add_cylinder_collision(up, radius=r, half_length=t / 2)
        builder.add_cylinder_visual(up, radius=r, half_length=t / 2, material=mat)
    else:
        mat = sapien.render.RenderMaterial(base_color=rgba, roughness=0.5, metallic=0.0)
        physical = sapien.physx.PhysxMaterial(1.5, 1.2, 0.0)
        if spec.category == "block":
            (h,) = geo.dims
            builder.add_box_collision(half_size=[h] * 3, material=physical, density=400)
            builder.add_box_visual(half_size=[h] * 3, material=mat)
        elif spec.category == "mug":
            r, height, handle = geo.dims
            builder.add_cylinder_collision(up, r, height / 2, material=physical, density=300)
            builder.add_cylinder_visual(up, r, height / 2, material=mat)
            hs = [handle / 2, 0.005, 0.3 * height]
            hp = sapien.Pose(p=[r + handle / 2 - 0.002, 0, 0.05 * height])
            builder.add_box_collision(hp, half_size=hs, material=physical, density=300)
            builder.add_box_visual(hp, half_size=hs, material=mat)
        elif spec.category == "bottle":
            r, height = geo.dims
            builder.add_cylinder_collision(up, r, height / 2, material=physical, density=250)
            builder.add_cylinder_visual(up, r, height / 2, material=mat)
        elif spec.category == "fruit":
            (r,) = geo.dims
            builder.add_sphere_collision(radius=r, material=physical, density=300)
            builder.add_sphere_visual(radius=r, material=mat)
    builder.initial_pose = sapien.Pose(p=list(parked_xyz))
    if spec.category == "plate":
        return builder.build_kinematic(name=name)
    actor = builder.build(name=name)
    if spec.category == "fruit":
        # PhysX has no rolling resistance: a sphere released with any spin rolls off a plate.
        for body in actor._bodies:
            body.set_angular_damping(FRUIT_ANGULAR_DAMPING)
    return actor


def _euler_to_quat(roll: float, pitch: float, yaw: float) -> list[float]:
    """XYZ Euler angles -> wxyz quaternion (SAPIEN's convention)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def yaw_quat(yaw: float) -> list[float]:
    """A wxyz quaternion for a rotation by ``yaw`` about world z."""
    return _euler_to_quat(0.0, 0.0, yaw)


def quat_yaw(q: np.ndarray) -> float:
    """The yaw (rotation about z) of a wxyz quaternion."""
    w, x, y, z = (float(v) for v in q)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


ALL_OBJECT_SPECS: tuple[ObjectSpec, ...] = tuple(
    ObjectSpec(c, col, s) for c in CATEGORIES for col in COLOURS for s in SIZES
)
PLATE_SPECS: tuple[ObjectSpec, ...] = tuple(ObjectSpec("plate", col, "large") for col in COLOURS)
