"""Typed configs of ProGAL and its ablation variants, and the variant registry (paper section 5.3).

``VARIANTS`` maps a variant name to a factory of its :class:`ProgalConfig`; tests parametrize
over it, so a new entry (``no_gsm``, ``cond_L``, ``base_vla``, ...) is covered unasked. A
variant that needs a different network class names it in ``ProgalConfig.policy`` and registers
that class in :data:`progal.models.modeling.POLICIES`.

Plain dataclasses, no torch: the profile (:mod:`progal.config`) imports this registry to check
its variant names, so this module imports only the floor (:mod:`progal.errors`) and perception's
constants (:mod:`progal.perception.features`), never :mod:`progal.config` or a detector.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from progal.errors import ConfigError
from progal.perception.features import DETECTOR_KINDS, ENTITY_FEATURE_DIM

QUERY_SOURCES = ("template", "instruction", "instruction_phase")
#: Phase slots of ``no_slow_phase``'s query (sub-goal index from gripper events, clipped): the
#: longest task here has 4 sub-goals (Long: two pick-and-place pairs).
PHASES = 4
#: What SACA's keys and values come from: GSM entity nodes, or image patch tokens (``no_gsm``).
KEY_SOURCES = ("entities", "patches")
#: pi_fast's conditioning vector: the verified g_t (SACA), or, for the fig:success_LI
#: ablations, the instruction embedding L (``cond_L``) or Embed_sym(s_t) (``cond_s``).
FAST_CONDITIONS = ("g", "instruction", "template")
#: The [CLARIFY] gate at evaluation (:mod:`progal.evaluation.clarify`).
CLARIFY_GATES = ("calibrated", "entropy")
#: Where image patch tokens come from (:mod:`progal.models.vision`).
ENCODERS = ("backbone", "scratch")
#: What a monolithic baseline's scene tokens are: one per GSM entity (the object-token
#: baselines, VIMA / VIOLA style) or the backbone's image patches (the pixel stand-ins).
SCENES = ("entities", "patches")


@dataclass(frozen=True)
class ProgalConfig:
    """Sizes and switches of pi_slow -> GSM -> SACA -> pi_fast with the GAC loss.

    ``d`` is the SACA/entity embedding width: the paper uses 1024 (supplement, hyperparameter
    table); 128 here so that training fits a 2-core CPU. ``tau``, ``gac_weight`` follow the
    paper (0.07, 0.1). ``q_dim`` is the proprio q_t: TCP position (3), TCP quaternion (4),
    the two finger joint positions (2) -> 9 by default; the trainer must give
    the same layout. ``chunk`` is K, the number of future actions pi_fast predicts.

    Ablation switches (defaults = the full model; an ablation changes only what it names):
    ``query_from`` (``no_slow``: Q = Embed_sym(L); ``no_slow_phase``: Q = Embed_sym(L, phase)
    with the phase index counted from gripper events, no parsing), ``gac_weight`` (``no_gac``: 0),
    ``fast_gets_language`` (``lang_to_fast``), ``key_source`` (``no_gsm``: SACA over
    ``image_size``-px patch tokens), ``fast_condition`` with ``use_obs_features``/``obs_dim``
    (``cond_L``/``cond_s``/``cond_g``: O_t is a DeepSets encoding of the GSM entity set, width
    ``obs_dim``), ``clarify_gate`` (``entropy_only``: the gate thresholds H_t alone).
    ``reference_hop`` (on in the full model; :class:`progal.models.modeling.ReferenceHop`):
    the entity keys carry each entity's offset from the template's reference entity, found by
    a first attention over E_t; it only acts where SACA reads GSM entities.
    ``detector``: what the GSM perceives through (:func:`progal.perception.detector_factory.
    make_detector`): ``learned`` (RGB-D pixels through the pretrained backbone; every main row)
    or ``oracle`` (the simulator's segmentation; the labelled "oracle perception" rows).
    ``fast_geometry``: pi_fast also reads the attended entity's centroid minus TCP, extent and
    yaw error (fixed functions of (g_t, q_t), :class:`progal.models.modeling.FastPolicy`); off
    for cond_L / cond_s / cond_g, which must take identical inputs but the conditioning vector.
    ``encoder`` / ``token_dim``: where ``no_gsm``'s patch tokens come from, as for the image
    baselines (:class:`MonolithicConfig`): the frozen pretrained backbone, or a conv stem
    trained from scratch (checkpoints made before the backbone existed).
    ``query_norm``: LayerNorm on SACA's queries (both hops) before the scaled dot product, so
    the attention's sharpness no longer depends on how the query embedding is parameterised
    (the ``*_qnorm`` controls; :class:`progal.models.modeling.ProgalModel`).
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
    relational_keys: bool = False  # entity-graph messages before the keys (opt-in, see docstring)
    reference_hop: bool = True  # keys see each entity's offset from s_t's reference (see modeling)
    fast_gets_language: bool = False
    use_obs_features: bool = False
    obs_dim: int = 0
    key_source: str = "entities"
    image_size: int = 64
    fast_condition: str = "g"
    clarify_gate: str = "calibrated"
    detector: str = "learned"
    fast_geometry: bool = True
    encoder: str = "backbone"
    token_dim: int = 81
    query_norm: bool = False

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
        for key, choices in (
            ("key_source", KEY_SOURCES),
            ("fast_condition", FAST_CONDITIONS),
            ("clarify_gate", CLARIFY_GATES),
            ("detector", DETECTOR_KINDS),
            ("encoder", ENCODERS),
        ):
            if getattr(self, key) not in choices:
                raise ConfigError(
                    f"ProgalConfig.{key}={getattr(self, key)!r}: choose one of {choices}"
                )
        if self.image_size <= 0 or self.image_size % 16:
            raise ConfigError(
                f"ProgalConfig.image_size={self.image_size!r} must be a positive multiple of 16"
            )
        if not self.has_saca and self.gac_weight != 0:
            raise ConfigError(
                f"ProgalConfig.gac_weight={self.gac_weight!r} needs SACA, which "
                f"fast_condition={self.fast_condition!r} removes: set gac_weight=0"
            )
        if self.key_source == "patches" and (not self.has_saca or self.use_obs_features):
            raise ConfigError(
                f"ProgalConfig.key_source={self.key_source!r} (no GSM) cannot be combined with "
                f"fast_condition={self.fast_condition!r} or use_obs_features="
                f"{self.use_obs_features!r}, which read SACA or the GSM entities"
            )
        if self.fast_gets_language and self.fast_condition == "instruction":
            raise ConfigError(
                f"ProgalConfig.fast_gets_language={self.fast_gets_language!r} repeats "
                f"fast_condition={self.fast_condition!r}: pi_fast already reads L"
            )

    @property
    def has_saca(self) -> bool:
        """Whether SACA (and so g_t, H_t and L_GAC) exists: pi_fast conditions on g_t."""
        return self.fast_condition == "g"

    @property
    def uses_reference_hop(self) -> bool:
        """Whether SACA binds the template's reference entity first (GSM entity keys only)."""
        return self.reference_hop and self.has_saca and self.key_source == "entities"

    @property
    def input_keys(self) -> tuple[str, ...]:
        """The training-array keys this variant reads (``progal.training.data.policy_inputs``)."""
        image = "tokens" if self.encoder == "backbone" else "rgb"
        scene = (image,) if self.key_source == "patches" else ("entity_feats", "entity_mask")
        keys = (*scene, "q", "actions", "template_tokens", "instruction_emb", "positive")
        if self.query_from == "instruction_phase":
            keys = (*keys, "phase")
        return (*keys, "positive_uv") if self.key_source == "patches" else keys

    @property
    def input_renames(self) -> dict[str, str]:
        """Array key -> batch key where the network names an input otherwise: none."""
        return {}

    @property
    def width(self) -> int:
        """The network's width on the sweep's width axis: the SACA/entity width ``d``."""
        return self.d

    @property
    def sweep_axes(self) -> tuple[str, ...]:
        """The axes besides lr that a sweep varies (:func:`progal.training.sweep.axes`):
        none; width and chunk hold their registered values."""
        return ()

    def point_overrides(self, width: int, chunk: int, dropout: float = 0.0) -> dict[str, Any]:
        """The config overrides of a sweep grid point of this width, chunk and dropout: none,
        as none is swept for the full model and its ablations (:attr:`sweep_axes`)."""
        return {}

    @property
    def of_full_model(self) -> bool:
        """Whether this is the full model or one of its ablations: such a variant, if not
        swept itself, trains at the full model's selected point, and has an ablation curve
        (:mod:`progal.training.sweep`)."""
        return True

    @property
    def agent(self) -> str:
        """The test-time agent that runs this variant (``progal.evaluation.agents.AGENTS``):
        pi_slow -> GSM -> SACA -> pi_fast."""
        return "progal"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class MonolithicConfig:
    """Sizes of a monolithic policy: the Base VLA and Base OFT baselines (no planner, no
    template, no verification, no scheduler, no phase, no label of the target).

    One transformer fuses scene tokens, instruction tokens, a proprio token and action
    queries, token to token. ``scene`` picks the scene tokens:

    - ``entities`` (``base_vla``, ``base_oft``, ``base_oft_oracle``): one token per entity of
      the GSM's set E_t, perceived through ``detector`` (the same learned detector, lifting
      and memory ProGAL's GSM uses; ``oracle`` for the control), each token its 23 entity
      features (class, colour, mean RGB, centroid, extent, yaw, confidence) plus, for *every*
      entity, the fixed relative features ProGAL's pi_fast reads for its attended one
      (centroid minus TCP, extent, yaw error: :func:`progal.models.geometry.relative_geometry`).
      No positional embedding on entities, order shuffled in training: a set.
    - ``patches`` (``base_vla_pixels``, ``base_oft_pixels``): the frozen pretrained backbone's
      8 x 8 patch tokens (``encoder="backbone"``, ``token_dim`` wide) or a conv stem trained
      from scratch (``encoder="scratch"``, older checkpoints); ``keypoints`` adds a
      spatial-softmax token to the latter, ``oracle_maps`` appends the oracle detector's pooled
      class masks and depth to every patch (``base_oft_pixels_oracle``).

    ``policy`` picks the head: ``base_vla`` (OpenVLA-style: 7 x 256 bins, cross-entropy, for
    each of ``chunk`` actions) or ``base_oft`` (OFT-style: a continuous chunk of ``chunk``
    actions decoded in parallel, L1, FiLM language conditioning of the scene tokens).
    ``mask_padding``: the loss skips a chunk's steps past the end of the active sub-goal (the
    arrays pad them with a hold action that is never executed, since a chunk stops at its first
    gripper event: :func:`progal.evaluation.rollout.executable`).
    ``dropout``: residual dropout in every transformer block, in training (a sweep axis: the
    Base VLA's validation loss rose after 1500 steps at 0 while its training loss fell).
    ``group_by_length`` (entity scenes): length-grouped training batches (Hugging Face's
    ``group_by_length``; :meth:`progal.models.baselines._Monolithic.batch_lengths`): a step's
    cost grows with its batch's largest entity set and longest instruction (16 and about 28,
    against means of 7.2 and 15.3), and grouping cuts a step by about a third
    (``scripts/diagnostics/train_bench_build.py``). Off by default, so a checkpoint written
    before the field existed reads as trained without it; the registered object-token
    baselines set it.
    """

    name: str = "base_vla"
    policy: str = "base_vla"
    image_size: int = 64
    proprio_dim: int = 9
    dim: int = 64  # the sweep's base point; a profile's sweep may select another
    heads: int = 4
    layers: int = 3
    mlp_ratio: int = 4
    chunk: int = 8
    keypoints: bool = False
    encoder: str = "backbone"
    token_dim: int = 81
    oracle_maps: bool = False
    scene: str = "entities"
    detector: str = "learned"
    entity_dim: int = ENTITY_FEATURE_DIM
    mask_padding: bool = True
    dropout: float = 0.0
    group_by_length: bool = False

    def __post_init__(self) -> None:
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"MonolithicConfig.dropout={self.dropout!r}: a rate in [0, 1)")
        if self.scene not in SCENES:
            raise ConfigError(f"MonolithicConfig.scene={self.scene!r}: choose one of {SCENES}")
        if self.detector not in DETECTOR_KINDS:
            raise ConfigError(
                f"MonolithicConfig.detector={self.detector!r}: choose one of {DETECTOR_KINDS}"
            )
        if self.scene == "patches" and self.detector != "learned":
            raise ConfigError(
                f"MonolithicConfig.detector={self.detector!r} needs scene='entities' (the pixel "
                "stand-ins read no detector; oracle_maps is their oracle control)"
            )
        if self.scene == "entities" and (self.oracle_maps or self.keypoints):
            raise ConfigError(
                "MonolithicConfig.oracle_maps / keypoints are options of scene='patches'"
            )
        if self.encoder not in ENCODERS:
            raise ConfigError(
                f"MonolithicConfig.encoder={self.encoder!r}: choose one of {ENCODERS}"
            )
        if self.encoder == "backbone" and self.keypoints:
            raise ConfigError(
                "MonolithicConfig.keypoints=True is a token of the from-scratch encoder: set "
                "encoder='scratch' or keypoints=False"
            )
        if self.oracle_maps and self.encoder != "backbone":
            raise ConfigError("MonolithicConfig.oracle_maps=True needs encoder='backbone'")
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
        if self.group_by_length and self.scene != "entities":
            raise ConfigError(
                "MonolithicConfig.group_by_length=True groups rows by their entity count: "
                "it needs scene='entities'"
            )

    @property
    def input_keys(self) -> tuple[str, ...]:
        """The training-array keys this baseline reads (``progal.training.data.policy_inputs``):
        the scene (E_t, or the frame's backbone tokens or pixels), q_t, the instruction's index,
        the actions, for ``oracle_maps`` the oracle's pooled maps, and for ``mask_padding`` the
        number of each chunk's steps inside the active sub-goal."""
        if self.scene == "entities":
            scene: tuple[str, ...] = ("entity_feats", "entity_mask")
        else:
            scene = ("tokens" if self.encoder == "backbone" else "rgb",)
        extra = ("oracle_maps",) if self.oracle_maps else ()
        valid = ("action_valid",) if self.mask_padding else ()
        return (*scene, "q", "instr_id", "actions", *extra, *valid)

    @property
    def input_renames(self) -> dict[str, str]:
        """Array key -> batch key where the network names an input otherwise: q_t is the
        baselines' ``proprio``."""
        return {"q": "proprio"}

    @property
    def width(self) -> int:
        """The network's width on the sweep's width axis: the transformer width ``dim``."""
        return self.dim

    @property
    def sweep_axes(self) -> tuple[str, ...]:
        """The axes besides lr that a sweep varies (:func:`progal.training.sweep.axes`): the
        width, the residual dropout, and for the Base VLA the chunk (1 is OpenVLA's own)."""
        return ("width", "chunk", "dropout") if self.policy == "base_vla" else ("width", "dropout")

    def point_overrides(self, width: int, chunk: int, dropout: float = 0.0) -> dict[str, Any]:
        """The config overrides of a sweep grid point of this width, chunk and dropout."""
        return {"dim": width, "chunk": chunk, "dropout": dropout}

    @property
    def of_full_model(self) -> bool:
        """Whether this is the full model or one of its ablations: a baseline is neither."""
        return False

    @property
    def agent(self) -> str:
        """The test-time agent that runs this variant (``progal.evaluation.agents.AGENTS``):
        the scene (E_t or the frame), instruction tokens and q_t straight into the network."""
        return "monolithic"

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
    """Rebuild a stored config. A ProGAL config stored before the ``detector`` field existed
    was trained and evaluated through the oracle detector (the only one there was), so it
    rebuilds as ``detector="oracle"``, never as the learned default."""
    policy = data.get("policy", "progal")
    if policy not in CONFIG_CLASSES:
        raise ConfigError(f"unknown policy {policy!r}: choose one of {', '.join(CONFIG_CLASSES)}")
    if CONFIG_CLASSES[policy] is ProgalConfig and "detector" not in data:
        data = {**data, "detector": "oracle"}
    if "encoder" not in data:  # stored before the pretrained backbone: the conv stem
        data = {**data, "encoder": "scratch"}
    if CONFIG_CLASSES[policy] is MonolithicConfig and "scene" not in data:
        # stored before the object-token baselines: a pixel stand-in, trained on unmasked chunks
        data = {**data, "scene": "patches", "mask_padding": False}
    return CONFIG_CLASSES[policy](**data)


