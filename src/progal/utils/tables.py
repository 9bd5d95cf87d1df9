"""Print a table for people, or the same rows as JSON for scripts (``--json``)."""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from typing import Any, TextIO

from tabulate import tabulate


def print_table(
    rows: Sequence[Mapping[str, Any]],
    *,
    as_json: bool = False,
    title: str | None = None,
    floatfmt: str = ".4g",
    stream: TextIO | None = None,
) -> None:
    """Print ``rows`` (dicts with the same keys) as an aligned table, or as JSON."""
    stream = stream or sys.stdout
    if as_json:
        json.dump(list(rows), stream, indent=2, default=str)
        stream.write("\n")
        return
    if title:
        stream.write(f"{title}\n")
    if not rows:
        stream.write("(no rows)\n")
        return
    stream.write(tabulate(rows, headers="keys", floatfmt=floatfmt) + "\n")
