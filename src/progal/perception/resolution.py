"""Template resolution Gamma(s_t) over the GSM's entities (supplement, "Symbolic Template
Resolution").

Gamma(s_t) is the set of entities whose perceived attributes match the template's: the
detector's category, the perceived colour (argmax of the colour probabilities) and the
perceived size (:func:`progal.perception.gsm.entity_size`), each only where the template names
it. A relation template (``grasp_block_left_of_green_mug``) also needs the entity to stand in
that relation to the reference, decided on the lifted 3-D centroids with the same geometric
definition as the ground truth (:func:`progal.envs.episode.relation_holds`). The reference is
itself resolved by the same rule.

When several entities match, the supplement takes the most confident one (argmax of the
detector confidence). That is what :func:`resolve` returns as ``index``; ``candidates`` keeps
the whole set, so that a caller can see the ambiguity.

CAB audit point: the supplement's rule always picks one entity, while the
Custom Ambiguity Benchmark wants a clarify whenever two or more match. The two cannot both be
the model's behaviour on an ambiguous instruction. Our full model's rule: the entropy clarify
gate (on SACA's H_t, calibrated on validation) decides first; only when it does not fire is
the template resolved, by this argmax-confidence rule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from progal.envs.episode import relation_holds
from progal.envs.vocabulary import SubGoal
from progal.perception.features import SLICES
from progal.perception.gsm import entity_category, entity_colour, entity_size


@dataclass(frozen=True)
class Resolution:
    """``index``: the chosen entity row (None: nothing matches); ``candidates``: all matches."""

    index: int | None
    candidates: tuple[int, ...]

    @property
    def ambiguous(self) -> bool:
        return len(self.candidates) > 1


def _attribute_matches(goal: SubGoal, feats: np.ndarray, rows: list[int]) -> list[int]:
    return [
        i
        for i in rows
        if entity_category(feats[i]) == goal.category
        and (goal.colour is None or entity_colour(feats[i]) == goal.colour)
        and (goal.size is None or entity_size(feats[i]) == goal.size)
    ]


def _most_confident(feats: np.ndarray, rows: list[int]) -> int | None:
    if not rows:
        return None
    conf = feats[rows, SLICES["confidence"].start]
    return rows[int(np.argmax(conf))]  # the first of equals: deterministic


def resolve(goal: SubGoal, feats: np.ndarray, mask: np.ndarray | None = None) -> Resolution:
    """Gamma(s_t) over entity rows ``feats`` (N, 19) (``mask``: valid rows of a padded array)."""
    feats = np.asarray(feats)
    rows = [i for i in range(len(feats)) if mask is None or bool(mask[i])]
    hits = _attribute_matches(goal, feats, rows)
    if goal.relation is not None and goal.ref is not None:
        ref = _most_confident(feats, _attribute_matches(goal.ref, feats, rows))
        if ref is None:
            return Resolution(None, ())
        ref_xy = feats[ref, SLICES["centroid"]][:2]
        hits = [
            i
            for i in hits
            if i != ref and relation_holds(goal.relation, feats[i, SLICES["centroid"]][:2], ref_xy)
        ]
    return Resolution(_most_confident(feats, hits), tuple(hits))
