"""Atomic, resumable file I/O.

Every results file is written to a temporary sibling and moved into place with
``os.replace``, so an interrupted run never leaves a half-written file that a later
stage would read, and never destroys the previous version.

Timings live apart from results (:func:`write_record`, :func:`timing_path`): a record's bytes
then depend only on the computation, so the same seed and config give the same file whatever
the machine's load or worker count, and its seconds sit in ``<stem>.timing.json`` beside it.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from progal.errors import CorruptResultError


def file_digest(path: str | os.PathLike[str]) -> str:
    """The sha256 of a file's bytes (hex), read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it into place only on success.

    The temporary file has ``path``'s own name, inside a fresh hidden sibling directory
    (``.<name>.XXXX.part/<name>``): writers that record their file's name in its bytes
    (torch's zip archive names its records after it) then write the same bytes for the same
    content, and the rename stays on one file system, so it stays atomic."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_dir = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent))
    tmp_path = tmp_dir / path.name
    tmp_path.touch()  # mode 0666 less the umask: results are for every reader
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()
        tmp_dir.rmdir()


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` atomically; return the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; return the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> Path:
    """Write ``obj`` as sorted, indented JSON, atomically (same object -> same bytes)."""
    return atomic_write_text(
        path, json.dumps(obj, indent=2, sort_keys=True, default=_jsonable) + "\n"
    )


def csv_text(rows: Iterable[Mapping[str, Any]], fields: Sequence[str]) -> str:
    """``rows`` as CSV with a header of ``fields`` (None written as an empty cell)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(fields), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if v is None else v for k, v in row.items()})
    return buf.getvalue()


def atomic_save(path: str | os.PathLike[str], save: Callable[[Path], None]) -> Path:
    """Call ``save(tmp_path)`` (for example ``torch.save`` or ``h5py``) and move it into place."""
    with atomic_path(path) as tmp:
        save(tmp)
    return Path(path)


#: What every refusal of a damaged results file tells its reader to do.
REDO = "delete it and rerun the stage that writes it"


class MissingKeyError(CorruptResultError, KeyError):
    """A results file lacks a key its reader needs (an edit, or another version's file)."""

    def __str__(self) -> str:  # KeyError's str() is the repr of its argument: keep one line
        return str(self.args[0])


class Record(dict):  # type: ignore[type-arg]
    """A JSON object read from a results file: a missing key is a :class:`MissingKeyError`
    naming the file and the key (a bare ``KeyError`` printed ``error: 'successes'``, with
    neither the file nor the fix). Otherwise a plain ``dict``."""

    source: str = "a results file"

    def __missing__(self, key: object) -> Any:
        raise MissingKeyError(
            f"{self.source} has no {key!r} (it was edited, or written by another version of "
            f"progal): {REDO}"
        )


def read_json(path: str | os.PathLike[str], kind: type | None = None) -> Any:
    """Read a JSON results file, with an error that says what to do when it is corrupt: not
    UTF-8, not JSON, or (``kind``) not the JSON type its reader needs. Its objects are
    :class:`Record` s, which name the file when a key is missing."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist: run the stage that writes it first.")
    if path.is_dir():
        raise CorruptResultError(f"{path} is a folder where a JSON file belongs: {REDO}")

    def record(pairs: list[tuple[str, Any]]) -> Record:
        obj = Record(pairs)
        obj.source = str(path)
        return obj

    try:
        doc = json.loads(path.read_bytes().decode("utf-8"), object_pairs_hook=record)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CorruptResultError(
            f"{path} is not valid JSON ({err}). It was written by an interrupted or edited run: "
            f"{REDO}."
        ) from err
    if kind is not None and not isinstance(doc, kind):
        want = {dict: "an object", list: "a list"}.get(kind, kind.__name__)
        raise CorruptResultError(f"{path} holds a JSON {type(doc).__name__}, not {want}: {REDO}")
    return doc


def read_jsonl(path: str | os.PathLike[str]) -> list[Any]:
    """The rows of an append-only JSON-lines file; none when it does not exist.

    A last line without its newline (the row a killed writer was appending) is not a row and
    is left out; a line that does not parse elsewhere is corruption, said as such."""
    path = Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    rows = []
    for n, line in enumerate(data[: data.rfind(b"\n") + 1].splitlines(), 1):
        try:
            rows.append(json.loads(line.decode("utf-8")))
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise CorruptResultError(
                f"{path}:{n} is not a JSON row ({err}): the file was edited or damaged; "
                f"delete it and rerun the stage that writes it"
            ) from err
    return rows


#: The keys of a record that measure time: :func:`write_record` keeps them in its timing file.
TIMING_KEYS = frozenset({"train_seconds", "wall_seconds", "frame_load_seconds", "seconds"})


def timing_path(path: str | os.PathLike[str]) -> Path:
    """Where ``path``'s timings live: ``<stem>.timing.json`` beside it (``.timing.jsonl`` for
    a JSON-lines log, whose timing rows carry the key of the row they time)."""
    path = Path(path)
    suffix = ".jsonl" if path.suffix == ".jsonl" else ".json"
    return path.with_name(f"{path.stem}.timing{suffix}")


def write_record(path: str | os.PathLike[str], record: Mapping[str, Any]) -> Path:
    """Write a results record as JSON without its :data:`TIMING_KEYS`, which go to its timing
    file (:func:`timing_path`), written first: a record on disk always has its timings."""
    timed = {k: v for k, v in record.items() if k in TIMING_KEYS}
    if timed:
        atomic_write_json(timing_path(path), timed)
    return atomic_write_json(path, {k: v for k, v in record.items() if k not in TIMING_KEYS})


def read_record(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A record written by :func:`write_record`, its timings merged back in (a record written
    before timings moved out carries them itself; it reads the same)."""
    record = read_json(path, dict)
    if (timing := timing_path(path)).exists():
        record.update(read_json(timing, dict))
    return record


def append_timed_row(path: Path, row: Mapping[str, Any], key: str = "step") -> None:
    """Append ``row`` to a JSON-lines log, its :data:`TIMING_KEYS` to the log's timing file
    (with the row's ``key``; timing row first). Each row is one ``write`` of a whole line."""
    timed = {k: v for k, v in row.items() if k in TIMING_KEYS}
    if timed:
        with open(timing_path(path), "a") as f:
            f.write(json.dumps({key: row[key], **timed}, sort_keys=True) + "\n")
    rest = {k: v for k, v in row.items() if k not in TIMING_KEYS}
    with open(path, "a") as f:
        f.write(json.dumps(rest, sort_keys=True) + "\n")


def read_timed_jsonl(path: str | os.PathLike[str], key: str = "step") -> list[dict[str, Any]]:
    """The rows of a log written by :func:`append_timed_row`, each with its timings merged back
    by ``key`` (rows of a log written before timings moved out carry them themselves)."""
    timings = {r[key]: r for r in read_jsonl(timing_path(path))}
    return [{**timings.get(r[key], {}), **r} for r in read_jsonl(path)]


def _jsonable(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def move_timings_out(path: str | os.PathLike[str]) -> bool:
    """Rewrite a record or loss log written before timings moved out into the current layout:
    its :data:`TIMING_KEYS` to its timing file, a ``best.json`` table's ``train s`` column to a
    ``train_seconds`` mapping by point. Both files keep the record's modification time, so a
    workflow that compares times sees nothing new. Returns whether anything moved."""
    path = Path(path)
    stat = path.stat()
    if path.suffix == ".jsonl":
        rows = read_jsonl(path)
        if not any(TIMING_KEYS & set(r) for r in rows):
            return False
        timing = timing_path(path)
        timed = [
            {"step": r["step"], **{k: v for k, v in r.items() if k in TIMING_KEYS}} for r in rows
        ]
        rest = [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rows]
        for p, lines in ((timing, timed), (path, rest)):  # each whole, atomically: timing first
            atomic_write_text(p, "".join(json.dumps(r, sort_keys=True) + "\n" for r in lines))
        written = [path, timing]
    else:
        record = dict(read_json(path))
        table = record.get("table")
        if isinstance(table, list) and any("train s" in r for r in table):
            record["train_seconds"] = {r["point"]: r["train s"] for r in table if "train s" in r}
            record["table"] = [{k: v for k, v in r.items() if k != "train s"} for r in table]
        if not TIMING_KEYS & set(record):
            return False
        write_record(path, record)
        written = [path, timing_path(path)]
    for p in written:
        os.utime(p, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    return True
