"""Held-out instructions for pi_slow's accuracy (SPEC section 3, Language dimension).

A small grammar over :mod:`progal.envs.vocabulary` writes instructions in the four forms the
suites use (simple attributes, spatial relation, relational pick-and-place, two chained
pick-and-places for Long) with every word slot filled from the ``HELD_OUT_*`` tables, so each
instruction carries several words the lexicon has never seen. The expected sub-goals are built
from the same draws, so accuracy is exact match of the template list.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass

from progal.envs import vocabulary as V
from progal.envs.vocabulary import SubGoal

FORMS = ("simple", "spatial", "relational", "long")


@dataclass(frozen=True)
class HeldOutInstruction:
    form: str
    text: str
    subgoals: tuple[SubGoal, ...]

    @property
    def templates(self) -> list[str]:
        return [g.template for g in self.subgoals]


def _np(rng: random.Random, goal: SubGoal) -> str:
    words = []
    if goal.size:
        words.append(rng.choice(V.HELD_OUT_SIZE_WORDS[goal.size]))
    if goal.colour:
        words.append(rng.choice(V.HELD_OUT_COLOUR_WORDS[goal.colour]))
    if goal.category == "plate":
        words.append("plate")  # no held-out synonym for the receptacle in the vocabulary
    else:
        words.append(rng.choice(V.HELD_OUT_CATEGORY_WORDS[goal.category]))
    text = "the " + " ".join(words)
    if goal.relation and goal.ref:
        text += f" {rng.choice(V.HELD_OUT_RELATION_WORDS[goal.relation])} {_np(rng, goal.ref)}"
    return text


def _object(rng: random.Random, relation: bool = False) -> SubGoal:
    ref = _object(rng) if relation else None
    return SubGoal(
        "grasp",
        rng.choice(V.CATEGORIES),
        rng.choice((None, *V.COLOURS)),
        rng.choice((None, None, *V.SIZES)),
        rng.choice(V.RELATIONS) if relation else None,
        ref,
    )


def _plate(rng: random.Random) -> SubGoal:
    return SubGoal("place_on", "plate", rng.choice(V.COLOURS))


def _place(rng: random.Random, obj: SubGoal) -> tuple[str, tuple[SubGoal, ...]]:
    plate = _plate(rng)
    verb = rng.choice(V.HELD_OUT_PLACE_VERBS)
    return f"{verb} {_np(rng, obj)} on {_np(rng, plate)}", (obj, plate)


def _make(form: str, rng: random.Random) -> tuple[str, tuple[SubGoal, ...]]:
    if form == "simple":
        obj = _object(rng)
        return f"{rng.choice(V.HELD_OUT_GRASP_VERBS)} {_np(rng, obj)}", (obj,)
    if form == "spatial":
        obj = _object(rng, relation=True)
        return f"{rng.choice(V.HELD_OUT_GRASP_VERBS)} {_np(rng, obj)}", (obj,)
    if form == "relational":
        return _place(rng, _object(rng))
    (t1, g1), (t2, g2) = _place(rng, _object(rng)), _place(rng, _object(rng))
    return f"{t1} {rng.choice(('and then', 'then', 'and after that'))} {t2}", g1 + g2


def heldout_instructions(n_per_form: int, seed: int = 0) -> list[HeldOutInstruction]:
    """``n_per_form`` instructions of each form, the same for the same seed."""
    rng = random.Random(seed)
    out = []
    for form in FORMS:
        for _ in range(n_per_form):
            text, goals = _make(form, rng)
            out.append(HeldOutInstruction(form, text, goals))
    return out


def heldout_accuracy(
    plan: Callable[[str], object], n_per_form: int = 50, seed: int = 0
) -> list[dict]:
    """Rows per form and overall: exact-match accuracy, unresolved rate, wrong-template rate.

    ``plan`` is :meth:`progal.planning.planner.Planner.plan`. An unresolved result is an
    explicit refusal, a wrong one a silent error; both count against accuracy.
    """
    items = heldout_instructions(n_per_form, seed)
    tallies: dict[str, list[int]] = {f: [0, 0, 0, 0] for f in (*FORMS, "all")}
    for item in items:
        result = plan(item.text)
        outcome = 0 if result.ok and result.templates == item.templates else (2 if result.ok else 1)
        for key in (item.form, "all"):
            tallies[key][outcome] += 1
            tallies[key][3] += 1
    return [
        {
            "form": form,
            "n": n,
            "accuracy": correct / n,
            "unresolved": unresolved / n,
            "wrong": wrong / n,
        }
        for form, (correct, unresolved, wrong, n) in tallies.items()
    ]
