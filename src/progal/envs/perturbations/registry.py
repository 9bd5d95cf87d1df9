"""The perturbation registry: seven dimensions, their sub-dimensions, five levels each.

A perturbation is named ``"dimension/sub:level"`` (``"camera/viewpoint:3"``); the registry maps
``"dimension/sub"`` to a :class:`Perturbation` subclass whose class attributes state the
physical magnitude of every level. :func:`make_perturbation` parses a name and returns an
instance, which the ProGAL envs take as ``gym.make(..., perturbation=p)`` and call through four
hooks (the base env decides when):

- ``on_episode_spec(spec, rng) -> spec``: before the scene is built (Layout).
- ``on_episode(env, rng)``: at the end of ``_initialize_episode`` (Camera, Light, Background,
  Robot init; per-reset changes without a reconfigure, as ManiSkill 3 allows).
- ``on_obs(env, obs, rng) -> obs``: on every observation (Sensor noise, joint drift/jitter).
- ``on_instruction(text, rng) -> text``: once per episode (Language).

``rng`` is a ``numpy.random.Generator`` the env seeds from the episode seed, so a perturbed
episode replays exactly. A perturbation keeps what it drew for the current episode in
``applied`` (for logs and tests) and never writes its own name or level into anything the
policy reads (LIBERO-Plus leaked perturbation metadata into the prompt).

Models are never told the perturbed calibration: ``policy_camera_params()`` stays nominal.
``recalibrated=True`` (Camera dimension only) marks the evaluation mode in which the GSM gets
the true calibration; evaluation reads :attr:`Perturbation.recalibrated`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from progal.envs.hooks import IdentityHooks
from progal.errors import UserError

N_LEVELS = 5
LEVELS: tuple[int, ...] = tuple(range(1, N_LEVELS + 1))
# The seven dimensions, in the order of the paper's robustness table (LIBERO-Plus's order).
DIMENSIONS: tuple[str, ...] = (
    "camera",
    "robot",
    "language",
    "light",
    "background",
    "sensor",
    "layout",
)


class PerturbationError(UserError, ValueError):
    """An unknown perturbation name or level; the message lists the valid ones (a user's
    mistake: ``progal`` prints it as one line and exits 2)."""


class Perturbation(IdentityHooks):
    """One sub-dimension at one level. Subclasses set the class attributes and override the
    hooks of :class:`~progal.envs.hooks.IdentityHooks` that their dimension changes.

    ``params`` holds the level's parameters (physical units named in their keys, e.g.
    ``azimuth_deg``); ``magnitude`` formats them for ``progal perturbations list``.
    """

    dimension: ClassVar[str]
    sub: ClassVar[str]
    description: ClassVar[str]
    # One parameter mapping per level (index 0 = level 1).
    schedule: ClassVar[tuple[Mapping[str, Any], ...]]
    # str.format template over a level's params, e.g. "azimuth +-{azimuth_deg} deg".
    magnitude_format: ClassVar[str]
    key: ClassVar[str]  # "dimension/sub", set by :func:`register`

    def __init__(self, level: int, *, recalibrated: bool = False) -> None:
        if level not in LEVELS:
            raise PerturbationError(
                f"level {level!r} of {self.key!r} is not valid: levels are "
                f"{', '.join(map(str, LEVELS))}"
            )
        if recalibrated and self.dimension != "camera":
            raise PerturbationError(
                f"recalibrated=True is a mode of the camera dimension only, not of {self.key!r}"
            )
        self.level = level
        self.recalibrated = recalibrated
        self.params: Mapping[str, Any] = self.schedule[level - 1]
        self.applied: dict[str, Any] = {}

    # ---- identity ---------------------------------------------------------------------
    @property
    def name(self) -> str:
        return f"{self.key}:{self.level}"

    @classmethod
    def magnitude(cls, level: int) -> str:
        return cls.magnitude_format.format(**cls.schedule[level - 1])

    def __repr__(self) -> str:
        mode = ", recalibrated" if self.recalibrated else ""
        return f"<Perturbation {self.name}{mode}: {self.magnitude(self.level)}>"


PERTURBATIONS: dict[str, type[Perturbation]] = {}


def register(cls: type[Perturbation]) -> type[Perturbation]:
    """Class decorator: add a sub-dimension to :data:`PERTURBATIONS` after checking it."""
    cls.key = f"{cls.dimension}/{cls.sub}"
    if cls.dimension not in DIMENSIONS:
        raise ValueError(f"{cls.__name__}: unknown dimension {cls.dimension!r}")
    if cls.key in PERTURBATIONS:
        raise ValueError(f"perturbation {cls.key!r} registered twice")
    if len(cls.schedule) != N_LEVELS:
        raise ValueError(f"{cls.key}: {len(cls.schedule)} levels, need {N_LEVELS}")
    for level in LEVELS:
        cls.magnitude(level)  # every level's parameters fill the template
    PERTURBATIONS[cls.key] = cls
    return cls


def ordered() -> list[type[Perturbation]]:
    """The registered sub-dimensions, dimension by dimension in :data:`DIMENSIONS` order."""
    return sorted(PERTURBATIONS.values(), key=lambda cls: DIMENSIONS.index(cls.dimension))


def perturbation_names() -> list[str]:
    """Every valid ``dimension/sub:level`` name, in :func:`ordered` order."""
    return [f"{cls.key}:{level}" for cls in ordered() for level in LEVELS]


def make_perturbation(name: str, *, recalibrated: bool = False) -> Perturbation:
    """Parse ``"dimension/sub:level"`` and return the perturbation, or raise with the valid ones."""
    key, sep, level_text = str(name).partition(":")
    if key not in PERTURBATIONS:
        raise PerturbationError(
            f"unknown perturbation {name!r}: names are 'dimension/sub:level' with "
            f"dimension/sub one of {', '.join(c.key for c in ordered())} and level one of "
            f"{', '.join(map(str, LEVELS))}"
        )
    if not sep or not level_text.strip().isdigit():
        raise PerturbationError(
            f"perturbation {name!r} has no level: write {key}:LEVEL with LEVEL one of "
            f"{', '.join(map(str, LEVELS))}"
        )
    return PERTURBATIONS[key](int(level_text), recalibrated=recalibrated)


def registry_rows() -> list[dict[str, Any]]:
    """One row per sub-dimension and level (``progal perturbations list``)."""
    return [
        {
            "name": f"{cls.key}:{level}",
            "dimension": cls.dimension,
            "sub": cls.sub,
            "level": level,
            "magnitude": cls.magnitude(level),
            "changes": cls.description,
        }
        for cls in ordered()
        for level in LEVELS
    ]
