"""The LIBERO-Plus-style perturbation suite in ManiSkill (paper section 5.2).

Seven dimensions (:data:`DIMENSIONS`), each with named sub-dimensions and five levels with
stated physical magnitudes, in one registry (:data:`PERTURBATIONS`); a perturbation is named
``"dimension/sub:level"`` and made with :func:`make_perturbation`. The modules hold one
dimension each (``camera``, ``robot``, ``instruction`` for Language, ``appearance`` for Light
and Background, ``sensor``, ``layout``); importing this package registers them all.

:func:`resolve_hooks` (what an env's ``perturbation=`` argument becomes) lives here, above the
registry and every dimension, rather than beside the hook protocol in :mod:`progal.envs.hooks`,
which the registry imports.
"""

from __future__ import annotations

from progal.envs.hooks import EpisodeHooks
from progal.envs.perturbations import (  # noqa: F401  (registration side effects)
    appearance,
    camera,
    instruction,
    layout,
    robot,
    sensor,
)
from progal.envs.perturbations.registry import (
    DIMENSIONS,
    LEVELS,
    PERTURBATIONS,
    Perturbation,
    PerturbationError,
    make_perturbation,
    perturbation_names,
    registry_rows,
)

__all__ = [
    "DIMENSIONS",
    "LEVELS",
    "PERTURBATIONS",
    "Perturbation",
    "PerturbationError",
    "make_perturbation",
    "perturbation_names",
    "registry_rows",
    "resolve_hooks",
]


def resolve_hooks(perturbation: str | EpisodeHooks | None) -> EpisodeHooks | None:
    """None -> None; a string -> :func:`make_perturbation` of it;
    an object with the four hook methods -> itself; anything else -> TypeError."""
    if perturbation is None:
        return None
    if isinstance(perturbation, str):
        return make_perturbation(perturbation)
    if isinstance(perturbation, EpisodeHooks):
        return perturbation
    raise TypeError(
        f"perturbation={perturbation!r}: give None, a name such as 'camera/viewpoint:3', or an "
        f"object with on_episode_spec, on_instruction, on_episode, on_obs and a name"
    )
