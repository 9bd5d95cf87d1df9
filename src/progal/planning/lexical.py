"""What pi_slow knows about a word outside its training vocabulary, read from WordNet.

Every rule here names only training words of :mod:`progal.envs.vocabulary` and WordNet's own
structure. The one hand-made decision is which WordNet *sense* each training word has in our
scenes (:data:`CATEGORY_SENSES`, :data:`COLOUR_SENSES`, :data:`SIZE_SENSES`): word-sense
disambiguation of our own vocabulary, fixed from WordNet's glosses ("mug.n.04: with a handle
and usually cylindrical") before any unseen word was scored. Per slot:

- **category**: the extension of a category is its sense's hyponym closure (WordNet's is-a:
  a carafe is a bottle, a toby jug a mug, a pear an edible fruit and so a fruit). An unknown
  noun (or WordNet compound, "beer_mug") takes the category of its most frequent sense when
  that sense lies in an extension, else it is refused; a sense in two extensions is refused.
  A tumbler is no mug in WordNet (both are containers, neither is-a the other), so "tumbler"
  is refused, not guessed.
- **size**: adjectives; a satellite ("minuscule") belongs to the head adjective it is similar to
  (small.a.01 or large.a.01); comparatives are reduced by WordNet's morphology ("bigger").
  Senses that disagree are refused.
- **colour** (beside the colour tables of :mod:`progal.planning.colours`): a colour noun whose
  hypernym closure holds one of the four colour senses (WordNet files "vermilion" under red);
  adjectives through their derivationally related colour noun.
- **verb**: any word or two-word phrasal verb that WordNet lists as a verb. Which verb it is
  does not decide the action (the clause's structure does, see :mod:`progal.planning.planner`);
  a verb whose sense is (a troponym of) the training place verbs' sense is a place verb, so that
  "<place verb> the block" without a target is reported as such.
- **relation**: the direction classes hold the training direction words, the lemmas of their
  WordNet location senses, and for the two axes their antonyms: left <-> right, and front <->
  (rear, back). "near" and "far" (training-free but general words) read along the depth axis:
  near the viewer = in front, far = behind, the frame convention of :mod:`progal.envs.episode`.
  Adjectives that WordNet lists as similar to near/far join them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from progal.planning.wordnet import lemma_key, wordnet

# The sense each training word has in our scenes (module docstring).
CATEGORY_SENSES: dict[str, tuple[str, ...]] = {
    "block": ("block.n.01",),  # a solid piece of something (usually with flat rectangular sides)
    "mug": ("mug.n.04",),  # with a handle and usually cylindrical
    "bottle": ("bottle.n.01",),  # a glass or plastic vessel
    "fruit": ("fruit.n.01",),  # the ripened reproductive body of a seed plant
    "plate": ("plate.n.04",),  # dish on which food is served or from which food is eaten
}
COLOUR_SENSES: dict[str, str] = {
    "red": "red.n.01",
    "green": "green.n.01",
    "blue": "blue.n.01",
    "yellow": "yellow.n.01",
}
SIZE_SENSES: dict[str, str] = {"small": "small.a.01", "large": "large.a.01"}
PLACE_SENSE = "put.v.01"  # the sense of the training verbs "put" and "place"
# Direction seeds: training words of the relations, plus near/far on the depth axis.
DIRECTION_SEEDS: dict[str, tuple[str, ...]] = {
    "left_of": ("left",),
    "right_of": ("right",),
    "in_front_of": ("front", "near"),
    "behind": ("behind", "far"),
}
OPPOSITE = {
    "left_of": "right_of",
    "right_of": "left_of",
    "in_front_of": "behind",
    "behind": "in_front_of",
}


@dataclass(frozen=True)
class Reading:
    """What WordNet says: the value (None = refused or unknown) and why."""

    value: str | None
    reason: str
    known: bool  # whether WordNet has the word in this part of speech at all


def _closure_down(names: tuple[str, ...]) -> frozenset:
    wn = wordnet()
    roots = [wn.synset(n) for n in names]
    out = set(roots)
    for r in roots:
        out |= set(r.closure(lambda s: s.hyponyms() + s.instance_hyponyms()))
    return frozenset(out)


@cache
def category_extensions() -> dict[str, frozenset]:
    return {c: _closure_down(names) for c, names in CATEGORY_SENSES.items()}


@cache
def colour_extensions() -> dict[str, frozenset]:
    return {c: _closure_down((name,)) for c, name in COLOUR_SENSES.items()}


def _first_in(synsets: list, extensions: dict[str, frozenset]) -> Reading:
    for s in synsets:
        hits = [c for c, ext in extensions.items() if s in ext]
        if len(hits) == 1:
            return Reading(hits[0], f"{s.name()} is-a {CATEGORY_SENSES.get(hits[0], hits)}", True)
        if hits:
            return Reading(None, f"{s.name()} lies under {' and '.join(hits)}", True)
    return Reading(None, "no sense of it is one of ours", bool(synsets))


@cache
def category_of(phrase: str) -> Reading:
    """The category (or "plate") of a noun or WordNet compound noun (module docstring).

    Only the word's most frequent noun sense counts: "step" (first sense: a movement) is no
    block, although one of its rarer senses is filed under block.
    """
    synsets = wordnet().synsets(lemma_key(phrase), "n")
    return _first_in(synsets[:1], category_extensions())


PHYSICAL_SENSE = "physical_entity.n.01"  # what an object on the table is, in WordNet


@cache
def is_object_noun(phrase: str) -> bool:
    """Whether the most frequent noun sense of ``phrase`` is-a physical entity (WordNet's
    hypernym closure): a thing that can stand on the table, of whatever kind. Colour and
    other attribute nouns ("purple", "teal"), acts ("step") and locations ("front") are not.
    """
    synsets = wordnet().synsets(lemma_key(phrase), "n")
    if not synsets:
        return False
    physical = wordnet().synset(PHYSICAL_SENSE)
    first = synsets[0]
    return first == physical or physical in first.closure(
        lambda s: s.hypernyms() + s.instance_hypernyms()
    )


@cache
def colour_noun_of(phrase: str) -> Reading:
    """The colour of a WordNet colour name (noun, or adjective via its related noun)."""
    wn = wordnet()
    key = lemma_key(phrase)
    synsets = [s for s in wn.synsets(key, "n") if s.lexname() == "noun.attribute"]
    for s in wn.synsets(key, "a"):
        for lemma in s.lemmas():
            synsets += [
                d.synset()
                for d in lemma.derivationally_related_forms()
                if d.synset().lexname() == "noun.attribute"
            ]
    return _first_in(synsets, colour_extensions())


@cache
def size_of(word: str) -> Reading:
    """small / large for an adjective whose head adjective is small.a.01 / large.a.01."""
    wn = wordnet()
    heads = {v: wn.synset(n) for v, n in SIZE_SENSES.items()}
    found: list[str] = []
    synsets = wn.synsets(lemma_key(word), "a")
    for s in synsets:
        head = [s] if s.pos() == "a" else s.similar_tos()
        found += [v for v, h in heads.items() if h in head]
    values = set(found)
    if len(values) == 1:
        return Reading(values.pop(), "similar to " + SIZE_SENSES[found[0]], True)
    if values:
        return Reading(None, "senses both small and large", True)
    return Reading(None, "no sense is small or large", bool(synsets))


@cache
def verb_of(phrase: str) -> Reading:
    """ "place" for (troponyms of) the training place verbs' sense, "act" for any other verb."""
    wn = wordnet()
    synsets = wn.synsets(lemma_key(phrase), "v")
    if not synsets:
        return Reading(None, "not a verb in WordNet", False)
    place = wn.synset(PLACE_SENSE)
    if any(s == place or place in s.closure(lambda x: x.hypernyms()) for s in synsets[:1]):
        return Reading("place", f"{synsets[0].name()} is-a {PLACE_SENSE}", True)
    return Reading("act", f"a verb ({synsets[0].name()})", True)