def detector_of(cfg: VariantConfig) -> str:
    """The detector whose training arrays ``cfg`` trains on (the pixel stand-ins read the
    frames of the default, learned-detector arrays)."""
    return cfg.detector


#: O_t for the fig:success_LI variants: a DeepSets encoding of E_t of this width.
#: The fig:success_LI variants share every input but the conditioning vector: O_t and q_t,
#: and no relative-geometry features (which exist only for g_t).
OBS_FEATURES: dict[str, Any] = {"use_obs_features": True, "obs_dim": 64, "fast_geometry": False}

#: The pixel stand-ins' scene: the backbone's patch tokens, trained on unmasked chunks as
#: before the object-token baselines existed.
PIXELS: dict[str, Any] = {"scene": "patches", "mask_padding": False}

VARIANTS: dict[str, Callable[[], VariantConfig]] = {
    "progal": lambda: ProgalConfig(),
    "no_gac": lambda: ProgalConfig(name="no_gac", gac_weight=0.0),
    "no_slow": lambda: ProgalConfig(name="no_slow", query_from="instruction"),
    "no_slow_phase": lambda: ProgalConfig(name="no_slow_phase", query_from="instruction_phase"),
    "lang_to_fast": lambda: ProgalConfig(name="lang_to_fast", fast_gets_language=True),
    "no_gsm": lambda: ProgalConfig(name="no_gsm", key_source="patches"),
    "cond_L": lambda: ProgalConfig(
        name="cond_L", fast_condition="instruction", gac_weight=0.0, **OBS_FEATURES
    ),
    "cond_s": lambda: ProgalConfig(
        name="cond_s", fast_condition="template", gac_weight=0.0, **OBS_FEATURES
    ),
    "cond_g": lambda: ProgalConfig(name="cond_g", **OBS_FEATURES),
    "entropy_only": lambda: ProgalConfig(name="entropy_only", clarify_gate="entropy"),
    "progal_oracle": lambda: ProgalConfig(name="progal_oracle", detector="oracle"),
    "progal_graph": lambda: ProgalConfig(name="progal_graph", relational_keys=True),
    "progal_qnorm": lambda: ProgalConfig(name="progal_qnorm", query_norm=True),
    "no_slow_qnorm": lambda: ProgalConfig(
        name="no_slow_qnorm", query_from="instruction", query_norm=True
    ),
    "base_vla": lambda: MonolithicConfig(
        name="base_vla", policy="base_vla", chunk=1, group_by_length=True
    ),
    "base_oft": lambda: MonolithicConfig(name="base_oft", policy="base_oft", group_by_length=True),
    "base_oft_oracle": lambda: MonolithicConfig(
        name="base_oft_oracle", policy="base_oft", detector="oracle", group_by_length=True
    ),
    # the pixel stand-ins (patch tokens of the frozen backbone), trained in the paper profile
    "base_vla_pixels": lambda: MonolithicConfig(
        name="base_vla_pixels", policy="base_vla", chunk=1, **PIXELS
    ),
    "base_oft_pixels": lambda: MonolithicConfig(
        name="base_oft_pixels", policy="base_oft", **PIXELS
    ),
    "base_oft_pixels_oracle": lambda: MonolithicConfig(
        name="base_oft_pixels_oracle", policy="base_oft", oracle_maps=True, **PIXELS
    ),
}


