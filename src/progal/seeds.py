"""The seed protocol: disjoint blocks of scene seeds, and who may read each.

A scene (layout, instruction, perturbation draw) is a function of its seed, so blocks of seeds
are the splits of this benchmark:

=====================  ===========================  =========================================
block                  seeds                        read by
=====================  ===========================  =========================================
demonstrations         [0, 1,000,000)               the expert's demos (training, pretraining)
retired                [1,000,000, 2,000,000)       nothing any more (below)
validation             [2,000,000, 3,000,000)       every design choice, sweep, budget, gate
evaluation             [3,000,000, 4,000,000)       the final evaluation only (``final=True``)
=====================  ===========================  =========================================

The retired block was the evaluation block of the first development runs; it served
development too (the SACA reference hop and the training budget were chosen on runs over it),
so it can no longer give unbiased final numbers and is refused (paper/departures.md, "Seed
protocol"). :func:`check_scene_seeds` is called by every path that resets a scene for a
policy or the expert: demos, rollouts, the sweep, the detector evaluation; a test proves that no
training, sweep or selection path reaches the evaluation block.

The module sits on the floor of the import layers (it imports only :mod:`progal.errors`), since
every layer resets scenes: demos (envs), the detector evaluation (perception), the sweep
(training), rollouts (evaluation) and the theory checks.
"""

from __future__ import annotations

from collections.abc import Iterable

from progal.errors import ConfigError

BLOCK = 1_000_000
DEMO_SEED_BASE = 0
RETIRED_SEED_BASE = 1_000_000
VALIDATION_SEED_BASE = 2_000_000
EVAL_SEED_BASE = 3_000_000
BLOCKS: dict[str, int] = {
    "demos": DEMO_SEED_BASE,
    "retired": RETIRED_SEED_BASE,
    "validation": VALIDATION_SEED_BASE,
    "evaluation": EVAL_SEED_BASE,
}
#: The split names a rollout may ask for.
SPLITS = ("validation", "evaluation")


class SeedBlockError(ConfigError):
    """A scene seed outside the block its caller may read."""


def block_of(seed: int) -> str:
    for name, base in BLOCKS.items():
        if base <= seed < base + BLOCK:
            return name
    raise SeedBlockError(f"seed {seed} lies in no seed block (0 .. {4 * BLOCK - 1})")


def split_base(split: str) -> int:
    """The first seed of a rollout split (``validation`` or ``evaluation``)."""
    if split not in SPLITS:
        raise ConfigError(f"split={split!r}: choose one of {SPLITS}")
    return BLOCKS[split]


def check_scene_seeds(seeds: Iterable[int], allowed: str, *, final: bool = False) -> None:
    """Raise unless every seed lies in block ``allowed``; the evaluation block also needs
    ``final=True`` (the final evaluation's own call)."""
    for s in seeds:
        block = block_of(int(s))
        if block != allowed:
            raise SeedBlockError(
                f"seed {s} lies in the {block} block, but this path reads the {allowed} block "
                f"only (progal.seeds)"
            )
        if block == "evaluation" and not final:
            raise SeedBlockError(
                f"seed {s} lies in the evaluation block, which only the final evaluation reads: "
                f"use the validation split for development, tuning and selection"
            )
        if block == "retired":
            raise SeedBlockError(
                f"seed {s} lies in the retired block (the old evaluation seeds, which served "
                f"development): it gives no final numbers; use validation or evaluation"
            )
