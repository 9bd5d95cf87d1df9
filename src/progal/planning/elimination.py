"""A noun pi_slow cannot name, resolved by elimination over the scene's entities: the attribute
filter Gamma(s_t) of the supplement ("Symbolic Template Resolution") applied without the
category (paper section 3, eq. 1: s_t = pi_slow(L, O_t, M_{t-1}); the planner reads the scene
O_t / M_t only here).

The lexical stage (:mod:`progal.planning.planner`) leaves a sub-goal *open* when its noun is one
WordNet lists as a noun but files under none of our categories: the instruction still says what
to do and every other word of the noun phrase (colour, size, a relation to a reference) is read.
Such a sub-goal is an :class:`OpenGoal` whose ``category`` is None. :func:`eliminate` closes it
against the entities the grounding stage perceives (the GSM's memory M_t at the first frame in
the agent, :class:`progal.evaluation.agents.ProgalAgent`; the episode's true scene in
``progal plan-eval``):

- the candidates of an open object are the graspable entities (every category but the
  receptacle) matching the named colour and size; those of an open place target the
  receptacles so matching; those of an open reference the graspable entities so matching;
- a relation keeps the (object, reference) pairs that stand in it, decided on the entities'
  table-plane centroids by the ground truth's own rule (:func:`progal.envs.episode.relation_holds`);
- the goal is closed only when exactly one entity remains for each open noun: the category of
  that entity becomes the template's category; the template keeps the instruction's own
  attributes, so Gamma(closed template) is that one entity. Zero or several remaining entities
  leave the instruction unresolved, and the agent abstains with [CLARIFY].

Elimination adds no word knowledge: it never says what the unknown noun means, only which one
object the rest of the sentence can describe. A scene read wrongly (a perceived colour that is
not the object's) can close a goal on the wrong object, as it can misground a named one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from progal.envs import vocabulary as V
from progal.envs.episode import relation_holds
from progal.envs.vocabulary import SubGoal


@dataclass(frozen=True)
class OpenGoal:
    """A sub-goal as the instruction words it; ``category`` None: a noun of none of ours.

    ``noun`` is that noun's text (empty for a named category); ``ref`` the reference's NP.
    """

    action: str
    category: str | None
    colour: str | None = None
    size: str | None = None
    relation: str | None = None
    ref: OpenGoal | None = None
    noun: str = ""

    @property
    def is_open(self) -> bool:
        return self.category is None or (self.ref is not None and self.ref.is_open)

    @property
    def nouns(self) -> tuple[str, ...]:
        own = (self.noun,) if self.category is None else ()
        return own + (self.ref.nouns if self.ref is not None else ())

    @property
    def template(self) -> str:
        """The template with ``?`` for an open category, e.g. ``grasp_red_?`` (for reports)."""
        parts = [self.action, *_words(self)]
        if self.relation is not None and self.ref is not None:
            parts += [self.relation, *_words(self.ref)]
        return "_".join(parts)

    def closed(self, category: str | None = None, ref_category: str | None = None) -> SubGoal:
        """The :class:`SubGoal`, the open categories given (ValueError if one is missing)."""
        ref = None
        if self.ref is not None:
            r = self.ref
            ref = SubGoal("grasp", r.category or ref_category or "", r.colour, r.size)
        cat = self.category or category or ""
        return SubGoal(self.action, cat, self.colour, self.size, self.relation, ref)

    @classmethod
    def of(cls, goal: SubGoal) -> OpenGoal:
        ref = None if goal.ref is None else cls.of(goal.ref)
        return cls(goal.action, goal.category, goal.colour, goal.size, goal.relation, ref)


def _words(g: OpenGoal) -> list[str]:
    return [w for w in (g.size, g.colour, g.category or "?") if w is not None]


@dataclass(frozen=True)
class SceneEntity:
    """What the grounding stage perceives of one entity: its attributes and table-plane xy."""

    category: str
    colour: str
    size: str
    xy: tuple[float, float]

    @property
    def receptacle(self) -> bool:
        return self.category in V.RECEPTACLES


def _matches(g: OpenGoal, e: SceneEntity) -> bool:
    return (
        (g.category is None or e.category == g.category)
        and (g.colour is None or e.colour == g.colour)
        and (g.size is None or e.size == g.size)
    )


def close(goal: OpenGoal, scene: Sequence[SceneEntity]) -> tuple[SubGoal | None, str]:
    """One goal closed by elimination (module docstring), or (None, why not)."""
    if not goal.is_open:
        return goal.closed(), ""
    pool = [e for e in scene if e.receptacle == (goal.action == "place_on")]
    objects = [e for e in pool if _matches(goal, e)]
    if goal.relation is None or goal.ref is None:
        pairs = [(o, None) for o in objects]
    else:
        refs = [e for e in scene if not e.receptacle and _matches(goal.ref, e)]
        pairs = [
            (o, r)
            for o in objects
            for r in refs
            if o is not r and relation_holds(goal.relation, np.asarray(o.xy), np.asarray(r.xy))
        ]
    found = {id(o): o for o, _ in pairs}
    found_refs = {id(r): r for _, r in pairs if r is not None}
    category = ref_category = None
    if goal.category is None:
        if len(found) != 1:
            return None, _why(goal.noun, len(found))
        category = next(iter(found.values())).category
    if goal.ref is not None and goal.ref.category is None:
        if len(found_refs) != 1:
            return None, _why(goal.ref.noun, len(found_refs))
        ref_category = next(iter(found_refs.values())).category
    return goal.closed(category, ref_category), ""


def _why(noun: str, n: int) -> str:
    what = "no object" if n == 0 else f"{n} objects"
    return f"'{noun}' is none of our categories, and the other words pick out {what}"


def eliminate(
    goals: Sequence[OpenGoal], scene: Sequence[SceneEntity]
) -> tuple[tuple[SubGoal, ...], str]:
    """Every goal closed against ``scene``; ((), reason) if any stays open."""
    out = []
    for g in goals:
        closed, why = close(g, scene)
        if closed is None:
            return (), why
        out.append(closed)
    return tuple(out), ""
