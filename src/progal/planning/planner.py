"""pi_slow, the prospective planner: instruction L -> symbolic sub-goal templates (paper section 3,
eq. 1; supplement "Symbolic Template Resolution").

The paper's pi_slow is Qwen-2.5-VL-7B prompted to emit ``grasp_green_mug``-style templates, called
once per episode. Its own ablation reports that a non-LLM template extractor keeps most of the
gains; this is that extractor: a lexicon over the *training* words of
:mod:`progal.envs.vocabulary`, plus general-purpose knowledge for words the lexicon lacks.
Departures from the paper: no VLM; the image input (``O_t`` of eq. 1) is read only through the
GSM's entities, and only to close a sub-goal whose noun is none of our categories (rule 5);
``M_{t-1}`` is unused; the planner is deterministic.

What the planner knows is the training vocabulary and general resources, nothing else: it
never reads the held-out word lists of the Language perturbation, and a test
(``tests/test_planner_sealed.py``) fails if planning code names them or any word only they
contain. Where the knowledge for an unknown word comes from, per slot:

- colour: matplotlib's CSS4 and XKCD colour-survey tables read by hue
  (:mod:`progal.planning.colours`), and WordNet's colour hierarchy
  (:func:`progal.planning.lexical.colour_noun_of`). The two are combined by
  :meth:`Planner.colour`: two sources that name different colours are refused; where the
  tables give no hue of ours (between two of them, or too pale) WordNet's filing decides
  (chosen on the tuning half of the sealed lexicon: WordNet files teal under green, which the
  hue rule leaves between green and blue); otherwise the source that speaks decides.
- category, size, verb, relation: WordNet 3.0 (:mod:`progal.planning.lexical`): the is-a
  hierarchy under the sense each training noun has in our scenes, the adjective clusters of
  small and large, WordNet's verbs, and direction words from the location senses of the
  training direction words. The sentence encoder is no longer asked to map a word to a value:
  all-MiniLM-L6-v2 does not separate a near-synonym from an unrelated noun ("spoon" scored 0.673
  against mug, above a true synonym of block), so a threshold on it trades refusals for silent
  errors. It only decides whether a compound noun means what its head word means (``absorb``).

How an instruction is parsed (:meth:`Planner.plan`):

1. Split into sentences at ``. ? ! ;``; lower-case and tokenise each; ``,`` is a token.
2. Per sentence, a Viterbi search over (token position x grammar state) finds the best
   segmentation of the tokens into pieces, each piece one of: a stop word (cost-free filler such
   as "the", "on", but not inside a noun phrase after an attribute: "large red block"); an exact
   lexicon phrase; an unknown n-gram read by its slot's knowledge (above): a verb is one word or
   a two-word phrasal verb WordNet lists, a size one word, a colour one or two, a category a
   compound noun of up to 5 words, a relation a single word or a complex preposition ending
   at its first "of"/"than"; or one unresolvable token (score -100, reported). A piece scores
   (its number of non-stop tokens) x 1 minus :data:`PIECE_COST`, so the parse that explains the
   most words with the fewest readings wins. The grammar per clause is
   ``VERB NP [NP_target]`` with ``NP = ATTR* CATEGORY [RELATION ATTR* CATEGORY]`` (or the
   pronoun "it"); clauses are joined by "and then", "then", "and", "after that", ", then" or
   ",". Words with no content (no lexicon, colour-table or direction word) are skipped at a
   small cost before the first verb of a sentence ("could you", "finally ,") and after a
   complete clause ("for me"): an unknown noun after a complete command is skipped ("pick up
   the block zxqv" gives ``grasp_block``). Skipped words are listed in
   :attr:`PlanResult.ignored`.
3. A clause with a target NP (a plate) gives ``[grasp_<object>, place_on_<target>]`` (the
   object is omitted after "it", which refers to the held object); a clause without one gives
   ``[grasp_<object>]`` unless its verb is a place verb. The action is fixed by this structure.
4. Sentences (the Language perturbation adds framing, distraction and reasoning sentences,
   :mod:`progal.envs.language`): every task here ends in a placement, so the command is the
   sentences that parse and end in ``place_on``; if none does, the sentences that parse. The
   other sentences are context and listed in ``ignored``, except that a sentence that fails to
   parse while holding a *training* verb ("put", "pick up") is a failed command and makes the
   whole instruction unresolved, and so is one that names the plate, unless it is *plate
   context*: it names only the plate, with no command verb ("Then locate the red plate."): no
   object word of ours (lexicon or WordNet), no "it", no place verb (WordNet's troponyms of
   the training place verbs' sense), every colour it reads one a place target of the command
   may have, and some command sentence places. A plate sentence beside a command that does not
   place may carry the target, so it stays a failed command.
5. A noun that WordNet files under none of our categories, but whose most frequent sense is a
   physical thing (:func:`progal.planning.lexical.is_object_noun`; one word or a WordNet
   compound), leaves its sub-goal *open* (category unknown) when the rest of the sentence
   parses: :attr:`PlanResult.needs_scene`, with the noun in ``unresolved``. The planner alone
   never guesses it; :meth:`PlanResult.bind` closes it by elimination over the perceived
   entities, the supplement's attribute filter Gamma(s_t) applied without the category, and
   only when the instruction's other words (colour, size, relation) pick out exactly one
   object (:mod:`progal.planning.elimination`). This is where eq. 1's O_t enters pi_slow:
   the agent binds at the first frame its GSM perceives entities; anything else: [CLARIFY].

Anything that does not parse is returned as :class:`PlanResult` with ``unresolved`` naming the
words (or ``reason`` saying why), never a silent guess.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from progal.config import ConfigError
from progal.envs import vocabulary as V
from progal.envs.vocabulary import SubGoal
from progal.planning.colours import ColourKnowledge, colour_of, is_colour_word
from progal.planning.elimination import OpenGoal, SceneEntity, eliminate
from progal.planning.encoder import encode
from progal.planning.lexical import (
    category_of,
    colour_noun_of,
    direction_of,
    is_object_noun,
    size_of,
    verb_of,
)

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

KNOWLEDGE_SLOTS = ("verb", "size", "category", "relation", "colour")
MAX_VERB_WORDS = 2  # phrasal verbs WordNet lists ("put_down"); longer verbs are lexicon phrases
CATEGORY_CONTEXT = "a {w} on the table"  # the encoder's frame for the compound-noun test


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
RECEPTACLE_WORDS = frozenset(
    w
    for p, (slot, value) in LEXICON.items()
    if slot == "category" and value in V.RECEPTACLES
    for w in p
)
COMMAND_WORDS = TRAIN_VERB_WORDS | RECEPTACLE_WORDS  # a sentence holding one is a command
NO_SKIP = frozenset({"and", "then"})  # skipping across a conjunction would lose a clause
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
MID_NP = frozenset({"A1", "A2", "RA1", "RA2"})  # after an attribute: "large red block", no fillers


@dataclass(frozen=True)
class PlannerConfig:
    """The planner's two tunable rules, decided on the tuning half of the sealed lexicon.

    ``absorb``: the cosine (sentence encoder) at or above which a compound noun unknown to
    WordNet ("plastic block") reads as its head word; ``colours``: the hue rule's thresholds.
    """

    absorb: float = 0.85
    colours: ColourKnowledge = field(default_factory=ColourKnowledge)

    def __post_init__(self) -> None:
        if not 0.0 <= self.absorb <= 1.0:
            raise ConfigError(f"PlannerConfig.absorb={self.absorb!r} is not in [0, 1]")


@dataclass(frozen=True)
class Mapping:
    """One piece of the parse: the words, the slot and value they were read as, how."""

    text: str
    slot: str
    value: str | None
    score: float  # non-stop words x 1.0, minus PIECE_COST


@dataclass(frozen=True)
class PlanResult:
    """pi_slow's output: the sub-goal list, or the words it could not map."""

    instruction: str
    subgoals: tuple[SubGoal, ...]
    unresolved: tuple[str, ...]
    pieces: tuple[Mapping, ...]
    reason: str = ""
    ignored: tuple[str, ...] = ()  # skipped words and context sentences (module doc, 2 and 4)
    # the sub-goals as worded, when a noun is none of our categories (module doc, 5)
    open_goals: tuple[OpenGoal, ...] = ()

    @property
    def ok(self) -> bool:
        return not self.unresolved and not self.reason and bool(self.subgoals)

    @property
    def needs_scene(self) -> bool:
        """Parsed, but a noun is none of our categories: :meth:`bind` decides by elimination."""
        return bool(self.open_goals) and not self.reason and not self.subgoals

    @property
    def eliminated(self) -> bool:
        """Whether the sub-goals were closed by elimination over a scene."""
        return self.ok and bool(self.open_goals)

    @property
    def templates(self) -> list[str]:
        return [g.template for g in self.subgoals]

    def bind(self, scene: Sequence[SceneEntity]) -> PlanResult:
        """Close the open sub-goals against the perceived entities (Gamma(s_t) without the
        category, :mod:`progal.planning.elimination`); unchanged unless :attr:`needs_scene`."""
        if not self.needs_scene:
            return self
        subgoals, why = eliminate(self.open_goals, scene)
        unresolved = () if subgoals else self.unresolved
        return dataclasses.replace(self, subgoals=subgoals, unresolved=unresolved, reason=why)

    def to_json(self) -> dict:
        if self.ok:
            out: dict = {"status": "ok", "subgoals": self.templates}
            if self.open_goals:
                out["eliminated"] = [n for g in self.open_goals for n in g.nouns]
            return out
        if self.needs_scene:
            return {
                "status": "needs_scene",
                "subgoals": [g.template for g in self.open_goals],
                "words": list(self.unresolved),
                "reason": "resolved by elimination over the scene's entities",
            }
        return {"status": "unresolved", "words": list(self.unresolved), "reason": self.reason}


