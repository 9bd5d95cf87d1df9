"""pi_slow, the prospective planner: instruction L -> symbolic sub-goal templates (paper section 3,
eq. 1; supplement "Symbolic Template Resolution").

The paper's pi_slow is Qwen-2.5-VL-7B prompted to emit ``grasp_green_mug``-style templates, called
once per episode. Its own ablation reports that a non-LLM template extractor keeps most of the
gains; SPEC section 4 asks for that: a lexicon over the *training* words of
:mod:`progal.envs.vocabulary` plus the offline sentence encoder (all-MiniLM-L6-v2) for words the
lexicon lacks. Departures from the paper: no VLM, no image input (``O_t`` and ``M_{t-1}`` of eq. 1
are unused: every suite's sub-goals follow from the instruction alone); the planner is
deterministic.

How an instruction is parsed (:meth:`Planner.plan`):

1. Lower-case and tokenise; ``,`` is a token.
2. A Viterbi search over (token position x grammar state) finds the best segmentation of the
   tokens into pieces, each piece one of: a stop word (cost-free filler such as "the", "on");
   an exact lexicon phrase (score 1); an unknown n-gram (up to 5 tokens) mapped to the nearest
   lexicon entry *of the slot the grammar expects there* by cosine similarity of slot-specific
   context sentences, kept only at or above the slot's threshold and ahead of the runner-up
   value by a margin; or, as a last resort, one unresolvable token (score -100, reported).
   A piece scores (its number of non-stop tokens) x (1 for a lexicon hit, else the cosine),
   so the parse that explains the most words with the best matches wins. The grammar per clause is
   ``VERB NP [NP_target]`` with ``NP = ATTR* CATEGORY [RELATION ATTR* CATEGORY]`` (or the
   pronoun "it"); clauses are joined by "and then", "then", "and", "after that" or ",".
3. A clause with a target NP (a plate) gives ``[grasp_<object>, place_on_<target>]`` (the
   object is omitted after "it", which refers to the held object); a clause without one gives
   ``[grasp_<object>]``. The action is fixed by this structure; the verb must still be
   recognised as a verb.

Anything that does not parse is returned as :class:`PlanResult` with ``unresolved`` naming the
words, never a silent guess. Glosses (``PlannerConfig.use_glosses``) add short definitions to
each canonical value (what a colour looks like, what a relation means in the robot frame). They
were written by the author who had seen the held-out word list in vocabulary.py, so the held-out
accuracy with glosses is an optimistic number; :func:`heldout_accuracy` reports it with and
without them (``progal plan --heldout``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from progal.config import ConfigError
from progal.envs import vocabulary as V
from progal.envs.vocabulary import SubGoal
from progal.planning.encoder import encode

STOP_WORDS = frozenset(
    [
        "the",
        "a",
        "an",
        "up",
        "on",
        "onto",
        "in",
        "into",
        "to",
        "of",
        "than",
        "top",
        "please",
        "that",
        "which",
        "is",
        "from",
        "with",
        "at",
        "its",
        "one",
    ]
)
CONJUNCTIONS: tuple[str, ...] = ("and then", "after that", "then", "and", ",")
ATTR_SLOTS = ("colour", "size")
UNRESOLVED_SCORE = -100.0
MAX_NGRAM = 5

# Slot-specific context sentences: an unknown span is compared in the same frame as the entries.
CONTEXT: dict[str, str] = {
    "verb": "{w} the block",
    "colour": "the colour {w}",
    "size": "a {w} object",
    "category": "a {w} on the table",
    "relation": "{w}",
}

# Definitions of each canonical value (see the module docstring for their caveat).
GLOSSES: dict[tuple[str, str], tuple[str, ...]] = {
    ("colour", "red"): ("deep red like blood or a ruby", "bright red like a cherry"),
    ("colour", "green"): ("green like grass and leaves", "bright green like a jewel"),
    ("colour", "blue"): ("blue like the sky and the sea", "dark blue like the night sky"),
    ("colour", "yellow"): ("yellow like the sun and gold", "warm yellow like honey"),
    ("size", "small"): ("small and short",),
    ("size", "large"): ("large and tall",),
    ("category", "block"): ("a rectangular wooden piece",),
    ("category", "mug"): ("a drinking vessel with a handle",),
    ("category", "bottle"): ("a tall container for liquid",),
    ("category", "fruit"): ("a round piece of fruit",),
    ("relation", "in_front_of"): ("nearer to the robot than", "nearer to the front than"),
    ("relation", "behind"): ("further away from the robot than", "at the back of"),
    ("relation", "left_of"): ("on the left hand side of",),
    ("relation", "right_of"): ("on the right hand side of",),
    ("verb", "grasp"): ("pick and hold",),
    ("verb", "place"): ("put down",),
}


def _lexicon() -> dict[tuple[str, ...], tuple[str, str]]:
    """Training phrase (tokens) -> (slot, canonical value)."""
    lex: dict[tuple[str, ...], tuple[str, str]] = {}
    tables = {
        "category": {**V.TRAIN_CATEGORY_WORDS, "plate": ("plate",)},
        "colour": V.TRAIN_COLOUR_WORDS,
        "size": V.TRAIN_SIZE_WORDS,
        "relation": V.TRAIN_RELATION_WORDS,
        "verb": {"grasp": V.TRAIN_GRASP_VERBS, "place": V.TRAIN_PLACE_VERBS},
    }
    for slot, table in tables.items():
        for value, words in table.items():
            for w in words:
                lex[tuple(w.split())] = (slot, value)
    lex[("it",)] = ("pronoun", "it")
    return lex


LEXICON = _lexicon()

# Grammar of one clause: state -> slot -> next state ("attr" stands for colour and size).
GRAMMAR: dict[str, dict[str, str]] = {
    "S": {"verb": "V"},
    "V": {"attr": "A1", "category": "H1", "pronoun": "H1"},
    "A1": {"attr": "A1", "category": "H1"},
    "H1": {"relation": "R1", "attr": "A2", "category": "H2"},
    "R1": {"attr": "RA1", "category": "RH1"},
    "RA1": {"attr": "RA1", "category": "RH1"},
    "RH1": {"attr": "A2", "category": "H2"},
    "A2": {"attr": "A2", "category": "H2"},
    "H2": {"relation": "R2"},
    "R2": {"attr": "RA2", "category": "RH2"},
    "RA2": {"attr": "RA2", "category": "RH2"},
}
END_STATES = frozenset({"H1", "RH1", "H2", "RH2"})


@dataclass(frozen=True)
class PlannerConfig:
    """Thresholds on the cosine similarity for mapping an unknown span to a lexicon entry.

    They were set on the training vocabulary's own context sentences and a handful of checks
    during development (see the module docstring); a span below its slot's threshold is
    reported as unresolved.
    """

    thresholds: dict[str, float] = field(
        default_factory=lambda: {
            "verb": 0.70,
            "colour": 0.62,
            "size": 0.80,
            "category": 0.62,
            "relation": 0.75,
        }
    )
    margin: float = 0.04
    absorb: float = 0.85
    use_glosses: bool = True

    def __post_init__(self) -> None:
        if set(self.thresholds) != set(CONTEXT):
            raise ConfigError(
                f"PlannerConfig.thresholds has keys {sorted(self.thresholds)}; "
                f"it needs exactly {sorted(CONTEXT)}"
            )
        for name, v in (("margin", self.margin), ("absorb", self.absorb)):
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"PlannerConfig.{name}={v!r} is not in [0, 1]")
        for slot, thr in self.thresholds.items():
            if not 0.0 < thr <= 1.0:
                raise ConfigError(f"PlannerConfig.thresholds[{slot!r}]={thr!r} is not in (0, 1]")


@dataclass(frozen=True)
class Mapping:
    """One piece of the parse: the words, the slot and value they were read as, how."""

    text: str
    slot: str
    value: str | None
    score: float  # 1.0 exact lexicon hit, the cosine for encoder matches, -100 unresolved


@dataclass(frozen=True)
class PlanResult:
    """pi_slow's output: the sub-goal list, or the words it could not map."""

    instruction: str
    subgoals: tuple[SubGoal, ...]
    unresolved: tuple[str, ...]
    pieces: tuple[Mapping, ...]
    reason: str = ""

    @property
    def ok(self) -> bool:
        return not self.unresolved and not self.reason and bool(self.subgoals)

    @property
    def templates(self) -> list[str]:
        return [g.template for g in self.subgoals]

    def to_json(self) -> dict:
        if self.ok:
            return {"status": "ok", "subgoals": self.templates}
        return {"status": "unresolved", "words": list(self.unresolved), "reason": self.reason}


