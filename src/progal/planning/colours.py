"""pi_slow's colour knowledge: colour words -> one of the four scene colours, by hue.

The paper's planner (Qwen-2.5-VL) knows from pretraining that "vermilion" is a red. We take
that knowledge from a general colour-name source instead of hand-written synonyms:
matplotlib's colour tables, ``CSS4_COLORS`` (the 148 CSS/X11 names) and ``XKCD_COLORS`` (the
949 most common names of the XKCD colour survey, Munroe 2010, ``xkcd:`` prefix). No entry
was added or edited for this project. :meth:`progal.planning.planner.Planner.colour` combines
this reading with WordNet's colour hierarchy.

How a word is read (:func:`colour_of`):

1. Candidate names: the word itself; a phrase of two words ("sky blue") as written and
   without the space (CSS4 writes "skyblue"); adjectival forms reduced to their noun
   ("reddish" -> "red", "bluish" -> "blue").
2. Every table entry with one of those names; the most saturated one is the reading (ties:
   brighter first, CSS4 before XKCD). That entry's RGB goes to HSV.
3. Refuse (None) when saturation < :attr:`ColourKnowledge.min_saturation` or value <
   :attr:`ColourKnowledge.min_value`: whites, greys and blacks have no hue to call.
4. The prototypes' hues are the circular means of the CSS4 and XKCD entries for "red",
   "green", "blue", "yellow" (0, 121, 231, 60 degrees). The nearest prototype wins if the
   hue lies within ``accept_fraction`` of the half-way point to the neighbouring prototype on
   that side; otherwise the hue is between two of our colours (cyan, purple) and the word is
   refused.

Known imperfections of the rule: dark entries keep their hue (maroon -> red, olive ->
yellow). The thresholds are decided on the tuning half of the sealed lexicon
(:mod:`progal.evaluation.lexicon`, ``progal plan-eval --half tune``), never on the Language
perturbation's word lists.
"""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass
from functools import cache

from progal.config import ConfigError
from progal.envs.vocabulary import COLOURS


@dataclass(frozen=True)
class ColourKnowledge:
    """The thresholds of the hue rule (module docstring)."""

    min_saturation: float = 0.5
    min_value: float = 0.2
    accept_fraction: float = 0.65

    def __post_init__(self) -> None:
        for name in ("min_saturation", "min_value", "accept_fraction"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"ColourKnowledge.{name}={v!r} is not in [0, 1]")


@dataclass(frozen=True)
class ColourReading:
    """What the tables say about a word: the entry used, its HSV, and the colour (or None)."""

    word: str
    entry: str | None  # e.g. "xkcd:cobalt"; None if no table names the word
    hsv: tuple[float, float, float] | None  # hue in degrees, saturation, value
    colour: str | None
    reason: str


@cache
def _tables() -> dict[str, dict[str, str]]:
    from matplotlib import colors

    return {"css4": dict(colors.CSS4_COLORS), "xkcd": dict(colors.XKCD_COLORS)}


def _hsv(hex_colour: str) -> tuple[float, float, float]:
    from matplotlib import colors

    h, s, v = colorsys.rgb_to_hsv(*colors.to_rgb(hex_colour))
    return 360.0 * h, s, v


def _entries(name: str) -> list[tuple[str, tuple[float, float, float]]]:
    """(entry name, hsv) for every table entry called ``name``, CSS4 first."""
    t = _tables()
    out = []
    for key in (name, name.replace(" ", "")):
        if key in t["css4"]:
            out.append((key, _hsv(t["css4"][key])))
            break
    if f"xkcd:{name}" in t["xkcd"]:
        out.append((f"xkcd:{name}", _hsv(t["xkcd"][f"xkcd:{name}"])))
    return out


def candidate_names(word: str) -> list[str]:
    """The word and its reduced adjectival forms (step 1 of the module docstring)."""
    w = " ".join(word.lower().split())
    names = [w]
    for suffix in ("ish", "en", "y"):
        if w.endswith(suffix) and len(w) > len(suffix) + 2:
            stem = w[: -len(suffix)]
            names += [stem, stem + "e"]
            if len(stem) > 2 and stem[-1] == stem[-2]:
                names.append(stem[:-1])  # reddish -> redd -> red
    return list(dict.fromkeys(names))


def _circular_distance(a: float, b: float) -> float:
    d = abs(a - b) % 360.0
    return min(d, 360.0 - d)


@cache
def prototype_hues() -> dict[str, float]:
    """Circular mean hue of the CSS4 and XKCD entries of each scene colour."""
    out = {}
    for c in COLOURS:
        hues = [math.radians(hsv[0]) for _, hsv in _entries(c)]
        mean = math.atan2(sum(map(math.sin, hues)), sum(map(math.cos, hues)))
        out[c] = math.degrees(mean) % 360.0
    return out


def _hue_to_colour(hue: float, fraction: float) -> str | None:
    protos = prototype_hues()
    ranked = sorted(protos, key=lambda c: _circular_distance(hue, protos[c]))
    best = ranked[0]
    signed = (hue - protos[best] + 180.0) % 360.0 - 180.0  # which side of the prototype
    neighbours = [
        (c, (protos[c] - protos[best] + 180.0) % 360.0 - 180.0) for c in protos if c != best
    ]
    same_side = [abs(d) for _, d in neighbours if d * signed > 0] or [180.0]
    return best if abs(signed) <= fraction * min(same_side) / 2 else None


def colour_of(word: str, knowledge: ColourKnowledge | None = None) -> ColourReading:
    """Read ``word`` (one or two words) as one of :data:`COLOURS`, or refuse (module doc)."""
    k = knowledge or ColourKnowledge()
    entries = [e for name in candidate_names(word) for e in _entries(name)]
    if not entries:
        return ColourReading(word, None, None, None, "no colour table names it")
    entry, hsv = max(entries, key=lambda e: (e[1][1], e[1][2]))
    hue, sat, val = hsv
    if sat < k.min_saturation or val < k.min_value:
        return ColourReading(word, entry, hsv, None, "too pale, grey or dark to call a hue")
    colour = _hue_to_colour(hue, k.accept_fraction)
    reason = "" if colour else f"hue {hue:.0f} lies between two of {', '.join(COLOURS)}"
    return ColourReading(word, entry, hsv, colour, reason)


def is_colour_word(word: str) -> bool:
    """Whether any colour table names ``word`` (even one we refuse, such as "purple")."""
    return any(_entries(n) for n in candidate_names(word))
