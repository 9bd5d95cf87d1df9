"""Grammar rewrites of instructions for the Language perturbation.

LIBERO-Plus rewrites its instructions with an LLM into three kinds: paraphrase, common-sense
distraction and reasoning chain. We generate the same three kinds from a grammar built on the
HELD-OUT words of :mod:`progal.envs.vocabulary` (words never seen in training), so that a
rewrite tests generalisation to new wording, is exactly reproducible from a seed, and keeps
the task's meaning by construction (the test checks it on many rewrites with
:func:`meaning`, an independent reading of the text over the training and held-out lexicon).

The level is the distance from the training phrasing:

- ``paraphrase``: ``level`` edits. First held-out synonyms for up to ``level`` of the
  instruction's words (verbs, colours, sizes, categories, relations); the edits left over
  wrap the command in that many framing phrases ("could you", "for me", ...).
- ``distraction``: ``level`` common-sense clauses that name no object, colour, size or
  relation (weather, the room, the time of day), around a command whose verbs are held-out.
- ``reasoning``: a chain of ``level`` reasoning steps (survey, find each named entity in the
  command's order, check, plan) before "finally, <command>", with held-out words throughout.

Filler text never contains a lexicon word, and never a perturbation name or level (the
LIBERO-Plus prompt-leak bug): :data:`FILLER_TEXTS` is checked by the tests.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from progal.envs import vocabulary as V

REWRITE_KINDS: tuple[str, ...] = ("paraphrase", "distraction", "reasoning")

# kind of a lexicon entry -> (training surface forms, held-out surface forms) per value
_LEXICON_TABLES: dict[str, tuple[dict[str, tuple[str, ...]], dict[str, tuple[str, ...]]]] = {
    "category": (V.TRAIN_CATEGORY_WORDS, V.HELD_OUT_CATEGORY_WORDS),
    "colour": (V.TRAIN_COLOUR_WORDS, V.HELD_OUT_COLOUR_WORDS),
    "size": (V.TRAIN_SIZE_WORDS, V.HELD_OUT_SIZE_WORDS),
    "relation": (V.TRAIN_RELATION_WORDS, V.HELD_OUT_RELATION_WORDS),
    "verb": (
        {"grasp": V.TRAIN_GRASP_VERBS, "place_on": V.TRAIN_PLACE_VERBS},
        {"grasp": V.HELD_OUT_GRASP_VERBS, "place_on": V.HELD_OUT_PLACE_VERBS},
    ),
    "receptacle": ({r: (r,) for r in V.RECEPTACLES}, {}),
}


@dataclass(frozen=True)
class Token:
    """A lexicon phrase found in a text: its character span, kind and canonical value."""

    start: int
    end: int
    kind: str
    value: str
    held_out: bool


def _build_lexicon() -> dict[tuple[str, ...], tuple[str, str, bool]]:
    lexicon: dict[tuple[str, ...], tuple[str, str, bool]] = {}
    for kind, (train, held) in _LEXICON_TABLES.items():
        for held_out, table in ((False, train), (True, held)):
            for value, forms in table.items():
                for form in forms:
                    words = tuple(form.split())
                    if words in lexicon and lexicon[words][:2] != (kind, value):
                        raise ValueError(f"lexicon phrase {form!r} has two meanings")
                    lexicon[words] = (kind, value, held_out)
    return lexicon


LEXICON = _build_lexicon()
_MAX_PHRASE = max(len(words) for words in LEXICON)
_WORD = re.compile(r"[a-z]+")
_ONE = re.compile(r"\s+ones?\b", re.IGNORECASE)


def tokenize(text: str) -> list[Token]:
    """The lexicon phrases in ``text``, longest match first, left to right."""
    words = [(m.group(), m.start(), m.end()) for m in _WORD.finditer(text.lower())]
    tokens: list[Token] = []
    i = 0
    while i < len(words):
        for n in range(min(_MAX_PHRASE, len(words) - i), 0, -1):
            entry = LEXICON.get(tuple(w for w, _, _ in words[i : i + n]))
            if entry is not None:
                kind, value, held_out = entry
                tokens.append(Token(words[i][1], words[i + n - 1][2], kind, value, held_out))
                i += n
                break
        else:
            i += 1
    return tokens


@dataclass(frozen=True)
class Meaning:
    """What an instruction asks, read from its text: the task's content, not its wording.

    ``entities``: the distinct entity descriptions (size, colour, category; None where not
    said) in order of first mention; ``relations`` and ``actions`` in order.
    """

    entities: tuple[tuple[str | None, str | None, str | None], ...]
    relations: tuple[str, ...]
    actions: tuple[str, ...]


def meaning(text: str) -> Meaning:
    """Read the entities, relations and actions of ``text`` (training or held-out words).

    An entity is a run of size/colour words closed by a category or receptacle word, or by
    "one" ("the red one"). Repeated mentions of the same description count once.
    """
    entities: list[tuple[str | None, str | None, str | None]] = []
    relations: list[str] = []
    actions: list[str] = []
    size = colour = None
    lower = text.lower()
    for tok in tokenize(text):
        if tok.kind == "size":
            size = tok.value
        elif tok.kind == "colour":
            colour = tok.value
        elif tok.kind in ("category", "receptacle"):
            entity = (size, colour, tok.value)
            if entity not in entities:
                entities.append(entity)
            size = colour = None
        elif tok.kind == "relation":
            relations.append(tok.value)
        elif tok.kind == "verb":
            actions.append(tok.value)
        if tok.kind in ("size", "colour") and _ONE.match(lower, tok.end):
            entity = (size, colour, None)
            if entity not in entities:
                entities.append(entity)
            size = colour = None
    return Meaning(tuple(entities), tuple(relations), tuple(actions))


# ---- the grammar's filler: no lexicon word may appear in any of these ----------------------
FRAMES: tuple[tuple[str, str], ...] = (
    ("prefix", "please"),
    ("suffix", "for me"),
    ("prefix", "could you"),
    ("suffix", "when you are ready"),
    ("prefix", "now"),
    ("suffix", "without rushing"),
    ("prefix", "I would like you to"),
)
DISTRACTIONS: tuple[str, ...] = (
    "The window in the kitchen is open today.",
    "It might rain later this afternoon.",
    "Someone is playing music in the next room.",
    "The floor was cleaned this morning.",
    "Lunch will be served at noon.",
    "A phone is ringing somewhere down the hall.",
    "The heating has been on since dawn.",
    "Most people prefer a tidy workspace.",
    "The clock on the wall is running fast.",
    "Yesterday was a busy day in the lab.",
)
REASONING_OPENERS: tuple[str, ...] = (
    "First, look over everything you can see.",
    "Think about the task step by step.",
)
REASONING_CLOSERS: tuple[str, ...] = (
    "Check that nothing else fits that description.",
    "Plan a path for the arm that avoids everything else in reach.",
    "Make sure the gripper is open before you reach.",
    "Keep the motion slow and steady.",
)
FILLER_TEXTS: tuple[str, ...] = (
    tuple(text for _, text in FRAMES) + DISTRACTIONS + REASONING_OPENERS + REASONING_CLOSERS
)


def _substitute(text: str, tokens: list[Token], rng: np.random.Generator) -> str:
    """Replace each of ``tokens`` (spans of ``text``) by a random held-out synonym."""
    held_tables = {kind: held for kind, (_, held) in _LEXICON_TABLES.items()}
    for tok in sorted(tokens, key=lambda t: t.start, reverse=True):
        forms = held_tables[tok.kind][tok.value]
        text = text[: tok.start] + str(rng.choice(forms)) + text[tok.end :]
    return text


def _substitutable(tokens: list[Token]) -> list[Token]:
    return [t for t in tokens if not t.held_out and t.kind != "receptacle"]


def _sentence(text: str) -> str:
    text = text.strip()
    text = text[0].upper() + text[1:]
    if text[-1] in ".?!":
        return text
    return text + ("?" if text.lower().startswith("could you") else ".")


def _strip_end(text: str) -> str:
    return text.strip().rstrip(".?!")


def paraphrase(text: str, level: int, rng: np.random.Generator) -> str:
    """``level`` edits: held-out synonyms first, then framing phrases (module docstring)."""
    slots = _substitutable(tokenize(text))
    n_sub = min(level, len(slots))
    chosen = [slots[i] for i in sorted(rng.choice(len(slots), n_sub, replace=False))]
    core = _strip_end(_substitute(text, chosen, rng))
    core = core[0].lower() + core[1:]
    frames = FRAMES[: level - n_sub]
    prefix = " ".join(t for where, t in reversed(frames) if where == "prefix")
    suffix = " ".join(t for where, t in frames if where == "suffix")
    return _sentence(" ".join(p for p in (prefix, core, suffix) if p))


def _held_out_verbs(text: str, rng: np.random.Generator) -> str:
    tokens = tokenize(text)
    verbs = [t for t in _substitutable(tokens) if t.kind == "verb"]
    return _substitute(text, verbs or _substitutable(tokens)[:1], rng)


def distraction(text: str, level: int, rng: np.random.Generator) -> str:
    """``level`` entity-free clauses around the command (held-out verbs)."""
    clauses = [DISTRACTIONS[i] for i in rng.choice(len(DISTRACTIONS), level, replace=False)]
    n_before = int(rng.integers(0, level + 1))
    command = _sentence(_held_out_verbs(text, rng))
    return " ".join([*clauses[:n_before], command, *clauses[n_before:]])


def _noun_phrases(text: str) -> list[str]:
    """The surface noun phrases of ``text``: size/colour words and the closing noun."""
    phrases: list[str] = []
    start: int | None = None
    for tok in tokenize(text):
        if tok.kind in ("size", "colour"):
            start = tok.start if start is None else start
            one = _ONE.match(text, tok.end)
            if one:  # "the red one": no category word
                phrases.append(text[start : one.end()])
                start = None
        elif tok.kind in ("category", "receptacle"):
            phrases.append(text[tok.start if start is None else start : tok.end])
            start = None
        elif tok.kind in ("relation", "verb"):
            start = None
    return phrases


def reasoning(text: str, level: int, rng: np.random.Generator) -> str:
    """A chain of ``level`` steps, then "finally, <command>", all with held-out words."""
    tokens = _substitutable(tokenize(text))
    held = _substitute(text, tokens, rng)
    patterns = ("Find the {}.", "Then locate the {}.", "Also note where the {} is.")
    finds = [patterns[min(i, 2)].format(p) for i, p in enumerate(_noun_phrases(held))]
    opener = [REASONING_OPENERS[int(rng.integers(len(REASONING_OPENERS)))]]
    steps = (opener + finds + list(REASONING_CLOSERS))[:level]
    command = _strip_end(held)
    return " ".join([*steps, f"Finally, {command[0].lower() + command[1:]}."])


_REWRITERS = {"paraphrase": paraphrase, "distraction": distraction, "reasoning": reasoning}


def rewrite(text: str, kind: str, level: int, rng: np.random.Generator) -> str:
    """Rewrite ``text`` by ``kind`` (one of :data:`REWRITE_KINDS`) at ``level`` 1-5."""
    if kind not in _REWRITERS:
        raise ValueError(f"unknown rewrite kind {kind!r}: valid are {', '.join(REWRITE_KINDS)}")
    if not 1 <= level <= 5:
        raise ValueError(f"rewrite level {level!r} is not in 1..5")
    return _REWRITERS[kind](text, level, rng)