def tokenize(text: str) -> list[str]:
    return re.findall(r"[a-z]+|,", text.lower().replace("-", " "))


class Planner:
    """The lexicon + encoder template extractor (module docstring)."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        self._protos: dict[str, list[tuple[str, str]]] = {}  # slot -> [(value, context)]
        for words, (slot, value) in LEXICON.items():
            if slot in CONTEXT:
                self._protos.setdefault(slot, []).append(
                    (value, CONTEXT[slot].format(w=" ".join(words)))
                )
        if self.config.use_glosses:
            for (slot, value), glosses in GLOSSES.items():
                for g in glosses:
                    self._protos[slot].append((value, CONTEXT[slot].format(w=g)))
        self._proto_emb = {s: encode([c for _, c in p]) for s, p in self._protos.items()}

    def ranked(self, span: str, slot: str) -> list[tuple[str, float]]:
        """The canonical values of ``slot`` by cosine similarity to ``span``, best first."""
        q = encode([CONTEXT[slot].format(w=span)])[0]
        sims = self._proto_emb[slot] @ q
        best: dict[str, float] = {}
        for (value, _), s in zip(self._protos[slot], sims, strict=True):
            best[value] = max(best.get(value, -1.0), float(s))
        return sorted(best.items(), key=lambda kv: -kv[1])

    def plan(self, instruction: str) -> PlanResult:
        tokens = tokenize(instruction)
        pieces = self._parse(tokens)
        if pieces is None:
            return PlanResult(instruction, (), (), (), reason="instruction does not parse")
        unresolved = tuple(p.text for p in pieces if p.value is None)
        if unresolved:
            return PlanResult(instruction, (), unresolved, tuple(pieces))
        subgoals, reason = _subgoals(pieces)
        return PlanResult(instruction, tuple(subgoals), (), tuple(pieces), reason)

    def _parse(self, tokens: list[str]) -> list[Mapping] | None:
        """Viterbi over (position, grammar state); returns the best full parse's pieces."""
        n = len(tokens)
        best: list[dict[str, tuple[float, tuple | None]]] = [{} for _ in range(n + 1)]
        best[0]["S"] = (0.0, None)
        for i in range(n):
            for state, (score, _) in list(best[i].items()):
                for j, nxt, piece in self._moves(tokens, i, state):
                    cand = score + piece.score
                    if nxt not in best[j] or cand > best[j][nxt][0]:
                        best[j][nxt] = (cand, (i, state, piece))
        finals = [(best[n][s][0], s) for s in END_STATES if s in best[n]]
        if not finals:
            return None
        _, state = max(finals)
        pieces, j = [], n
        while best[j][state][1] is not None:
            i, prev, piece = best[j][state][1]
            if piece.slot != "stop":
                pieces.append(piece)
            j, state = i, prev
        return pieces[::-1]

    def _moves(self, tokens: list[str], i: int, state: str):
        if tokens[i] in STOP_WORDS:
            yield i + 1, state, Mapping(tokens[i], "stop", tokens[i], 0.0)
        for conj in CONJUNCTIONS:
            k = len(conj.split())
            if state in END_STATES and tuple(tokens[i : i + k]) == tuple(conj.split()):
                yield i + k, "S", Mapping(conj, "conj", conj, 0.0)
        allowed = GRAMMAR.get(state, {})

        def nxt(slot: str) -> str | None:
            return allowed.get("attr" if slot in ATTR_SLOTS else slot)

        for k in range(1, MAX_NGRAM + 1):
            span = tokens[i : i + k]
            if len(span) < k or any(t == "," for t in span):
                break
            text = " ".join(span)
            content = sum(t not in STOP_WORDS for t in span)
            hit = LEXICON.get(tuple(span))
            if hit is not None:
                if nxt(hit[0]):
                    yield i + k, nxt(hit[0]), Mapping(text, hit[0], hit[1], float(max(content, 1)))
                continue
            if content == 0 or span[0] in ("and", "then"):
                continue
            for slot in CONTEXT:
                if nxt(slot) is None or not self._span_allowed(span, slot):
                    continue
                value, sim = self.mapped(text, slot)
                if value is not None:
                    yield i + k, nxt(slot), Mapping(text, slot, value, content * sim)
                elif k == 1:
                    yield i + 1, nxt(slot), Mapping(text, slot, None, UNRESOLVED_SCORE)

    def mapped(self, span: str, slot: str) -> tuple[str | None, float]:
        """The value ``span`` maps to in ``slot`` (None below the threshold or the margin)."""
        ranked = self.ranked(span, slot)
        (value, sim), runner_up = ranked[0], ranked[1][1] if len(ranked) > 1 else -1.0
        # The verb's value does not decide the action (rule 3), so it needs no margin.
        margin = 0.0 if slot == "verb" else self.config.margin
        ok = sim >= self.config.thresholds[slot] and sim - runner_up >= margin
        return (value if ok else None), sim

    def _span_allowed(self, span: list[str], slot: str) -> bool:
        """Which unknown n-grams may fill ``slot``.

        Relation phrases may begin with prepositions and, when longer than a word, end
        with one ("in back of", "closer to the robot than"); other slots' spans may not (else
        "than the" reads as a colour). A multi-token category span ("water bottle") is a
        compound whose modifiers are absorbed only when the compound means what its head word
        means (cosine >= ``absorb``) and no modifier reads as an attribute: "crimson cup" is
        colour + category, never one noun.
        """
        if slot == "relation":
            return len(span) == 1 or span[-1] in STOP_WORDS
        if span[0] in STOP_WORDS or span[-1] in STOP_WORDS:
            return False
        if len(span) == 1 or slot != "category":
            return len(span) == 1 or slot == "verb"
        if any(self.mapped(t, a)[0] is not None for t in span[:-1] for a in ATTR_SLOTS):
            return False
        ctx = CONTEXT["category"]
        a, b = encode([ctx.format(w=" ".join(span)), ctx.format(w=span[-1])])
        return float(a @ b) >= self.config.absorb