#: Variants that evaluate another variant's trained network (their difference is an
#: evaluation-time setting): they train nothing and roll out that variant's checkpoint.
SHARED_NETWORK: dict[str, str] = {"entropy_only": "progal"}


def trained_as(variant: str) -> str:
    """The variant whose checkpoint ``variant`` uses."""
    return SHARED_NETWORK.get(variant, variant)


#: Variants that are not tuned on their own and train with another variant's selected
#: hyperparameters (:func:`progal.training.sweep.selected`): the image baselines' control
#: differs from Base OFT in its input only (``oracle_maps``), so it takes Base OFT's learning
#: rate, steps and width, and differs from it in exactly what its name says.
TUNED_AS: dict[str, str] = {
    "base_oft_oracle": "base_oft",
    "base_oft_pixels_oracle": "base_oft_pixels",
}


def tuned_as(variant: str) -> str:
    """The variant whose sweep selection ``variant`` trains with when it is not swept itself:
    :data:`TUNED_AS`, else the full model for every variant of it, else itself."""
    if variant in TUNED_AS:
        return TUNED_AS[variant]
    return "progal" if variant_config(variant).of_full_model else variant


@dataclass(frozen=True)
class VariantInfo:
    """What a variant changes against the full model, and the paper's row it stands for."""

    changes: str
    paper_row: str


