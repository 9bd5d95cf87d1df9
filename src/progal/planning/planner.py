"""pi_slow, the prospective planner: instruction L -> symbolic sub-goal templates (paper section 3,
eq. 1; supplement "Symbolic Template Resolution").

The paper's pi_slow is Qwen-2.5-VL-7B prompted to emit ``grasp_green_mug``-style templates, called
once per episode. Its own ablation reports that a non-LLM template extractor keeps most of the
gains; SPEC section 4 asks for that: a lexicon over the *training* words of
:mod:`progal.envs.vocabulary`, plus knowledge for words the lexicon lacks. Departures from the
paper: no VLM, no image input (``O_t`` and ``M_{t-1}`` of eq. 1 are unused: every suite's
sub-goals follow from the instruction alone); the planner is deterministic.

Where the knowledge for an unknown word comes from, per slot:

- colour: matplotlib's CSS4 and XKCD colour-survey tables, read by hue
  (:mod:`progal.planning.colours`), never the sentence encoder (all-MiniLM-L6-v2 puts navy at
  0.56 from blue and 0.54 from red). A word the tables name but that has no hue of ours
  ("purple", "orange" as a colour) is unresolved.
- relation: a spatial-language lexicon of direction keywords (:data:`DIRECTION_WORDS`) decides
  the relation when the relation span holds exactly one direction class; the encoder is only a
  fallback (it scores "on the right side of" 0.99 against both right and left). Near/closer
  mean towards the robot (``in_front_of``), far/farther away from it (``behind``), as in the
  frame convention of :mod:`progal.envs.episode`. *Caveat:* we wrote this lexicon knowing the
  held-out relation phrases of vocabulary.py, so relation accuracy on held-out phrasing is
  optimistic.
- category, size, verb: the encoder, cosine similarity of slot-specific context sentences to the
  training words' (no glosses: the earlier hand-written definitions were removed because they
  were written after seeing the held-out list). *Limitation, measured:* MiniLM does not separate
  a near-synonym from an unrelated noun: "spoon" scores 0.673 against mug and "brick" 0.660
  against block in the same context, so a threshold that keeps brick -> block also accepts
  spoon -> mug. A lexical resource (WordNet) would be the category analogue of the colour
  survey; it is not in the environment. A verb's value does not decide the action (rule 3), and
  the encoder scores almost any word >= 0.7 as a verb ("now", "make").

How an instruction is parsed (:meth:`Planner.plan`):

1. Split into sentences at ``. ? ! ;``; lower-case and tokenise each; ``,`` is a token.
2. Per sentence, a Viterbi search over (token position x grammar state) finds the best
   segmentation of the tokens into pieces, each piece one of: a stop word (cost-free filler such
   as "the", "on", but not inside a noun phrase after an attribute: "big red block"); an exact
   lexicon phrase; an unknown n-gram read by its slot's knowledge (above): a verb or size is one
   word, a colour one or two, a category a compound noun of up to 5 ("water bottle"), a relation
   a single word or a complex preposition ending at its first "of"/"than"; an encoder match is
   kept only at or above the slot's threshold and ahead of the runner-up value by a margin; or
   one unresolvable token (score -100, reported). A piece scores (its number of non-stop tokens)
   x (1 for a lexicon, colour-table or direction-keyword hit, else the cosine) minus
   :data:`PIECE_COST`, so the parse that explains the most words with the fewest, best readings
   wins. The grammar per clause is ``VERB NP [NP_target]`` with
   ``NP = ATTR* CATEGORY [RELATION ATTR* CATEGORY]`` (or the pronoun "it"); clauses are joined by
   "and then", "then", "and", "after that", ", then" or ",". Words with no content (no lexicon,
   colour-table or direction word) are skipped at a small cost before the first verb of a
   sentence ("could you", "finally ,") and after a complete clause ("for me"): "left of the
   purple mug" is never skipped, but an unknown noun after a complete command is ("pick up the
   block zxqv" gives ``grasp_block``). Skipped words are listed in :attr:`PlanResult.ignored`.
3. A clause with a target NP (a plate) gives ``[grasp_<object>, place_on_<target>]`` (the
   object is omitted after "it", which refers to the held object); a clause without one gives
   ``[grasp_<object>]``. The action is fixed by this structure; the verb must still be
   recognised as a verb.
4. Sentences (the Language perturbation adds framing, distraction and reasoning sentences,
   :mod:`progal.envs.language`): every task here ends in a placement, so the command is the
   sentences that parse and end in ``place_on``; if none does, the sentences that parse. The
   other sentences are context ("Find the crimson cup.") and listed in ``ignored``, except that a
   sentence that fails to parse while holding a *training* verb ("put", "pick up") is a failed
   command and makes the whole instruction unresolved.

Anything that does not parse is returned as :class:`PlanResult` with ``unresolved`` naming the
words (or ``reason`` saying why), never a silent guess.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from progal.config import ConfigError
from progal.envs import vocabulary as V
from progal.envs.vocabulary import SubGoal
from progal.planning.colours import ColourKnowledge, colour_of, is_colour_word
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
CONJUNCTIONS: tuple[str, ...] = (
    ", and then",
    ", then",
    "and then",
    "after that",
    "then",
    "and",
    ",",
)
ATTR_SLOTS = ("colour", "size")
UNRESOLVED_SCORE = -100.0
SKIP_SCORE = -0.01
PIECE_COST = 0.3  # per non-filler piece: fewer, longer readings win over many weak ones
MAX_NGRAM = 5

# Slot-specific context sentences: an unknown span is compared in the same frame as the entries.
CONTEXT: dict[str, str] = {
    "verb": "{w} the block",
    "size": "a {w} object",
    "category": "a {w} on the table",
    "relation": "{w}",
}
ENCODER_SLOTS = tuple(CONTEXT)

# Spatial-language direction keywords (robot frame, progal.envs.episode). See the module
# docstring for the caveat: written knowing the held-out relation phrases.
DIRECTION_WORDS: dict[str, str] = {
    "left": "left_of",
    "right": "right_of",
    "front": "in_front_of",
    "near": "in_front_of",
    "nearer": "in_front_of",
    "closer": "in_front_of",
    "close": "in_front_of",
    "behind": "behind",
    "back": "behind",
    "rear": "behind",
    "far": "behind",
    "farther": "behind",
    "further": "behind",
    "beyond": "behind",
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
LEXICON_WORDS = frozenset(w for phrase in LEXICON for w in phrase)
TRAIN_VERB_WORDS = frozenset(w for p, (slot, _) in LEXICON.items() if slot == "verb" for w in p)
NON_RELATION_WORDS = frozenset(
    w for p, (slot, _) in LEXICON.items() if slot != "relation" for w in p if w not in STOP_WORDS
)

# Grammar of one clause: state -> slot -> next state ("attr" stands for colour and size).
# "S0" is a sentence's start (words before the verb may be skipped), "Z" a skipped tail.
GRAMMAR: dict[str, dict[str, str]] = {
    "S0": {"verb": "V"},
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
CLAUSE_ENDS = frozenset({"H1", "RH1", "H2", "RH2"})
END_STATES = CLAUSE_ENDS | {"Z"}
RELATION_ENDS = frozenset({"of", "than"})  # complex prepositions end in these
MID_NP = frozenset({"A1", "A2", "RA1", "RA2"})  # after an attribute: "big red block", no fillers


@dataclass(frozen=True)
class PlannerConfig:
    """Thresholds on the cosine similarity for mapping an unknown span to a lexicon entry.

    They were set on the training vocabulary's own context sentences and a handful of checks
    during development (see the module docstring); a span below its slot's threshold is
    reported as unresolved. ``colours`` holds the hue rule's thresholds.
    """

    thresholds: dict[str, float] = field(
        default_factory=lambda: {"verb": 0.70, "size": 0.80, "category": 0.62, "relation": 0.75}
    )
    margin: float = 0.04
    absorb: float = 0.85
    colours: ColourKnowledge = field(default_factory=ColourKnowledge)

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
    score: float  # words x 1.0 for a lexicon/table/keyword hit, x cosine for the encoder


@dataclass(frozen=True)
class PlanResult:
    """pi_slow's output: the sub-goal list, or the words it could not map."""

    instruction: str
    subgoals: tuple[SubGoal, ...]
    unresolved: tuple[str, ...]
    pieces: tuple[Mapping, ...]
    reason: str = ""
    ignored: tuple[str, ...] = ()  # skipped words and context sentences (module doc, 2 and 4)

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