def tokenize(text: str) -> list[str]:
    return re.findall(r"[a-z]+|,", text.lower().replace("-", " "))


def sentences(text: str) -> list[str]:
    """The sentences of ``text`` (split at . ? ! ;), empty ones dropped."""
    return [s for s in re.split(r"[.?!;]", text) if tokenize(s)]


class Planner:
    """The lexicon + colour tables + WordNet extractor (module docstring)."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()

    def colour(self, span: str) -> str | None:
        """Colour tables and WordNet combined (module docstring): refuse on any conflict."""
        table = colour_of(span, self.config.colours)
        net = colour_noun_of(span).value
        if table.entry is None:
            return net
        if table.colour is None:
            return net  # a hue between two of ours, or no hue: WordNet's filing decides
        return table.colour if net in (None, table.colour) else None

    def mapped(self, span: str, slot: str) -> str | None:
        """The value ``span`` maps to in ``slot``, or None when the knowledge refuses."""
        words = span.split()
        if slot == "colour":
            return self.colour(span)
        if slot == "relation":
            return _direction(words) or None  # "" = two directions: refuse
        if slot == "size":
            return size_of(span).value
        if slot == "verb":
            reading = verb_of(span)
            return (
                None
                if reading.value is None
                else ("place" if reading.value == "place" else "grasp")
            )
        reading = category_of(span)
        if reading.known or len(words) == 1:
            return reading.value
        head = LEXICON.get((words[-1],))
        if head is not None and head[0] == "category":
            return head[1]
        return category_of(words[-1]).value

    def plan(self, instruction: str) -> PlanResult:
        """Parse each sentence and keep the command sentences (module docstring, rule 4)."""
        parsed = [(s, self._plan_sentence(s)) for s in sentences(instruction)]
        if not parsed:
            return PlanResult(instruction, (), (), (), reason="empty instruction")
        good = [(s, r) for s, r in parsed if r.ok or r.needs_scene]
        placing = [(s, r) for s, r in good if _goals_of(r)[-1].action == "place_on"]
        commands = placing or good
        targets = [g for _, r in placing for g in _goals_of(r) if g.action == "place_on"]
        failed = [
            r
            for s, r in parsed
            if not (r.ok or r.needs_scene) and self._failed_command(tokenize(s), targets)
        ]
        if failed or not commands:
            worst = failed[0] if failed else max((r for _, r in parsed), key=_content)
            return PlanResult(instruction, (), worst.unresolved, worst.pieces, worst.reason)
        ignored = [w for _, r in commands for w in r.ignored]
        ignored += [s.strip() for s, r in parsed if all(r is not c for _, c in commands)]
        pieces = tuple(p for _, r in commands for p in r.pieces)
        if any(r.needs_scene for _, r in commands):
            goals = tuple(g for _, r in commands for g in _goals_of(r))
            unresolved = tuple(w for _, r in commands for w in r.unresolved)
            return PlanResult(instruction, (), unresolved, pieces, "", tuple(ignored), goals)
        subgoals = tuple(g for _, r in commands for g in r.subgoals)
        return PlanResult(instruction, subgoals, (), pieces, "", tuple(ignored))

    def _failed_command(self, tokens: list[str], targets: list[OpenGoal]) -> bool:
        """Whether a sentence that gives no sub-goals makes the instruction unresolved
        (module docstring, rule 4): it holds a training verb, or it names the plate and is not
        plate context (:meth:`_plate_context`)."""
        if set(tokens) & TRAIN_VERB_WORDS:
            return True
        if not set(tokens) & RECEPTACLE_WORDS:
            return False
        return not self._plate_context(tokens, targets)

    def _plate_context(self, tokens: list[str], targets: list[OpenGoal]) -> bool:
        """A sentence that names only the plate, with no command verb, beside a command that
        places: no object (a category word of ours, by the lexicon or WordNet, or "it"), no
        place verb (WordNet's troponyms of the training place verbs' sense), and every colour
        it reads is one a place target of the command may have. Anything else that names the
        plate may be the command itself, so it stays a failed command."""
        if not targets or "it" in tokens:
            return False
        for t in tokens:
            if t in STOP_WORDS or t == ",":
                continue
            hit = LEXICON.get((t,))
            if hit is not None and hit[0] == "category" and hit[1] not in V.RECEPTACLES:
                return False
            if hit is None and category_of(t).value in V.CATEGORIES:
                return False
            if verb_of(t).value == "place":
                return False
            if is_colour_word(t) or colour_noun_of(t).known:
                c = self.colour(t)
                if c is None or not any(g.colour in (None, c) for g in targets):
                    return False
        return True

    def _plan_sentence(self, sentence: str) -> PlanResult:
        tokens = tokenize(sentence)
        pieces = self._parse(tokens)
        if pieces is None:
            return PlanResult(sentence, (), (), (), reason="instruction does not parse")
        ignored = tuple(p.text for p in pieces if p.slot == "skip")
        pieces = [p for p in pieces if p.slot != "skip"]
        unresolved = tuple(p.text for p in pieces if p.value is None)
        if unresolved:
            if all(self._unknown_noun(p) for p in pieces if p.value is None):
                goals, reason = _goals(pieces)
                if goals and not reason:  # rule 5: the scene decides
                    return PlanResult(
                        sentence, (), unresolved, tuple(pieces), "", ignored, tuple(goals)
                    )
            return PlanResult(sentence, (), unresolved, tuple(pieces), "", ignored)
        goals, reason = _goals(pieces)
        subgoals = () if reason else tuple(g.closed() for g in goals)
        return PlanResult(sentence, subgoals, (), tuple(pieces), reason, ignored)

    @staticmethod
    def _unknown_noun(piece: Mapping) -> bool:
        """A category piece whose noun WordNet files under none of our categories but whose
        most frequent sense is a physical thing (rule 5): never an attribute noun ("purple"),
        a size or direction word, nor a token WordNet lacks."""
        text = piece.text
        return (
            piece.slot == "category"
            and is_object_noun(text)
            and size_of(text).value is None
            and not any(direction_of(w) for w in text.split())
        )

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
        if state in END_STATES | {"S0"} and not self._has_content(tok) and tok not in NO_SKIP:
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

        munch = self._longest_compound(tokens, i)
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
            for slot in KNOWLEDGE_SLOTS:
                if nxt(slot) is None or not self._span_allowed(span, slot):
                    continue
                if slot == "category" and k < munch:
                    continue  # a WordNet compound starts here: its head alone is not the noun
                value = self.mapped(text, slot)
                if value is not None:
                    yield i + k, nxt(slot), Mapping(text, slot, value, content - PIECE_COST)
                elif (
                    k == 1
                    or (slot == "colour" and is_colour_word(text))
                    or (slot == "category" and k == munch)  # a compound none of ours
                ):
                    yield i + k, nxt(slot), Mapping(text, slot, None, UNRESOLVED_SCORE)

    @staticmethod
    def _longest_compound(tokens: list[str], i: int) -> int:
        """The length of the longest WordNet compound noun (>= 2 words) at ``i``, else 0.

        Longest match: a compound is one noun, so its first word alone (which WordNet may file
        under one of our categories: a bean is a fruit) may not be read there, even when the
        compound itself is refused.
        """
        for k in range(min(MAX_NGRAM, len(tokens) - i), 1, -1):
            span = tokens[i : i + k]
            if "," not in span and not set(span) & STOP_WORDS and category_of(" ".join(span)).known:
                return k
        return 0

    @staticmethod
    def _has_content(token: str) -> bool:
        """Whether a token may not be skipped around a command (module docstring, step 2)."""
        return token in LEXICON_WORDS or direction_of(token) is not None or is_colour_word(token)

    def _span_allowed(self, span: list[str], slot: str) -> bool:
        """Which unknown n-grams may fill ``slot``.

        Relation phrases may begin with prepositions and, when longer than a word, end
        with one ("at the rear of", "nearer to the camera than"), and hold no other slot's
        word; colour phrases are one or two words ("sky blue"); other slots' spans may not
        begin or end with a stop word (else "than the" reads as a category). A multi-token
        category span ("beer bottle") is a compound whose modifiers are absorbed only when
        the compound means what its head word means (cosine >= ``absorb``) and no modifier
        reads as an attribute: "vermilion mug" is colour + category, never one noun.
        """
        if slot == "relation":
            others = any(t in NON_RELATION_WORDS for t in span)
            tail = span[-1] in RELATION_ENDS and not set(span[:-1]) & RELATION_ENDS
            return (len(span) == 1 or tail) and not others
        if span[0] in STOP_WORDS or span[-1] in STOP_WORDS:
            return False
        if slot == "colour":
            return len(span) <= 2
        if slot == "verb":
            return len(span) == 1 or (len(span) <= MAX_VERB_WORDS and verb_of(" ".join(span)).known)
        if len(span) == 1 or slot != "category":
            return len(span) == 1
        if category_of(" ".join(span)).known:
            return True  # a compound WordNet lists ("beer mug")
        modifiers = span[:-1]
        if any(t in STOP_WORDS or t in LEXICON_WORDS or t == "," for t in modifiers):
            return False
        if any(is_colour_word(t) or colour_noun_of(t).known for t in modifiers):
            return False  # a colour word, even one we refuse, is never part of a noun
        if any(size_of(t).value is not None for t in modifiers):
            return False
        ctx = CATEGORY_CONTEXT
        a, b = encode([ctx.format(w=" ".join(span)), ctx.format(w=span[-1])])
        return float(a @ b) >= self.config.absorb


def _direction(span: list[str]) -> str | None:
    """The relation named by direction words in ``span``: None if none, "" if several."""
    found = {d for d in map(direction_of, span) if d is not None}
    if not found:
        return None
    return found.pop() if len(found) == 1 else ""


def _content(result: PlanResult) -> int:
    return sum(p.slot not in ("conj", "skip") for p in result.pieces)


def _goals_of(result: PlanResult) -> tuple[OpenGoal, ...]:
    return result.open_goals or tuple(OpenGoal.of(g) for g in result.subgoals)


def _goals(pieces: list[Mapping]) -> tuple[list[OpenGoal], str]:
    """Clauses of (slot, value) pieces -> sub-goals, open where a noun is none of our categories
    (rules 3 and 5 of the module docstring)."""
    clauses: list[list[Mapping]] = [[]]
    for p in pieces:
        if p.slot == "conj":
            clauses.append([])
        else:
            clauses[-1].append(p)
    out: list[OpenGoal] = []
    for clause in clauses:
        verb, nps = clause[0], _noun_phrases(clause[1:])
        obj, target = nps[0], nps[1] if len(nps) > 1 else None
        if target is None:
            if obj is None:
                return [], "'it' needs a place target"
            if verb.value != "grasp":
                return [], f"'{verb.text}' needs a place target"
            if obj.category in V.RECEPTACLES:
                return [], "a plate is a place target, not an object to grasp"
            out.append(obj)
            continue
        if target.category is not None and target.category not in V.RECEPTACLES:
            return [], f"place target {target.template[6:]!r} is not a receptacle"
        if obj is not None and obj.category in V.RECEPTACLES:
            return [], "a plate is a place target, not an object to grasp"
        if obj is not None:
            out.append(obj)
        out.append(dataclasses.replace(target, action="place_on"))
    return out, ""


def _noun_phrases(pieces: list[Mapping]) -> list[OpenGoal | None]:
    """Split a clause's pieces after the verb into NPs; 'it' gives None."""
    nps: list[OpenGoal | None] = []
    attrs: dict[str, str] = {}
    relation: str | None = None
    head: OpenGoal | None = None
    for p in pieces:
        if p.slot in ATTR_SLOTS:
            attrs[p.slot] = p.value
        elif p.slot == "pronoun":
            nps.append(None)
        elif p.slot == "relation":
            relation, head = p.value, nps.pop()
        elif p.slot == "category":
            noun = p.text if p.value is None else ""
            g = OpenGoal("grasp", p.value, attrs.get("colour"), attrs.get("size"), noun=noun)
            attrs = {}
            if relation is not None and head is not None:
                g = dataclasses.replace(head, relation=relation, ref=g)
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
