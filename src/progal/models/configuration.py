"""Typed configs of ProGAL and its ablation variants, and the variant registry (SPEC section 4).

``VARIANTS`` maps a variant name to a factory of its :class:`ProgalConfig`; tests parametrize
over it, so a new entry (``no_gsm``, ``cond_L``, ``base_vla``, ...) is covered unasked. A
variant that needs a different network class names it in ``ProgalConfig.policy`` and registers
that class in :data:`progal.models.modeling.POLICIES`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from progal.config import ConfigError
from progal.perception.features import ENTITY_FEATURE_DIM

QUERY_SOURCES = ("template", "instruction")


@dataclass(frozen=True)
class ProgalConfig:
    """Sizes and switches of pi_slow -> GSM -> SACA -> pi_fast with the GAC loss.

    ``d`` is the SACA/entity embedding width: the paper uses 1024 (supplement, hyperparameter
    table); 128 here so that training fits a 2-core CPU. ``tau``, ``gac_weight`` follow the
    paper (0.07, 0.1). ``q_dim`` is the proprio q_t: TCP position (3), TCP quaternion (4),
    the two finger joint positions (2) -> 9 by default; the trainer must give
    the same layout. ``chunk`` is K, the number of future actions pi_fast predicts.
    """

    name: str = "progal"
    policy: str = "progal"
    d: int = 128
    hidden: int = 256
    entity_dim: int = ENTITY_FEATURE_DIM
    q_dim: int = 9
    action_dim: int = 7
    chunk: int = 8
    tau: float = 0.07
    gac_weight: float = 0.1
    marginal_negatives: bool = True
    query_from: str = "template"
    instruction_dim: int = 384
    fast_gets_language: bool = False
    use_obs_features: bool = False
    obs_dim: int = 0

    def __post_init__(self) -> None:
        for key in ("d", "hidden", "entity_dim", "q_dim", "action_dim", "chunk"):
            if getattr(self, key) <= 0:
                raise ConfigError(f"ProgalConfig.{key}={getattr(self, key)!r} must be positive")
        if not self.tau > 0:
            raise ConfigError(f"ProgalConfig.tau={self.tau!r} must be > 0")
        if self.gac_weight < 0:
            raise ConfigError(f"ProgalConfig.gac_weight={self.gac_weight!r} must be >= 0")
        if self.query_from not in QUERY_SOURCES:
            raise ConfigError(
                f"ProgalConfig.query_from={self.query_from!r}: choose one of {QUERY_SOURCES}"
            )
        if self.use_obs_features != (self.obs_dim > 0):
            raise ConfigError(
                f"ProgalConfig.use_obs_features={self.use_obs_features!r} needs obs_dim > 0 "
                f"and vice versa (obs_dim={self.obs_dim!r})"
            )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class MonolithicConfig:
    """Sizes of a monolithic image policy: the Base VLA and Base OFT baselines.

    One network reads patch tokens, instruction tokens and proprio (no grounding step);
    ``policy`` picks the head: ``base_vla`` (7 x 256 bins, cross-entropy, one step) or
    ``base_oft`` (a continuous chunk of ``chunk`` actions, L1, FiLM).
    """

    name: str = "base_vla"
    policy: str = "base_vla"
    image_size: int = 64
    proprio_dim: int = 9
    dim: int = 128
    heads: int = 4
    layers: int = 3
    chunk: int = 8

    def __post_init__(self) -> None:
        if self.policy not in ("base_vla", "base_oft"):
            raise ConfigError(f"MonolithicConfig.policy={self.policy!r}: base_vla or base_oft")
        if self.dim % self.heads:
            raise ConfigError(f"MonolithicConfig.dim={self.dim} is not divisible by heads")
        if self.image_size % 16:
            raise ConfigError(
                f"MonolithicConfig.image_size={self.image_size} must be a multiple of 16"
            )
        if self.chunk < 1:
            raise ConfigError(f"MonolithicConfig.chunk={self.chunk!r} must be >= 1")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


VariantConfig = ProgalConfig | MonolithicConfig

#: The config class of each policy name, for rebuilding a checkpoint from its stored config.
CONFIG_CLASSES: dict[str, type] = {
    "progal": ProgalConfig,
    "base_vla": MonolithicConfig,
    "base_oft": MonolithicConfig,
}


def config_from_dict(data: dict[str, Any]) -> VariantConfig:
    policy = data.get("policy", "progal")
    if policy not in CONFIG_CLASSES:
        raise ConfigError(f"unknown policy {policy!r}: choose one of {', '.join(CONFIG_CLASSES)}")
    return CONFIG_CLASSES[policy](**data)


VARIANTS: dict[str, Callable[[], VariantConfig]] = {
    "progal": lambda: ProgalConfig(),
    "no_gac": lambda: ProgalConfig(name="no_gac", gac_weight=0.0),
    "no_slow": lambda: ProgalConfig(name="no_slow", query_from="instruction"),
    "lang_to_fast": lambda: ProgalConfig(name="lang_to_fast", fast_gets_language=True),
    "base_vla": lambda: MonolithicConfig(name="base_vla", policy="base_vla", chunk=1),
    "base_oft": lambda: MonolithicConfig(name="base_oft", policy="base_oft"),
}


def variant_config(name: str, **overrides: Any) -> VariantConfig:
    """The config of variant ``name`` with ``overrides`` applied (validated again)."""
    if name not in VARIANTS:
        raise ConfigError(f"unknown variant {name!r}: choose one of {', '.join(VARIANTS)}")
    return dataclasses.replace(VARIANTS[name](), **overrides)