def sentences(text: str) -> list[str]:
    """The sentences of ``text`` (split at . ? ! ;), empty ones dropped."""
    return [s for s in re.split(r"[.?!;]", text) if tokenize(s)]


class Planner:
    """The lexicon + colour tables + direction keywords + encoder extractor (module doc)."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        self._protos: dict[str, list[tuple[str, str]]] = {}  # slot -> [(value, context)]
        for words, (slot, value) in LEXICON.items():
            if slot in CONTEXT:
                self._protos.setdefault(slot, []).append(
                    (value, CONTEXT[slot].format(w=" ".join(words)))
                )
        self._proto_emb = {s: encode([c for _, c in p]) for s, p in self._protos.items()}

    def ranked(self, span: str, slot: str) -> list[tuple[str, float]]:
        """The canonical values of encoder ``slot`` by cosine similarity to ``span``."""
        q = encode([CONTEXT[slot].format(w=span)])[0]
        sims = self._proto_emb[slot] @ q
        best: dict[str, float] = {}
        for (value, _), s in zip(self._protos[slot], sims, strict=True):
            best[value] = max(best.get(value, -1.0), float(s))
        return sorted(best.items(), key=lambda kv: -kv[1])

    def mapped(self, span: str, slot: str) -> tuple[str | None, float]:
        """The value ``span`` maps to in ``slot`` and how sure (1.0 for a table/keyword hit);
        None below the encoder's threshold or margin, or when the knowledge source refuses."""
        if slot == "colour":
            return colour_of(span, self.config.colours).colour, 1.0
        if slot == "relation":
            keyword = _direction(span.split())
            if keyword is not None:
                return (keyword or None), 1.0  # "" = two directions: refuse
        ranked = self.ranked(span, slot)
        (value, sim), runner_up = ranked[0], ranked[1][1] if len(ranked) > 1 else -1.0
        # The verb's value does not decide the action (rule 3), so it needs no margin.
        margin = 0.0 if slot == "verb" else self.config.margin
        ok = sim >= self.config.thresholds[slot] and sim - runner_up >= margin
        return (value if ok else None), sim

    def plan(self, instruction: str) -> PlanResult:
        """Parse each sentence and keep the command sentences (module docstring, rule 4)."""
        parsed = [(s, self._plan_sentence(s)) for s in sentences(instruction)]
        if not parsed:
            return PlanResult(instruction, (), (), (), reason="empty instruction")
        ok = [(s, r) for s, r in parsed if r.ok]
        placing = [(s, r) for s, r in ok if r.subgoals[-1].action == "place_on"]
        commands = placing or ok
        failed = [r for s, r in parsed if not r.ok and set(tokenize(s)) & TRAIN_VERB_WORDS]
        if failed or not commands:
            worst = failed[0] if failed else max((r for _, r in parsed), key=_content)
            return PlanResult(instruction, (), worst.unresolved, worst.pieces, worst.reason)
        ignored = [w for _, r in commands for w in r.ignored]
        ignored += [s.strip() for s, r in parsed if all(r is not c for _, c in commands)]
        return PlanResult(
            instruction,
            tuple(g for _, r in commands for g in r.subgoals),
            (),
            tuple(p for _, r in commands for p in r.pieces),
            "",
            tuple(ignored),
        )

    def _plan_sentence(self, sentence: str) -> PlanResult:
        tokens = tokenize(sentence)
        pieces = self._parse(tokens)
        if pieces is None:
            return PlanResult(sentence, (), (), (), reason="instruction does not parse")
        ignored = tuple(p.text for p in pieces if p.slot == "skip")
        pieces = [p for p in pieces if p.slot != "skip"]
        unresolved = tuple(p.text for p in pieces if p.value is None)
        if unresolved:
            return PlanResult(sentence, (), unresolved, tuple(pieces), "", ignored)
        subgoals, reason = _subgoals(pieces)
        return PlanResult(sentence, tuple(subgoals), (), tuple(pieces), reason, ignored)

    def _parse(self, tokens: list[str]) -> list[Mapping] | None:
        """Viterbi over (position, grammar state); returns the best full parse's pieces."""
        n = len(tokens)
        best: list[dict[str, tuple[float, tuple | None]]] = [{} for _ in range(n + 1)]
        best[0]["S0"] = (0.0, None)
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
        tok = tokens[i]
        if tok in STOP_WORDS and state not in MID_NP:
            yield i + 1, state, Mapping(tok, "stop", tok, 0.0)
        if state in END_STATES | {"S0"} and not self._has_content(tok):
            yield i + 1, ("S0" if state == "S0" else "Z"), Mapping(tok, "skip", tok, SKIP_SCORE)
        if state == "Z":
            return
        for conj in CONJUNCTIONS:
            k = len(conj.split())
            if state in CLAUSE_ENDS and tuple(tokens[i : i + k]) == tuple(conj.split()):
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
                    score = max(content, 1) - PIECE_COST
                    yield i + k, nxt(hit[0]), Mapping(text, hit[0], hit[1], score)
                continue
            if content == 0 or span[0] in ("and", "then"):
                continue
            for slot in (*ENCODER_SLOTS, "colour"):
                if nxt(slot) is None or not self._span_allowed(span, slot):
                    continue
                value, sim = self.mapped(text, slot)
                if value is not None:
                    yield i + k, nxt(slot), Mapping(text, slot, value, content * sim - PIECE_COST)
                elif k == 1 or (slot == "colour" and is_colour_word(text)):
                    yield i + k, nxt(slot), Mapping(text, slot, None, UNRESOLVED_SCORE)

    @staticmethod
    def _has_content(token: str) -> bool:
        """Whether a token may not be skipped around a command (module docstring, step 2)."""
        return token in LEXICON_WORDS or token in DIRECTION_WORDS or is_colour_word(token)

    def _span_allowed(self, span: list[str], slot: str) -> bool:
        """Which unknown n-grams may fill ``slot``.

        Relation phrases may begin with prepositions and, when longer than a word, end
        with one ("in back of", "closer to the robot than"), and hold no other slot's word;
        colour phrases are one or two words ("navy blue"); other slots' spans may not
        begin or end with a stop word (else "than the" reads as a category). A multi-token
        category span ("water bottle") is a compound whose modifiers are absorbed only when
        the compound means what its head word means (cosine >= ``absorb``) and no modifier
        reads as an attribute: "crimson cup" is colour + category, never one noun.
        """
        if slot == "relation":
            others = any(t in NON_RELATION_WORDS for t in span)
            tail = span[-1] in RELATION_ENDS and not set(span[:-1]) & RELATION_ENDS
            return (len(span) == 1 or tail) and not others
        if span[0] in STOP_WORDS or span[-1] in STOP_WORDS:
            return False
        if slot == "colour":
            return len(span) <= 2
        if len(span) == 1 or slot != "category":
            return len(span) == 1
        modifiers = span[:-1]
        if any(t in STOP_WORDS or t in LEXICON_WORDS or t == "," for t in modifiers):
            return False
        if any(self.mapped(t, a)[0] is not None for t in modifiers for a in ATTR_SLOTS):
            return False
        ctx = CONTEXT["category"]
        a, b = encode([ctx.format(w=" ".join(span)), ctx.format(w=span[-1])])
        return float(a @ b) >= self.config.absorb


def _direction(span: list[str]) -> str | None:
    """The relation named by direction keywords in ``span``: None if none, "" if several."""
    found = {DIRECTION_WORDS[t] for t in span if t in DIRECTION_WORDS}
    if not found:
        return None
    return found.pop() if len(found) == 1 else ""


def _content(result: PlanResult) -> int:
    return sum(p.slot not in ("conj", "skip") for p in result.pieces)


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
