"""Language: grammar rewrites of the instruction (:mod:`progal.envs.language`).

Three sub-dimensions, LIBERO-Plus's three kinds of rewrite, each from a grammar over the
held-out vocabulary: ``paraphrase`` (level = number of edits: held-out synonyms, then framing
phrases), ``distraction`` (level = number of entity-free common-sense clauses) and
``reasoning`` (level = number of reasoning steps before the command). A rewrite keeps the
task's meaning: the same entities, relations and actions (:func:`~progal.envs.language.meaning`).
"""

from __future__ import annotations

import numpy as np

from progal.envs.language import rewrite
from progal.envs.perturbations.registry import Perturbation, register


class LanguagePerturbation(Perturbation):
    """Base: rewrite the instruction once per episode with :func:`rewrite` of kind ``sub``."""

    dimension = "language"

    def on_instruction(self, text: str, rng: np.random.Generator) -> str:
        out = rewrite(text, self.sub, self.level, rng)
        self.applied = {"original": text, "rewritten": out}
        return out


@register
class Paraphrase(LanguagePerturbation):
    sub = "paraphrase"
    description = "held-out synonyms, then framing phrases"
    schedule = tuple({"edits": n} for n in range(1, 6))
    magnitude_format = "{edits} edit(s) from the training phrasing"


@register
class Distraction(LanguagePerturbation):
    sub = "distraction"
    description = "common-sense clauses that name no entity, held-out verbs"
    schedule = tuple({"clauses": n} for n in range(1, 6))
    magnitude_format = "+{clauses} distracting clause(s)"


@register
class Reasoning(LanguagePerturbation):
    sub = "reasoning"
    description = "a reasoning chain before the command, held-out words"
    schedule = tuple({"steps": n} for n in range(1, 6))
    magnitude_format = "{steps} reasoning step(s)"