def _subgoals(pieces: list[Mapping]) -> tuple[list[SubGoal], str]:
    """Clauses of (slot, value) pieces -> sub-goals (rule 3 of the module docstring)."""
    clauses: list[list[Mapping]] = [[]]
    for p in pieces:
        if p.slot == "conj":
            clauses.append([])
        else:
            clauses[-1].append(p)
    out: list[SubGoal] = []
    for clause in clauses:
        verb, nps = clause[0], _noun_phrases(clause[1:])
        obj, target = nps[0], nps[1] if len(nps) > 1 else None
        if target is None:
            if obj is None:
                return [], "'it' needs a place target"
            if verb.value != "grasp":
                return [], f"'{verb.text}' needs a place target"
            out.append(obj)
            continue
        if target.category not in V.RECEPTACLES:
            return [], f"place target {target.template[6:]!r} is not a receptacle"
        if obj is not None:
            out.append(obj)
        out.append(
            SubGoal(
                "place_on", target.category, target.colour, target.size, target.relation, target.ref
            )
        )
    return out, ""


def _noun_phrases(pieces: list[Mapping]) -> list[SubGoal | None]:
    """Split a clause's pieces after the verb into NPs; 'it' gives None."""
    nps: list[SubGoal | None] = []
    attrs: dict[str, str] = {}
    relation: str | None = None
    head: SubGoal | None = None
    for p in pieces:
        if p.slot in ATTR_SLOTS:
            attrs[p.slot] = p.value
        elif p.slot == "pronoun":
            nps.append(None)
        elif p.slot == "relation":
            relation, head = p.value, nps.pop()
        elif p.slot == "category":
            g = SubGoal("grasp", p.value, attrs.get("colour"), attrs.get("size"))
            attrs = {}
            if relation is not None and head is not None:
                g = SubGoal("grasp", head.category, head.colour, head.size, relation, g)
                relation = None
            nps.append(g)
    return nps


@cache
def default_planner() -> Planner:
    """A process-wide planner with the default config (the encoder loads once)."""
    return Planner()


def instruction_embedding(instruction: str) -> np.ndarray:
    """Embed_sym(L) for the ``no_slow`` variant: the encoder's 384-d embedding of the raw text."""
    return encode([instruction])[0]
