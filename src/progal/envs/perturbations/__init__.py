"""The LIBERO-Plus-style perturbation suite in ManiSkill (paper section 5.2).

Seven dimensions (:data:`DIMENSIONS`), each with named sub-dimensions and five levels with
stated physical magnitudes, in one registry (:data:`PERTURBATIONS`); a perturbation is named
``"dimension/sub:level"`` and made with :func:`make_perturbation`. The modules hold one
dimension each (``camera``, ``robot``, ``instruction`` for Language, ``appearance`` for Light
and Background, ``sensor``, ``layout``); importing this package registers them all.
"""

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
]
