"""One demo build per table: the data key each record names, and the check that refuses to
pool two (light: no torch, so the reporting notebooks import it cheaply).

The *data key* names the demonstrations a policy was trained on (the arrays' ``source``, the
checkpoint's ``data``; :func:`progal.training.data.training_arrays`). Every training record,
rollout file and evaluation row carries it, and every table that pools results runs
:func:`one_build` over what it read.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from progal.config import ConfigError


def data_key_of(source: Any) -> str | None:
    """The demo build's key in an arrays ``source`` (a JSON string or a dict, as arrays and
    checkpoints carry it); None when it names none (hand-made arrays, older records)."""
    if isinstance(source, str):
        try:
            source = json.loads(source)
        except json.JSONDecodeError:
            return None
    return source.get("key") if isinstance(source, dict) else None


#: What a record that names no demo build counts as (written before the key was recorded).
UNRECORDED = "unrecorded"


def one_build(keys: Mapping[str, str | None], what: str) -> str | None:
    """The one demo build (data key) behind the records ``keys`` (record name -> its key,
    None for a record written before keys were), or a :class:`ConfigError` naming the builds
    and a record of each: a table pools the results of one build only, since a policy trained
    on other demos is another experiment. Records without a key count as one build of their
    own (:data:`UNRECORDED`), so older results pool with each other and never with new ones.
    Returns the key (None when there are no records or none names one)."""
    builds: dict[str, list[str]] = {}
    for name, key in keys.items():
        builds.setdefault(key or UNRECORDED, []).append(name)
    if len(builds) > 1:
        named = "; ".join(f"{k}: {len(v)} (e.g. {v[0]})" for k, v in sorted(builds.items()))
        raise ConfigError(
            f"{what} pools results of {len(builds)} demo builds ({named}): rerun the stale "
            "ones on one build (./reproduce.sh reruns what the current demos make), or move "
            "the superseded results to results/history"
        )
    key = next(iter(builds), None)
    return None if key in (None, UNRECORDED) else key
