"""The entity-node feature layout shared by the GSM (writer) and SACA's Embed_gnd (reader).

An entity node (paper section 3, "Grounded State Module"; supplement "Entity Memory Update")
holds appearance features, geometry and semantic descriptors and a confidence. As a vector:

=====================  ====  ===============================================================
slice                  size  content
=====================  ====  ===============================================================
category one-hot       5     the detector's label: block, mug, bottle, fruit, plate
colour                 4     perceived colour probabilities (mask hue, perception.attributes)
mean RGB               3     appearance, in [0, 1]
centroid               3     world-frame 3-D centre (m), bias-corrected (see lifting)
extent                 3     world-frame axis-aligned size of the lifted points (m)
yaw                    4     perceived grasp orientation (cos 4t, sin 4t) for blocks, (cos 2t,
                             sin 2t) for mugs, zeros otherwise (perception.attributes)
confidence             1     detector confidence (with noise)
=====================  ====  ===============================================================

Size (small/large) is a descriptor derived from the extent, not a separate slot.

Also the names of the detectors an entity node can come from (:data:`DETECTOR_KINDS`). This
module holds constants only and imports nothing but the vocabulary, so that the model configs
(:mod:`progal.models.configuration`, which the profile imports) read them without importing a
detector.
"""

from __future__ import annotations

from progal.envs.vocabulary import CATEGORIES, COLOURS, RECEPTACLES

#: The detectors the GSM can perceive through (:func:`progal.perception.detector_factory.
#: make_detector`; ``ProgalConfig.detector``).
DETECTOR_KINDS = ("learned", "oracle")

ENTITY_CATEGORIES: tuple[str, ...] = CATEGORIES + RECEPTACLES
SLICES: dict[str, slice] = {}
_start = 0
for _name, _size in (
    ("category", len(ENTITY_CATEGORIES)),
    ("colour", len(COLOURS)),
    ("rgb", 3),
    ("centroid", 3),
    ("extent", 3),
    ("yaw", 4),
    ("confidence", 1),
):
    SLICES[_name] = slice(_start, _start + _size)
    _start += _size
ENTITY_FEATURE_DIM = _start
# What the controller needs from the attended entity, passed through SACA's values verbatim.
GEOMETRY_SLICES = ("category", "centroid", "extent", "yaw")
GEOMETRY_DIM = sum(SLICES[k].stop - SLICES[k].start for k in GEOMETRY_SLICES)
