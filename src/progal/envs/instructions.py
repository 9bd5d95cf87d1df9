"""The instruction generator: sub-goals -> English, with a swappable lexicon.

:func:`realise_instruction` turns the symbolic sub-goals of an episode into one instruction.
Text is made from the sub-goals only (never from the scene or any metadata), so an
instruction cannot carry perturbation names, suite names or templates: LIBERO-Plus's known
bug of leaking perturbation metadata into the prompt cannot happen here, and
:func:`check_instruction` asserts it.

The lexicon is a parameter: :data:`TRAIN_LEXICON` uses only the training words of
:mod:`progal.envs.vocabulary` (every training instruction); :data:`HELD_OUT_LEXICON` uses only
the held-out synonyms, for the Language perturbation and the planner's held-out accuracy.
A perturbation may also build a mixed :class:`Lexicon` (``dataclasses.replace``).

Grammar (one of each is drawn with the episode's rng)::

    single   := GRASP the OBJ and PLACE it on the PLATE | PLACE the OBJ on the PLATE
    long     := single ", then " single | single " and then " single
    OBJ      := [SIZE] [COLOUR] CATEGORY [RELATION the REF]
    PLATE    := [COLOUR] plate
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from progal.envs import vocabulary as V
from progal.envs.vocabulary import SubGoal


@dataclass(frozen=True)
class Lexicon:
    """Surface forms for every attribute value, relation and verb."""

    categories: dict[str, tuple[str, ...]]
    colours: dict[str, tuple[str, ...]]
    sizes: dict[str, tuple[str, ...]]
    relations: dict[str, tuple[str, ...]]
    grasp_verbs: tuple[str, ...]
    place_verbs: tuple[str, ...]
    receptacles: dict[str, tuple[str, ...]]

    def words(self) -> set[str]:
        """Every word this lexicon can emit (for vocabulary checks)."""
        forms: list[str] = [*self.grasp_verbs, *self.place_verbs]
        for table in (self.categories, self.colours, self.sizes, self.relations, self.receptacles):
            forms += [f for fs in table.values() for f in fs]
        return {w for f in forms for w in f.split()}


TRAIN_LEXICON = Lexicon(
    V.TRAIN_CATEGORY_WORDS,
    V.TRAIN_COLOUR_WORDS,
    V.TRAIN_SIZE_WORDS,
    V.TRAIN_RELATION_WORDS,
    V.TRAIN_GRASP_VERBS,
    V.TRAIN_PLACE_VERBS,
    {"plate": ("plate",)},
)
HELD_OUT_LEXICON = Lexicon(
    V.HELD_OUT_CATEGORY_WORDS,
    V.HELD_OUT_COLOUR_WORDS,
    V.HELD_OUT_SIZE_WORDS,
    V.HELD_OUT_RELATION_WORDS,
    V.HELD_OUT_GRASP_VERBS,
    V.HELD_OUT_PLACE_VERBS,
    {"plate": ("plate",)},
)
# The grammar's own words (articles, conjunctions), shared by both lexicons.
FUNCTION_WORDS: frozenset[str] = frozenset({"the", "and", "it", "on", "then"})

# Words that must never appear in an instruction: the perturbation dimensions and their
# sub-dimensions, suite and bookkeeping names.
METADATA_WORDS: frozenset[str] = frozenset(
    {
        "camera",
        "viewpoint",
        "fov",
        "zoom",
        "azimuth",
        "elevation",
        "init",
        "joint",
        "drift",
        "jitter",
        "language",
        "light",
        "lighting",
        "background",
        "texture",
        "sensor",
        "noise",
        "blur",
        "fog",
        "depth",
        "layout",
        "distractor",
        "perturbation",
        "perturbed",
        "level",
        "severity",
        "suite",
        "spatial",
        "goal",
        "long",
        "seed",
        "episode",
        "template",
        "libero",
        "maniskill",
        "simple",
        "relational",
    }
)


def _choice(rng: np.random.Generator, options: tuple[str, ...]) -> str:
    return options[int(rng.integers(len(options)))]


def describe(goal: SubGoal, rng: np.random.Generator, lex: Lexicon) -> str:
    """The noun phrase for a sub-goal's filter, e.g. ``small red mug left of the bottle``."""
    words = []
    if goal.size is not None:
        words.append(_choice(rng, lex.sizes[goal.size]))
    if goal.colour is not None:
        words.append(_choice(rng, lex.colours[goal.colour]))
    table = lex.receptacles if goal.category in lex.receptacles else lex.categories
    words.append(_choice(rng, table[goal.category]))
    if goal.relation is not None and goal.ref is not None:
        words += [_choice(rng, lex.relations[goal.relation]), "the", describe(goal.ref, rng, lex)]
    return " ".join(words)


def _pick_and_place(grasp: SubGoal, place: SubGoal, rng: np.random.Generator, lex: Lexicon) -> str:
    obj, plate = describe(grasp, rng, lex), describe(place, rng, lex)
    if rng.random() < 0.5:
        g, p = _choice(rng, lex.grasp_verbs), _choice(rng, lex.place_verbs)
        return f"{g} the {obj} and {p} it on the {plate}"
    return f"{_choice(rng, lex.place_verbs)} the {obj} on the {plate}"


def realise_instruction(
    subgoals: list[SubGoal] | tuple[SubGoal, ...],
    instruction_type: str,
    rng: np.random.Generator,
    lexicon: Lexicon = TRAIN_LEXICON,
) -> str:
    """One instruction for (grasp, place_on) pairs of sub-goals, in order.

    ``instruction_type`` is checked against the sub-goals (a spatial instruction needs a
    relation; a simple one names no plate colour) rather than changing the wording.
    """
    if len(subgoals) % 2 or not subgoals:
        raise ValueError(f"need (grasp, place_on) pairs, got {[g.template for g in subgoals]}")
    pairs = [(subgoals[k], subgoals[k + 1]) for k in range(0, len(subgoals), 2)]
    for g, p in pairs:
        if (g.action, p.action) != ("grasp", "place_on"):
            raise ValueError(f"not a (grasp, place_on) pair: {g.template}, {p.template}")
    has_relation = any(g.relation is not None for g, _ in pairs)
    names_plate = any(p.colour is not None or p.size is not None for _, p in pairs)
    kind = "spatial" if has_relation else ("relational" if names_plate else "simple")
    if kind != instruction_type:
        raise ValueError(f"sub-goals make a {kind!r} instruction, not {instruction_type!r}")
    clauses = [_pick_and_place(g, p, rng, lexicon) for g, p in pairs]
    joiner = ", then " if rng.random() < 0.5 else " and then "
    return joiner.join(clauses)


def check_instruction(text: str, lexicon: Lexicon = TRAIN_LEXICON) -> None:
    """Raise ValueError if ``text`` has a word outside the lexicon or any metadata word."""
    words = re.findall(r"[a-z]+", text.lower())
    if "_" in text or any(ch.isdigit() for ch in text):
        raise ValueError(f"instruction {text!r} carries a template or a number")
    leaked = sorted(set(words) & METADATA_WORDS)
    if leaked:
        raise ValueError(f"instruction {text!r} carries metadata words {leaked}")
    unknown = sorted(set(words) - lexicon.words() - FUNCTION_WORDS)
    if unknown:
        raise ValueError(f"instruction {text!r} has words outside the lexicon: {unknown}")
