"""Which variant goes through which evaluation: one table, read by the workflow and the notebooks.

Each entry is an evaluation command (``progal eval``, ``cab-eval``, ``language-ignorance``,
``retrieval``, ``latency``) and the variants the paper's tables built from it compare. The
workflow (:file:`workflow/rules/evaluate.smk`) runs every entry for the variants of the profile
that appear in it; a variant the profile does not train is skipped (the notebooks then say the
row is missing rather than inventing it). Oracle-perception controls are run beside the rows
they control and labelled as such by the notebooks.

=====================  ====================================  ===================================
evaluation             paper tables / figures                variants (when the profile has them)
=====================  ====================================  ===================================
``perturbations``      tab:libero-robustness, breakdown,     the ProGAL stack and the image
                       failure modes, fig:libero_robustness  baselines, with both oracle controls
``camera_recalibrated`` tab:libero-robustness's labelled     the variants whose GSM lifts
                       Camera mode (true calibration)        detections with a calibration
``cab``                tab:cab-ambiguity, fig:risk_coverage  ProGAL, w/o L_GAC, entropy-only,
                                                             Base VLA (action-token entropy)
``language_ignorance`` tab:core (LI), fig:success_LI         every policy whose Lambda the
                                                             paper discusses
``retrieval``          tab:core (R@k)                        the variants with SACA over entities
                                                             and Base VLA (attention mass)
``latency``            tab:latency                           ProGAL and the image baselines
=====================  ====================================  ===================================

Every entry but ``retrieval`` and ``latency`` reads the evaluation block (``--final``): the
workflow is the final evaluation. Retrieval scores validation frames (the GSM's alignment is
a property of the trained network, measured apart from the final rollouts) and latency times
validation episodes.
"""

from __future__ import annotations

from collections.abc import Iterable

from progal.config import ConfigError

EVALUATIONS: dict[str, tuple[str, ...]] = {
    "perturbations": (
        "progal",
        "base_vla",
        "base_oft",
        "progal_oracle",
        "base_oft_oracle",
        # the pixel stand-ins (paper profile)
        "base_vla_pixels",
        "base_oft_pixels",
        "base_oft_pixels_oracle",
    ),
    "cab": ("progal", "no_gac", "entropy_only", "base_vla"),
    "language_ignorance": (
        "progal",
        "no_gac",
        "lang_to_fast",
        "no_slow",
        "cond_L",
        "cond_s",
        "cond_g",
        "base_vla",
        "base_oft",
    ),
    "camera_recalibrated": ("progal", "progal_oracle"),
    "retrieval": ("progal", "no_gac", "lang_to_fast", "no_slow", "base_vla"),
    "latency": ("progal", "base_vla", "base_oft"),
}

#: Variants only the paper profile trains (the pixel stand-ins): a table lists them only where
#: their rows exist (:func:`progal.reporting.robustness.compared_variants`).
EXTRA: frozenset[str] = frozenset({"base_vla_pixels", "base_oft_pixels", "base_oft_pixels_oracle"})

#: Evaluations run once per training seed (the others once per variant, on seed 0's network).
PER_SEED: frozenset[str] = frozenset({"cab", "language_ignorance"})


def evaluated(kind: str, variants: Iterable[str]) -> list[str]:
    """The variants of ``variants`` (a profile's) that evaluation ``kind`` runs, in the
    table's order."""
    if kind not in EVALUATIONS:
        raise ConfigError(f"evaluation {kind!r}: choose one of {tuple(EVALUATIONS)}")
    have = set(variants)
    return [v for v in EVALUATIONS[kind] if v in have]
