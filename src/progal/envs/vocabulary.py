"""The shared vocabulary: object attributes, words, and the symbolic sub-goal templates.

One module is the contract between the scenes (``progal.envs``), the instruction generator,
the Custom Ambiguity Benchmark, the Language perturbation and the planner pi_slow
(``progal.planning``): every attribute value, every training word and every held-out word is
defined here once.

Symbolic templates follow the paper (section 3, "Prospective Planner"; supplement,
"Symbolic Template Resolution"): ``grasp_green_mug``, ``place_on_blue_plate``. We extend the
grammar with an optional size and an optional spatial relation to a reference object, which
the Spatial suite needs: ``grasp_small_red_block``, ``grasp_block_left_of_green_mug``.

Held-out words (``HELD_OUT_*``) never appear in training instructions; the Language
perturbation and the planner's held-out accuracy are built from them.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

CATEGORIES: tuple[str, ...] = ("block", "mug", "bottle", "fruit")
COLOURS: tuple[str, ...] = ("red", "green", "blue", "yellow")
SIZES: tuple[str, ...] = ("small", "large")
RELATIONS: tuple[str, ...] = ("left_of", "right_of", "in_front_of", "behind")
RECEPTACLES: tuple[str, ...] = ("plate",)
ACTIONS: tuple[str, ...] = ("grasp", "place_on")

# Words seen in training instructions: attribute value -> surface forms.
TRAIN_CATEGORY_WORDS: dict[str, tuple[str, ...]] = {
    "block": ("block", "cube"),
    "mug": ("mug",),
    "bottle": ("bottle",),
    "fruit": ("fruit", "ball"),
}
TRAIN_COLOUR_WORDS: dict[str, tuple[str, ...]] = {c: (c,) for c in COLOURS}
TRAIN_SIZE_WORDS: dict[str, tuple[str, ...]] = {"small": ("small",), "large": ("large",)}
TRAIN_RELATION_WORDS: dict[str, tuple[str, ...]] = {
    "left_of": ("left of",),
    "right_of": ("right of",),
    "in_front_of": ("in front of",),
    "behind": ("behind",),
}
TRAIN_GRASP_VERBS: tuple[str, ...] = ("pick up", "grasp")
TRAIN_PLACE_VERBS: tuple[str, ...] = ("put", "place")

# Held-out words: synonyms never used in training (for the Language dimension).
HELD_OUT_CATEGORY_WORDS: dict[str, tuple[str, ...]] = {
    "block": ("brick", "box"),
    "mug": ("cup", "coffee cup"),
    "bottle": ("flask", "water bottle"),
    "fruit": ("apple", "orange"),
}
HELD_OUT_COLOUR_WORDS: dict[str, tuple[str, ...]] = {
    "red": ("crimson", "scarlet"),
    "green": ("emerald", "lime"),
    "blue": ("navy", "azure"),
    "yellow": ("golden", "amber"),
}
HELD_OUT_SIZE_WORDS: dict[str, tuple[str, ...]] = {
    "small": ("tiny", "little"),
    "large": ("big", "huge"),
}
HELD_OUT_RELATION_WORDS: dict[str, tuple[str, ...]] = {
    "left_of": ("to the left of", "on the left side of"),
    "right_of": ("to the right of", "on the right side of"),
    "in_front_of": ("closer to the robot than", "just in front of"),
    "behind": ("farther from the robot than", "in back of"),
}
HELD_OUT_GRASP_VERBS: tuple[str, ...] = ("grab", "lift", "take")
HELD_OUT_PLACE_VERBS: tuple[str, ...] = ("set", "drop", "move")


@dataclass(frozen=True, order=True)
class ObjectSpec:
    """What an object is, as the symbolic level sees it (no pose)."""

    category: str
    colour: str
    size: str

    def __post_init__(self) -> None:
        for field, value, allowed in (
            ("category", self.category, CATEGORIES + RECEPTACLES),
            ("colour", self.colour, COLOURS),
            ("size", self.size, SIZES),
        ):
            if value not in allowed:
                raise ValueError(f"unknown {field} {value!r}: valid are {', '.join(allowed)}")

    @property
    def name(self) -> str:
        return f"{self.size}_{self.colour}_{self.category}"


@dataclass(frozen=True)
class SubGoal:
    """One symbolic sub-goal s_t: an action and an attribute filter over entities.

    ``colour``/``size`` are None when the instruction does not name them; ``relation`` and
    ``ref`` (the reference object's filter) select by a spatial relation (Spatial suite).
    """

    action: str
    category: str
    colour: str | None = None
    size: str | None = None
    relation: str | None = None
    ref: SubGoal | None = None

    def __post_init__(self) -> None:
        if self.action not in ACTIONS:
            raise ValueError(f"unknown action {self.action!r}: valid are {', '.join(ACTIONS)}")
        if self.category not in CATEGORIES + RECEPTACLES:
            raise ValueError(f"unknown category {self.category!r}")
        if self.colour is not None and self.colour not in COLOURS:
            raise ValueError(f"unknown colour {self.colour!r}")
        if self.size is not None and self.size not in SIZES:
            raise ValueError(f"unknown size {self.size!r}")
        if (self.relation is None) != (self.ref is None):
            raise ValueError("a relation needs a reference object and vice versa")
        if self.relation is not None and self.relation not in RELATIONS:
            raise ValueError(f"unknown relation {self.relation!r}: valid are {RELATIONS}")

    @property
    def template(self) -> str:
        """The paper's symbolic template, e.g. ``grasp_green_mug``, ``place_on_blue_plate``."""
        parts = [self.action, *_filter_words(self)]
        if self.relation is not None and self.ref is not None:
            parts += [self.relation, *_filter_words(self.ref)]
        return "_".join(parts)

    def matches(self, obj: ObjectSpec) -> bool:
        """Gamma(s_t) membership on attributes only (the relation is checked on geometry)."""
        return (
            obj.category == self.category
            and (self.colour is None or obj.colour == self.colour)
            and (self.size is None or obj.size == self.size)
        )


def _filter_words(g: SubGoal) -> list[str]:
    return [w for w in (g.size, g.colour, g.category) if w is not None]


_ATTR = (
    rf"(?:({'|'.join(SIZES)})_)?(?:({'|'.join(COLOURS)})_)?({'|'.join(CATEGORIES + RECEPTACLES)})"
)
_TEMPLATE_RE = re.compile(rf"^({'|'.join(ACTIONS)})_{_ATTR}(?:_({'|'.join(RELATIONS)})_{_ATTR})?$")


def parse_template(template: str) -> SubGoal:
    """Inverse of :attr:`SubGoal.template`; raise ValueError on anything else."""
    m = _TEMPLATE_RE.match(template)
    if not m:
        raise ValueError(f"not a symbolic template: {template!r}")
    action, size, colour, category, relation, rsize, rcolour, rcategory = m.groups()
    ref = SubGoal("grasp", rcategory, rcolour, rsize) if relation else None
    return SubGoal(action, category, colour, size, relation, ref)