#: One entry per VARIANTS key (tests check the two agree); ``progal variants`` prints them.
VARIANT_INFO: dict[str, VariantInfo] = {
    "progal": VariantInfo(
        "nothing: pi_slow -> GSM -> SACA (a reference hop first for spatial templates) -> "
        "pi_fast(g_t, q_t), L_action + 0.1 L_GAC, calibrated clarify gate",
        "ProGAL-VLA (Ours), every table",
    ),
    "no_gac": VariantInfo(
        "lambda = 0: trained with L_action only",
        "Table tab:cab-ambiguity / tab:core: ProGAL (w/o L_GAC)",
    ),
    "no_slow": VariantInfo(
        "Q = Embed_sym(L) from the instruction embedding instead of Embed_sym(s_t); no planner "
        "at test time (nothing refuses, nothing schedules); the reference hop's gate is "
        "predicted from L (trained on the demos' sub-goals) instead of read from s_t",
        "Ablation 'ProGAL-VLA without pi_slow' (section Ablation Studies)",
    ),
    "no_slow_phase": VariantInfo(
        "no_slow plus the sub-goal phase index (counted from gripper events, no parsing) in "
        "the query: Q = Embed_sym(L, phase); separates sequencing from lexical grounding",
        "none (a control for the no_slow row)",
    ),
    "lang_to_fast": VariantInfo(
        "pi_fast also reads the instruction embedding L (the bottleneck is opened)",
        "Table tab:core: ProGAL (L -> pi_fast)",
    ),
    "no_gsm": VariantInfo(
        "SACA keys/values from image patch tokens (no GSM graph or memory, no entity "
        "geometry for pi_fast); GAC positive = the patch holding e+'s projected centroid",
        "Ablation 'ProGAL-VLA without GSM' (section Ablation Studies)",
    ),
    "cond_L": VariantInfo(
        "no SACA: pi_fast(L, O_t, q_t) with O_t a DeepSets encoding of the GSM entities; no GAC",
        "Figure fig:success_LI: conditioned on L",
    ),
    "cond_s": VariantInfo(
        "no SACA: pi_fast(Embed_sym(s_t), O_t, q_t), O_t as cond_L; no GAC",
        "Figure fig:success_LI: conditioned on s_t",
    ),
    "cond_g": VariantInfo(
        "pi_fast(g_t, O_t, q_t): the full model plus the O_t entity-set features, without the "
        "relative-geometry features (cond_L / cond_s have none)",
        "Figure fig:success_LI: conditioned on g_t",
    ),
    "entropy_only": VariantInfo(
        "the full model's trained network (its checkpoint; trains nothing); the clarify gate "
        "thresholds H_t alone (no calibration)",
        "Table tab:cab-ambiguity: ProGAL (entropy-only)",
    ),
    "progal_oracle": VariantInfo(
        "the GSM perceives through the oracle detector (the simulator's instance segmentation "
        "and id table) instead of the learned one: a control, reported as 'oracle perception'",
        "none (a control: the paper's GSM uses pretrained detectors)",
    ),
    "progal_graph": VariantInfo(
        "the GSM graph's edges: one round of entity-to-entity messages before SACA's keys "
        "(relational_keys); the control that decides whether the default keeps them off",
        "none (a design control; the paper's GSM is 'a 3D entity-centric graph')",
    ),
    "progal_qnorm": VariantInfo(
        "SACA's queries (both hops) LayerNormed before the dot product: attention sharpness "
        "independent of the query embedding's parameterisation (query_norm)",
        "none (a control: is the no_slow collapse the missing planner or the query's scale?)",
    ),
    "no_slow_qnorm": VariantInfo(
        "no_slow on progal_qnorm: Q = LayerNorm(Embed_sym(L)); differs from progal_qnorm in "
        "query_from only",
        "none (a control for the no_slow row, beside progal_qnorm)",
    ),
    "base_vla": VariantInfo(
        "monolithic object-token VLA with an OpenVLA-style head: one transformer over the GSM's "
        "entity tokens (each with its geometry relative to the gripper), the instruction's "
        "tokens and q_t; 7 x 256 action bins (no planner, no verification, no target label)",
        "Base VLA (OpenVLA) rows of every table: object-token VLA (OpenVLA-style head)",
    ),
    "base_oft": VariantInfo(
        "as base_vla with an OFT-style head: FiLM language conditioning of the entity tokens and "
        "a continuous action chunk decoded in parallel, L1",
        "Table tab:libero-robustness: OpenVLA-OFT+: object-token VLA (OFT-style head)",
    ),
    "base_oft_oracle": VariantInfo(
        "base_oft on the oracle detector's entities (the simulator's segmentation): Base OFT "
        "under the oracle perception of progal_oracle",
        "none (a control: OFT against ProGAL at equal, oracle perception)",
    ),
    "base_vla_pixels": VariantInfo(
        "base_vla reading the frozen backbone's 8 x 8 patch tokens instead of entity tokens "
        "(the pixel stand-in of the earlier results)",
        "none (the pixel stand-in for Base VLA; paper profile only)",
    ),
    "base_oft_pixels": VariantInfo(
        "base_oft reading the frozen backbone's 8 x 8 patch tokens instead of entity tokens",
        "none (the pixel stand-in for Base OFT; paper profile only)",
    ),
    "base_oft_pixels_oracle": VariantInfo(
        "base_oft_pixels with the oracle detector's class masks and depth appended to every "
        "patch token",
        "none (the pixel stand-ins' oracle control; paper profile only)",
    ),
}


