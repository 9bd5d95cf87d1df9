"""pi_slow's accuracy on instructions it has not seen (held-out words, Language rewrites).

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
reported separately. A plan left open by a noun of none of our categories is closed by
elimination (:meth:`progal.planning.planner.PlanResult.bind`) over the episode's true scene
(:func:`scene_entities`): the oracle's perception, so that the score is the language side's;
the agent closes it over what its GSM perceives.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from progal.envs.episode import sample_episode
from progal.envs.instructions import HELD_OUT_LEXICON, realise_instruction
from progal.envs.language import REWRITE_KINDS, rewrite
from progal.planning.elimination import SceneEntity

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
    scene: tuple[SceneEntity, ...] = ()


def scene_entities(spec) -> tuple[SceneEntity, ...]:
    """An episode's objects and plates as the grounding stage would perceive them, exactly."""
    return tuple(
        SceneEntity(p.spec.category, p.spec.colour, p.spec.size, (float(p.x), float(p.y)))
        for p in (*spec.objects, *spec.receptacles)
    )


def _plan(plan: Callable[[str], object], text: str, scene: tuple[SceneEntity, ...]):
    result = plan(text)
    return result.bind(scene) if getattr(result, "needs_scene", False) else result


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
            scene = scene_entities(spec)
            out += [EvalInstruction(s, form, texts[s], spec.templates, scene) for s in SETS]
    return out


def planner_accuracy(
    plan: Callable[[str], object], n_per_form: int = 50, seed: int = 0
) -> list[dict]:
    """Rows per (set, form) and per set over all forms: accuracy, unresolved, wrong rates.

    ``plan`` is :meth:`progal.planning.planner.Planner.plan`.
    """
    tallies: dict[tuple[str, str], list[int]] = {}
    for item in eval_instructions(n_per_form, seed):
        result = _plan(plan, item.text, item.scene)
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
            rows.append(
                {
                    "set": s,
                    "form": form,
                    "n": n,
                    "accuracy": correct / n,
                    "unresolved": unresolved / n,
                    "wrong": wrong / n,
                }
            )
    return rows


# --- The sealed lexicon (progal.evaluation.lexicon): per slot and per instruction form. ---

OUTCOMES: tuple[str, ...] = ("correct", "refused", "wrong")
SLOT_PRESENT: dict[str, Callable[[tuple], bool]] = {
    "category": lambda goals: True,
    "receptacle": lambda goals: True,
    "verb": lambda goals: True,
    "colour": lambda goals: any(g.colour or (g.ref and g.ref.colour) for g in goals),
    "size": lambda goals: any(g.size or (g.ref and g.ref.size) for g in goals),
    "relation": lambda goals: any(g.relation for g in goals),
}


def _outcome(plan: Callable[[str], object], text: str, templates: tuple[str, ...], scene=()) -> str:
    result = _plan(plan, text, scene)
    if not result.ok:
        return "refused"
    return "correct" if tuple(result.templates) == templates else "wrong"


def sealed_items(lexicon, half: str, n: int, seed: int = 0) -> list[dict]:
    """Instructions worded with ``half`` of the sealed lexicon, with the true templates.

    ``scope="slot"``: only that slot's words come from the half (the rest are training words),
    ``n`` instructions per slot drawn from episodes that name the slot; ``scope="form"``: every
    slot from the half, ``n`` instructions per instruction form. Same arguments, same list.
    """
    from progal.evaluation.lexicon import SLOTS

    items = []
    for k, (suite, form) in enumerate(FORMS.items()):
        whole = lexicon.lexicon(half)
        for i in range(n):
            spec = sample_episode(suite, seed * 100_000 + i)
            rng = np.random.default_rng([seed, 1, k, i])
            text = realise_instruction(spec.subgoals, spec.instruction_type, rng, whole)
            items.append(
                {
                    "scope": "form",
                    "key": form,
                    "text": text,
                    "templates": spec.templates,
                    "scene": scene_entities(spec),
                }
            )
    for k, slot in enumerate(SLOTS):
        only = lexicon.lexicon(half, (slot,))
        found, i = 0, 0
        while found < n:
            suite = tuple(FORMS)[i % len(FORMS)]
            spec = sample_episode(suite, seed * 100_000 + 50_000 + i)
            i += 1
            if not SLOT_PRESENT[slot](spec.subgoals):
                continue
            rng = np.random.default_rng([seed, 2, k, i])
            text = realise_instruction(spec.subgoals, spec.instruction_type, rng, only)
            items.append(
                {
                    "scope": "slot",
                    "key": slot,
                    "text": text,
                    "templates": spec.templates,
                    "scene": scene_entities(spec),
                }
            )
            found += 1
    return items


def sealed_accuracy(
    plan: Callable[[str], object], lexicon, half: str, n: int = 100, seed: int = 0
) -> list[dict]:
    """Rows (scope, key, n, correct, refused, wrong): per slot, per form and over all forms."""
    tallies: dict[tuple[str, str], dict[str, int]] = {}
    for item in sealed_items(lexicon, half, n, seed):
        outcome = _outcome(plan, item["text"], item["templates"], item["scene"])
        keys = [(item["scope"], item["key"])]
        if item["scope"] == "form":
            keys.append(("form", "all"))
        for key in keys:
            t = tallies.setdefault(key, dict.fromkeys(OUTCOMES, 0))
            t[outcome] += 1
    rows = []
    for (scope, key), t in tallies.items():
        total = sum(t.values())
        rows.append(
            {"half": half, "scope": scope, "key": key, "n": total}
            | {o: t[o] / total for o in OUTCOMES}
        )
    return rows
