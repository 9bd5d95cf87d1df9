"""Print a table for people, or the same rows as JSON for scripts (``--json``).

Rows hold typed values: numbers, strings, None (a cell with nothing to show), lists and dicts of
them, and :class:`Cell` objects (a count, a rate with its interval) that are more than one
number. The text table formats them when it prints; the JSON keeps them typed, so a script
reads ``{"successes": 7, "n": 10, "rate": 0.7, "lo": ..., "hi": ...}`` and never has to parse
the ``7/10 70.0 [39.7, 89.2]`` that a person reads.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TextIO, runtime_checkable

from tabulate import tabulate

#: What a cell with no value (None) shows in the text table; the JSON has ``null``.
MISSING = "-"


@runtime_checkable
class Cell(Protocol):
    """A table value made of several numbers: ``text()`` for the text table, ``fields()`` (a
    dict of numbers) for the JSON."""

    def text(self) -> str: ...

    def fields(self) -> dict[str, Any]: ...


@dataclass(frozen=True)
class Count:
    """``successes`` of ``n`` without an interval (a seed's count, a validation score); the
    rate with its Wilson interval is :class:`progal.evaluation.metrics.Rate`, a Count too."""

    successes: int
    n: int

    @property
    def rate(self) -> float:
        return self.successes / self.n if self.n else float("nan")

    def text(self) -> str:
        return f"{self.successes}/{self.n}"

    def fields(self) -> dict[str, Any]:
        return {"successes": self.successes, "n": self.n, "rate": self.rate}


@dataclass(frozen=True)
class Interval:
    """A 95% interval of a rate without a count (a bootstrap over seeds): ``[lo%, hi%]`` in the
    text table, ``{"lo": ..., "hi": ...}`` (shares in [0, 1]) in the JSON."""

    low: float
    high: float

    def text(self) -> str:
        return f"[{100 * self.low:.1f}, {100 * self.high:.1f}]"

    def fields(self) -> dict[str, Any]:
        return {"lo": self.low, "hi": self.high}


def json_value(value: Any) -> Any:
    """``value`` as JSON types: a :class:`Cell` its fields, containers element by element, a
    numpy scalar its Python number; anything else unchanged (``json`` writes it or, for a
    path and the like, its ``str``)."""
    if isinstance(value, Cell):
        return json_value(value.fields())
    if isinstance(value, Mapping):
        return {str(k): json_value(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_value(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, str | bytes):
        return value.item()  # a numpy scalar: int64 is no int to json
    return value


def text_value(value: Any, floatfmt: str = ".4g") -> Any:
    """``value`` as the text table shows it: a :class:`Cell` its text, a list its items and a
    dict its ``key=value`` pairs joined by commas (``-`` when empty); numbers, strings and None
    unchanged (``tabulate`` aligns and formats them, and shows None as ``-`` without making
    a column of numbers a column of text)."""
    if isinstance(value, Cell):
        return value.text()
    if isinstance(value, Mapping):
        pairs = [f"{k}={_item_text(v, floatfmt)}" for k, v in value.items()]
        return ", ".join(pairs) or MISSING
    if isinstance(value, list | tuple):
        return ", ".join(_item_text(v, floatfmt) for v in value) or MISSING
    return value


def _item_text(value: Any, floatfmt: str) -> str:
    """One element of a list or dict cell as text (a float in the table's format)."""
    if isinstance(value, float):
        return format(value, floatfmt)
    return MISSING if value is None else str(text_value(value, floatfmt))


def print_table(
    rows: Sequence[Mapping[str, Any]],
    *,
    as_json: bool = False,
    title: str | None = None,
    floatfmt: str = ".4g",
    stream: TextIO | None = None,
) -> None:
    """Print ``rows`` (dicts with the same keys) as an aligned table, or as typed JSON."""
    stream = stream or sys.stdout
    if as_json:
        json.dump(json_value(list(rows)), stream, indent=2, default=str)
        stream.write("\n")
        return
    if title:
        stream.write(f"{title}\n")
    if not rows:
        stream.write("(no rows)\n")
        return
    shown = [{k: text_value(v, floatfmt) for k, v in row.items()} for row in rows]
    stream.write(tabulate(shown, headers="keys", floatfmt=floatfmt, missingval=MISSING) + "\n")