#: The reference each variant is compared with field by field: the full model, or for the
#: image baselines' control the Base OFT it extends.
REFERENCE: dict[str, str] = {
    "base_oft_oracle": "base_oft",
    "base_vla": "base_oft",
    "base_vla_pixels": "base_vla",
    "base_oft_pixels": "base_oft",
    "base_oft_pixels_oracle": "base_oft_pixels",
    "no_slow_qnorm": "progal_qnorm",
}

#: The config fields each variant may change against its reference (tests check the diff is
#: exactly this set, so an ablation that changes two things fails the suite). cond_L / cond_s
#: lose SACA, and with it L_GAC (gac_weight 0 is forced: no attention to contrast).
ALLOWED_DIFFERENCES: dict[str, frozenset[str]] = {
    "progal": frozenset(),
    "no_gac": frozenset({"gac_weight"}),
    "no_slow": frozenset({"query_from"}),
    "no_slow_phase": frozenset({"query_from"}),
    "lang_to_fast": frozenset({"fast_gets_language"}),
    "no_gsm": frozenset({"key_source"}),
    "cond_g": frozenset({"use_obs_features", "obs_dim", "fast_geometry"}),
    "cond_s": frozenset(
        {"use_obs_features", "obs_dim", "fast_geometry", "fast_condition", "gac_weight"}
    ),
    "cond_L": frozenset(
        {"use_obs_features", "obs_dim", "fast_geometry", "fast_condition", "gac_weight"}
    ),
    "entropy_only": frozenset({"clarify_gate"}),
    "progal_oracle": frozenset({"detector"}),
    "progal_graph": frozenset({"relational_keys"}),
    "progal_qnorm": frozenset({"query_norm"}),
    "no_slow_qnorm": frozenset({"query_from"}),
    "base_oft": frozenset(),  # its own reference: a different policy class
    "base_vla": frozenset({"policy", "chunk"}),
    "base_oft_oracle": frozenset({"detector"}),
    # patch scenes have no entity count to group batches by (group_by_length needs entities)
    "base_vla_pixels": frozenset({"scene", "mask_padding", "group_by_length"}),
    "base_oft_pixels": frozenset({"scene", "mask_padding", "group_by_length"}),
    "base_oft_pixels_oracle": frozenset({"oracle_maps"}),
}


