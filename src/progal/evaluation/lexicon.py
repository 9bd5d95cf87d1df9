"""The sealed lexicon: fresh words for pi_slow's generalisation test, built by a fixed rule.

The Language perturbation's held-out lists (:mod:`progal.envs.vocabulary`) were written by hand
beside an earlier planner, so a score on them says little about words nobody wrote into it.
This module builds new synonym lists by a rule fixed before any score was computed, splits each
list in two with a fixed seed, lets the planner's few thresholds be tuned on one half
(``tune``) and reports the other (``sealed``) once (``progal plan-eval --half sealed --final``).

The rule (WordNet 3.0, :mod:`progal.planning.wordnet`):

- **nouns** (categories and the receptacle): the lemmas of the category's sense
  (:data:`progal.planning.lexical.CATEGORY_SENSES`) and of its hyponyms to depth 2, kept when
  the lemma's *most frequent* noun sense lies in that hyponym closure (a word whose dominant
  meaning is this kind of object: "pig", whose first sense is the animal, is dropped from
  block), it is lower case, of one or two words, letters only.
- **colours**: the same rule under the colour's sense (red.n.01, ...), dropping abstract
  nouns in "-ness" and "-ity" ("redness").
- **sizes**: single-word lemmas of small.a.01 / large.a.01 and of their similar adjectives.
- **verbs**: lemmas of the training verbs' senses (grasp.v.01 and pick_up.v.01; put.v.01) and
  of their direct troponyms, of one or two words, kept when the lemma's most frequent verb
  sense is that synset or one of those troponyms.
- **relations**: single-word lemmas of the location senses (noun.location) whose first lemma
  is a direction word of the training relations (left, right, front, behind), and of their
  antonyms for the opposite relation (front <-> rear), each in the frames of :data:`FRAMES`.
- Every word or phrase that is a training or held-out surface form, or contains a content word
  only the held-out lists contain (general English stop words such as "to" are not theirs),
  or that the rule yields for two values of a slot, is dropped.
- Halves: per (slot, value) the sorted list is shuffled with ``numpy.random.default_rng([seed,
  slot, value])``; the first ceil(n/2) words are ``tune``, the rest ``sealed``.

*Caveat, stated with the result:* the planner reads the same database (its category rule is
the hypernym direction of this hyponym rule), so the sealed score measures how well the planner
uses WordNet and parses the resulting sentences, not knowledge independent of WordNet. The
colour slot is the exception: its words come from WordNet and the planner reads them first
through matplotlib's colour tables. The held-out lists, which the planner no longer sees, are
reported beside it as a second, hand-written test.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from progal.envs import vocabulary as V
from progal.envs.instructions import FUNCTION_WORDS, HELD_OUT_LEXICON, TRAIN_LEXICON, Lexicon

SLOTS: tuple[str, ...] = ("category", "receptacle", "colour", "size", "verb", "relation")
HALVES: tuple[str, ...] = ("tune", "sealed")
FRAMES: tuple[str, ...] = ("on the {w} of", "at the {w} of", "to the {w} of", "on the {w} side of")
NOUN_DEPTH = 2
VERB_SENSES: dict[str, tuple[str, ...]] = {
    "grasp": ("grasp.v.01", "pick_up.v.01"),
    "place": ("put.v.01",),
}
SIZE_HEADS: dict[str, str] = {"small": "small.a.01", "large": "large.a.01"}
VERSION = 1


@dataclass(frozen=True)
class SealedLexicon:
    """slot -> value -> half -> words; plus the seed it was drawn with."""

    seed: int
    words: dict[str, dict[str, dict[str, list[str]]]]

    def to_json(self) -> dict:
        return {"version": VERSION, "seed": self.seed, "rule": __doc__, "words": self.words}

    @classmethod
    def from_json(cls, data: dict) -> SealedLexicon:
        if data.get("version") != VERSION or set(data.get("words", {})) != set(SLOTS):
            raise ValueError(f"not a sealed lexicon of version {VERSION} with slots {SLOTS}")
        return cls(int(data["seed"]), data["words"])

    def lexicon(self, half: str, slots: tuple[str, ...] = SLOTS) -> Lexicon:
        """An instruction-generator lexicon: ``slots`` from ``half``, the rest training words."""
        if half not in HALVES:
            raise ValueError(f"half must be one of {HALVES}, got {half!r}")

        def table(slot: str, default: dict) -> dict:
            if slot not in slots:
                return default
            return {v: tuple(h[half]) for v, h in self.words[slot].items()}

        verbs = table(
            "verb", {"grasp": TRAIN_LEXICON.grasp_verbs, "place": TRAIN_LEXICON.place_verbs}
        )
        return Lexicon(
            categories=table("category", TRAIN_LEXICON.categories),
            colours=table("colour", TRAIN_LEXICON.colours),
            sizes=table("size", TRAIN_LEXICON.sizes),
            relations=table("relation", TRAIN_LEXICON.relations),
            grasp_verbs=verbs["grasp"],
            place_verbs=verbs["place"],
            receptacles=table("receptacle", TRAIN_LEXICON.receptacles),
        )


def _excluded() -> tuple[set[str], set[str]]:
    """(surface forms of both word lists, words only the held-out lists contain)."""
    forms: set[str] = set()
    for lex in (TRAIN_LEXICON, HELD_OUT_LEXICON):
        forms |= {*lex.grasp_verbs, *lex.place_verbs}
        for table in (lex.categories, lex.colours, lex.sizes, lex.relations, lex.receptacles):
            forms |= {f for fs in table.values() for f in fs}
    from sklearn.feature_extraction.text import ENGLISH_STOP_WORDS

    held_only = HELD_OUT_LEXICON.words() - TRAIN_LEXICON.words() - FUNCTION_WORDS
    return forms, held_only - ENGLISH_STOP_WORDS


def _clean(name: str, max_words: int) -> str | None:
    text = name.replace("_", " ")
    if text != text.lower() or not re.fullmatch(r"[a-z]+( [a-z]+)*", text):
        return None
    return text if len(text.split()) <= max_words else None


def _down(synsets: list, depth: int) -> set:
    out, frontier = set(synsets), list(synsets)
    for _ in range(depth):
        frontier = [h for s in frontier for h in s.hyponyms() + s.instance_hyponyms()]
        out |= set(frontier)
    return out


def _dominant(wn, roots: list, depth: int, pos: str, max_words: int) -> set[str]:
    """Lemmas under ``roots`` (to ``depth``) whose most frequent ``pos`` sense is there too."""
    area = _down(roots, depth)
    out = set()
    for s in area:
        for lemma in s.lemmas():
            text = _clean(lemma.name(), max_words)
            if text is None:
                continue
            first = wn.synsets(lemma.name(), pos)
            if first and first[0] in area:
                out.add(text)
    return out


def _candidates(wn) -> dict[str, dict[str, set[str]]]:
    from progal.planning.lexical import CATEGORY_SENSES, COLOUR_SENSES, OPPOSITE

    nouns = {
        c: _dominant(wn, [wn.synset(n) for n in names], NOUN_DEPTH, "n", 2)
        for c, names in CATEGORY_SENSES.items()
    }
    colours = {
        c: {
            w
            for w in _dominant(wn, [wn.synset(n)], NOUN_DEPTH, "n", 2)
            if not w.endswith(("ness", "ity"))
        }
        for c, n in COLOUR_SENSES.items()
    }
    sizes = {}
    for size, name in SIZE_HEADS.items():
        head = wn.synset(name)
        lemmas = [x.name() for s in [head, *head.similar_tos()] for x in s.lemmas()]
        sizes[size] = {w for w in (_clean(n, 1) for n in lemmas) if w}
    verbs = {
        v: _dominant(wn, [wn.synset(n) for n in names], 1, "v", 2)
        for v, names in VERB_SENSES.items()
    }
    direction = {"left_of": "left", "right_of": "right", "in_front_of": "front", "behind": "behind"}
    places: dict[str, set[str]] = {r: set() for r in V.RELATIONS}
    for rel, word in direction.items():
        for s in wn.synsets(word, "n"):
            if s.lexname() != "noun.location" or s.lemmas()[0].name() != word:
                continue
            places[rel] |= {x.name() for x in s.lemmas()}
            for a in (a for x in s.lemmas() for a in x.antonyms()):
                places[OPPOSITE[rel]] |= {x.name() for x in a.synset().lemmas()}
    relations = {
        r: {f.format(w=w) for w in words if _clean(w, 1) for f in FRAMES}
        for r, words in places.items()
    }
    return {
        "category": {c: nouns[c] for c in V.CATEGORIES},
        "receptacle": {"plate": nouns["plate"]},
        "colour": colours,
        "size": sizes,
        "verb": verbs,
        "relation": relations,
    }


def build(seed: int = 0) -> SealedLexicon:
    """The sealed lexicon by the module's rule; the same seed gives the same halves."""
    from progal.planning.wordnet import wordnet

    forms, held_only = _excluded()
    words: dict[str, dict[str, dict[str, list[str]]]] = {}
    candidates = _candidates(wordnet())
    for k, slot in enumerate(SLOTS):
        table = candidates[slot]
        seen: dict[str, int] = {}
        for ws in table.values():
            for w in ws:
                seen[w] = seen.get(w, 0) + 1
        words[slot] = {}
        for j, (value, ws) in enumerate(sorted(table.items())):
            keep = sorted(
                w for w in ws if seen[w] == 1 and w not in forms and not set(w.split()) & held_only
            )
            order = np.random.default_rng([seed, k, j]).permutation(len(keep))
            shuffled = [keep[i] for i in order]
            cut = math.ceil(len(shuffled) / 2)
            words[slot][value] = {"tune": shuffled[:cut], "sealed": shuffled[cut:]}
    return SealedLexicon(seed, words)
