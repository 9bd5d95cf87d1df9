"""The intermediates' cache outside the checkout (``$PROGAL_CACHE``, default ``~/.cache/progal``).

A profile's git-ignored intermediates, the recorded demos, the training arrays (``cache/``) and
the sweep's validation demos, cost about an hour to rebuild on the 2-core CPU (demos about 25
minutes, the learned detector's arrays about 48). A fresh clone has none of them, so
``./reproduce.sh`` links each one to a folder of the cache before the workflow starts
(:func:`link_intermediates`): another clone on the same machine then finds them and resumes in
minutes.

Each folder is *content-keyed*: its name is the intermediate's name and a hash of everything
it is a function of (:data:`MADE_FROM`, :func:`cache_key`): the profile's settings that make it
and the source of the code that records or perceives it. The demos depend on the scenes and the
expert (``envs``, ``seeds.py``) and the render and demo settings; the arrays also on the
perception, the planner's encoder and the backbone's settings. A clone whose recording code
differs gets demos of its own; one whose perception code differs keeps the demos and gets arrays
of its own. So two clones never share an intermediate that one of them would not have made.
The demos' content hash (the data key, :mod:`progal.builds`) stays the check on what was
built: every table refuses to pool two builds.

``PROGAL_CACHE=off`` keeps the intermediates inside the checkout (CI's smoke stage, which
checks the pipeline from nothing). An intermediate that already exists as a folder in the
checkout is moved into an empty cache folder, never deleted; where both hold files, the
checkout's is left as it is and the command says so.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import shutil
from pathlib import Path

from progal.command_registry import command
from progal.config import REPO_ROOT, ConfigError, Profile, load_profile

CACHE_ENV = "PROGAL_CACHE"

#: The intermediates, relative to ``results/<profile>/`` (all git-ignored), each with the
#: profile sections and the code (relative to ``src/progal``) it is a function of.
MADE_FROM: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "demos": (("render", "demos", "seeds"), ("envs", "seeds.py")),
    "sweep/validation_demos": (("render", "sweep"), ("envs", "seeds.py")),
    "cache": (
        ("render", "demos", "seeds", "backbone"),
        ("envs", "seeds.py", "perception", "planning", "training/data.py"),
    ),
}
INTERMEDIATES = tuple(MADE_FROM)
#: The sweep settings the validation demos depend on (the rest tunes, records nothing).
VALIDATION_KEYS = ("episodes_per_suite", "seed")


def cache_root() -> Path | None:
    """``$PROGAL_CACHE`` (an absolute path), ``~/.cache/progal`` when unset, None for ``off``."""
    raw = os.environ.get(CACHE_ENV, "").strip()
    if raw.lower() == "off":
        return None
    if not raw:
        return Path.home() / ".cache" / "progal"
    path = Path(raw).expanduser()
    if not path.is_absolute():
        raise ConfigError(f"{CACHE_ENV}={raw!r}: give an absolute folder, or 'off'")
    return path


def source_digest(names: tuple[str, ...], root: Path = REPO_ROOT / "src" / "progal") -> str:
    """sha256 over the relative paths and bytes of the ``.py`` files of ``names``."""
    h = hashlib.sha256()
    for name in names:
        base = root / name
        files = [base] if base.is_file() else sorted(base.rglob("*.py"))
        for f in files:
            h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def cache_key(profile: Profile, rel: str, src: Path = REPO_ROOT / "src" / "progal") -> str:
    """16 hex digits naming what intermediate ``rel`` of the profile is made from."""
    sections, code = MADE_FROM[rel]
    settings = {name: dataclasses.asdict(getattr(profile, name)) if name != "seeds"
                else list(profile.seeds) for name in sections}  # fmt: skip
    if "sweep" in settings:
        settings["sweep"] = {k: settings["sweep"][k] for k in VALIDATION_KEYS}
    blob = json.dumps({"settings": settings, "code": source_digest(code, src)}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def cache_path(
    profile: Profile, rel: str, root: Path, src: Path = REPO_ROOT / "src" / "progal"
) -> Path:
    """``<root>/<rel with / as ->-<key>``: intermediate ``rel``'s cache folder. The profile's
    name is not part of it: a copy of a profile under another name (a development run) with
    the same settings shares its intermediates."""
    return root / f"{rel.replace('/', '-')}-{cache_key(profile, rel, src)}"


def _has_files(path: Path) -> bool:
    return path.is_dir() and any(path.iterdir())


def link_intermediates(
    profile: Profile, root: Path | None = None, src: Path = REPO_ROOT / "src" / "progal"
) -> list[dict[str, str]]:
    """Make each of :data:`INTERMEDIATES` under ``profile.results_dir`` a symlink to its cache
    folder under ``root`` (default :func:`cache_root`; nothing when that is None). Returns one
    row per intermediate: its path, the cache folder and what was done (``linked``; ``kept``:
    already linked there; ``moved``: the checkout's folder moved into an empty cache folder;
    ``left``: both hold files, the checkout's is kept and not linked)."""
    root = cache_root() if root is None else root
    if root is None:
        return []
    rows = []
    for rel in INTERMEDIATES:
        here, there = profile.results_dir / rel, cache_path(profile, rel, root, src)
        here.parent.mkdir(parents=True, exist_ok=True)
        if here.is_symlink():
            if here.resolve() == there.resolve():
                there.mkdir(parents=True, exist_ok=True)
                rows.append({"path": rel, "cache": str(there), "done": "kept"})
                continue
            done = "linked"  # the link to another key's folder is replaced; that folder stays
        elif here.exists():
            if not here.is_dir():
                raise ConfigError(f"{here} is a file, not a folder: move it away and rerun")
            if _has_files(there):
                rows.append({"path": rel, "cache": str(there), "done": "left"})
                continue
            there.parent.mkdir(parents=True, exist_ok=True)
            if there.exists():
                there.rmdir()  # empty
            shutil.move(str(here), str(there))
            done = "moved"
        else:
            done = "linked"
        there.mkdir(parents=True, exist_ok=True)
        part = here.with_name(f".{here.name}.link")
        part.unlink(missing_ok=True)
        part.symlink_to(there, target_is_directory=True)
        part.replace(here)  # atomic: the path is the old state or the new link
        rows.append({"path": rel, "cache": str(there), "done": done})
    return rows


@command(
    "cache-link",
    "link a profile's demos and arrays to the cache outside the checkout ($PROGAL_CACHE)",
    profile=True,
)
def cache_link_cmd(args: argparse.Namespace) -> int:
    import sys

    profile = load_profile(args.profile)
    try:
        rows = link_intermediates(profile)
    except OSError as err:  # an unwritable home: the run goes on without the cache
        print(
            f"[progal] the cache {cache_root()} cannot be used ({err}): the intermediates stay "
            f"in {profile.results_dir} (set {CACHE_ENV} to a writable folder, or 'off')",
            file=sys.stderr,
        )
        return 0
    if not rows:
        print(f"[progal] {CACHE_ENV}=off: intermediates stay in {profile.results_dir}")
        return 0
    for row in rows:
        if row["done"] == "left":
            print(
                f"[progal] {profile.results_dir / row['path']} and {row['cache']} both hold "
                "files: the checkout's folder is used and left as it is (move one away to "
                "share the cache)",
                file=sys.stderr,
            )
        elif row["done"] != "kept":
            print(f"[progal] {row['path']}: {row['done']} -> {row['cache']}")
    print(f"[progal] the intermediates of '{profile.name}' are cached in "
          f"{Path(rows[0]['cache']).parent}")  # fmt: skip
    return 0