def reference_of(name: str) -> str:
    """The variant ``name`` is compared against: :data:`REFERENCE`, else ``progal`` (Base OFT
    is its own reference)."""
    return REFERENCE.get(name, "base_oft" if name == "base_oft" else "progal")


def config_diff(name: str) -> dict[str, tuple[Any, Any]]:
    """Field -> (reference value, variant value) for every field variant ``name`` changes
    against its reference (:func:`reference_of`); the name itself excluded."""
    ref = variant_config(reference_of(name))
    cfg = variant_config(name)
    if type(ref) is not type(cfg):
        raise ConfigError(f"{name} and its reference have different config classes")
    a, b = ref.to_dict(), cfg.to_dict()
    return {k: (a[k], b[k]) for k in a if k != "name" and a[k] != b[k]}


def config_diff_text(name: str) -> str:
    """:func:`config_diff` as one line, ``field: old -> new; ...`` (``-`` for none)."""
    diff = config_diff(name)
    return "; ".join(f"{k}: {a!r} -> {b!r}" for k, (a, b) in diff.items()) or "-"


def variant_config(name: str, **overrides: Any) -> VariantConfig:
    """The config of variant ``name`` with ``overrides`` applied (validated again)."""
    if name not in VARIANTS:
        raise ConfigError(f"unknown variant {name!r}: choose one of {', '.join(VARIANTS)}")
    return dataclasses.replace(VARIANTS[name](), **overrides)
