"""pi_slow's accuracy on instructions it has not seen (SPEC section 3, Language dimension).

The instructions are those of the real episodes: :func:`progal.envs.episode.sample_episode`
draws an episode of each suite, and helper A's generator
(:func:`progal.envs.instructions.realise_instruction`) words its sub-goals. Per suite (shown
as its instruction form: ``object`` -> simple, ``spatial``, ``goal`` -> relational, ``long``)
the evaluation sets are:

- ``train``: the episode's own instruction (training lexicon); should be 100%.
- ``heldout``: the same sub-goals worded with :data:`~progal.envs.instructions.HELD_OUT_LEXICON`,
  so every verb, colour, size, category and relation word is a held-out synonym.
- ``paraphrase``, ``distraction``, ``reasoning``: helper B's Language-perturbation rewrites
  (:func:`progal.envs.language.rewrite`) of the training instruction, levels 1-5 in turn.

Accuracy is exact match of the template list with the episode's sub-goals; an unresolved
result (an explicit refusal) and a wrong one (a silent error) both count against it and are
reported separately.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from progal.envs.episode import sample_episode
from progal.envs.instructions import HELD_OUT_LEXICON, realise_instruction
from progal.envs.language import REWRITE_KINDS, rewrite

FORMS: dict[str, str] = {
    "object": "simple",
    "spatial": "spatial",
    "goal": "relational",
    "long": "long",
}
SETS: tuple[str, ...] = ("train", "heldout", *REWRITE_KINDS)


@dataclass(frozen=True)
class EvalInstruction:
    set: str
    form: str
    text: str
    templates: tuple[str, ...]


def eval_instructions(n_per_form: int, seed: int = 0) -> list[EvalInstruction]:
    """``n_per_form`` episodes per suite, each worded in every set; same seed -> same list."""
    out = []
    for k, (suite, form) in enumerate(FORMS.items()):
        for i in range(n_per_form):
            spec = sample_episode(suite, seed * 100_000 + i)
            rng = np.random.default_rng([seed, k, i])
            texts = {
                "train": spec.instruction,
                "heldout": realise_instruction(
                    spec.subgoals, spec.instruction_type, rng, HELD_OUT_LEXICON
                ),
            }
            for kind in REWRITE_KINDS:
                texts[kind] = rewrite(spec.instruction, kind, 1 + i % 5, rng)
            out += [EvalInstruction(s, form, texts[s], spec.templates) for s in SETS]
    return out


def planner_accuracy(
    plan: Callable[[str], object], n_per_form: int = 50, seed: int = 0
) -> list[dict]:
    """Rows per (set, form) and per set over all forms: accuracy, unresolved, wrong rates.

    ``plan`` is :meth:`progal.planning.planner.Planner.plan`.
    """
    tallies: dict[tuple[str, str], list[int]] = {}
    for item in eval_instructions(n_per_form, seed):
        result = plan(item.text)
        good = result.ok and tuple(result.templates) == item.templates
        outcome = 0 if good else (2 if result.ok else 1)
        for key in ((item.set, item.form), (item.set, "all")):
            t = tallies.setdefault(key, [0, 0, 0, 0])
            t[outcome] += 1
            t[3] += 1
    rows = []
    for s in SETS:
        for form in (*FORMS.values(), "all"):
            correct, unresolved, wrong, n = tallies[(s, form)]
            rows.append({"set": s, "form": form, "n": n, "accuracy": correct / n,
                         "unresolved": unresolved / n, "wrong": wrong / n})  # fmt: skip
    return rows
