"""Atomic, resumable file I/O.

Every results file is written to a temporary sibling and moved into place with
``os.replace``, so an interrupted run never leaves a half-written file that a later
stage would read, and never destroys the previous version.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from progal.errors import CorruptResultError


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


def read_json(path: str | os.PathLike[str]) -> Any:
    """Read a JSON results file, with an error that says what to do when it is corrupt."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist: run the stage that writes it first.")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise CorruptResultError(
            f"{path} is not valid JSON ({err}). It was written by an interrupted or edited run: "
            f"delete it and rerun the stage that writes it."
        ) from err


def read_jsonl(path: str | os.PathLike[str]) -> list[Any]:
    """The rows of an append-only JSON-lines file; none when it does not exist.

    A last line without its newline (the row a killed writer was appending) is not a row and
    is left out; a line that does not parse elsewhere is corruption, said as such."""
    path = Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    rows = []
    for n, line in enumerate(data[: data.rfind(b"\n") + 1].decode().splitlines(), 1):
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError as err:
            raise CorruptResultError(
                f"{path}:{n} is not a JSON row ({err}): the file was edited or damaged; "
                f"delete it and rerun the stage that writes it"
            ) from err
    return rows


def _jsonable(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")