@cache
def direction_words() -> dict[str, str]:
    """word -> relation for every direction word (module docstring); ambiguous words dropped.

    A class gets its seeds; the lemmas of the seeds' location senses (noun.location) and the
    antonyms of those lemmas, for the opposite class; and the lemmas (and similar adjectives)
    of a seed's head adjective sense whose antonym is a seed of the opposite class ("near" <->
    "far"), which keeps the spatial sense and drops e.g. the political one of "left".
    """
    wn = wordnet()
    direct: dict[str, set[str]] = {r: set(seeds) for r, seeds in DIRECTION_SEEDS.items()}
    similar: dict[str, set[str]] = {r: set() for r in DIRECTION_SEEDS}
    for rel, seeds in DIRECTION_SEEDS.items():
        opposite_seeds = set(DIRECTION_SEEDS[OPPOSITE[rel]])
        for seed in seeds:
            for s in wn.synsets(seed):
                lemmas = s.lemmas()
                if s.lexname() == "noun.location":
                    direct[rel] |= {lemma.name() for lemma in lemmas}
                    opposites = [a.synset() for x in lemmas for a in x.antonyms()]
                    direct[OPPOSITE[rel]] |= {x.name() for o in opposites for x in o.lemmas()}
                antonyms = {a.name() for x in lemmas for a in x.antonyms()}
                if s.pos() == "a" and antonyms & opposite_seeds:
                    direct[rel] |= {lemma.name() for lemma in lemmas}
                    similar[rel] |= {x.name() for t in s.similar_tos() for x in t.lemmas()}
    out: dict[str, str] = {}
    for tier in (direct, similar):  # a direct reading beats one through a similar adjective
        owner: dict[str, set[str]] = {}
        for rel, words in tier.items():
            for w in words:
                if "_" not in w and w.lower() not in out:
                    owner.setdefault(w.lower(), set()).add(rel)
        out.update({w: rels.pop() for w, rels in owner.items() if len(rels) == 1})
    return out


def direction_of(word: str) -> str | None:
    """The relation of one token, with WordNet's morphology ("nearer" -> "near")."""
    table = direction_words()
    if word in table:
        return table[word]
    for pos in ("a", "r", "n"):
        base = wordnet().morphy(word, pos)
        if base is not None and base in table:
            return table[base]
    return None
