"""WordNet 3.0, the planner's lexical knowledge for words outside the training vocabulary.

The paper's pi_slow (Qwen-2.5-VL) knows from pretraining that a carafe is a bottle and a toby jug
is a mug. Our template extractor takes that knowledge from a general lexical database instead:
Princeton WordNet 3.0 (Miller 1995), read offline by NLTK's ``WordNetCorpusReader``. The data
are Debian's ``wordnet-base`` package (``/usr/share/wordnet``; ``./reproduce.sh`` installs it);
``PROGAL_WORDNET`` points elsewhere. Nothing in the database is added or edited here.

Two details of reading Debian's copy with NLTK:

- Debian ships the ``lexnames`` table (the 45 lexicographer files) only as a manual page, and
  NLTK needs it as a file, so the data files are copied once into a cache directory
  (``$XDG_CACHE_HOME/progal/wordnet-3.0``) beside :data:`LEXNAMES`. NLTK's path sandbox refuses
  symbolic links that leave the corpus root, hence a copy (28 MB), not links.
- NLTK's reader maps every non-"wordnet" database to WordNet 3.0 through NLTK's own download,
  which is absent offline; the database *is* 3.0, so :class:`_Reader` skips the mapping.
"""

from __future__ import annotations

import os
import shutil
import warnings
from functools import cache
from pathlib import Path

from progal.config import ConfigError

# The 45 lexicographer files of WordNet 3.0, in file-number order (WordNet's lexnames(5WN)).
LEXNAMES: tuple[str, ...] = tuple(
    [
        "adj.all",
        "adj.pert",
        "adv.all",
        "noun.Tops",
        "noun.act",
        "noun.animal",
        "noun.artifact",
        "noun.attribute",
        "noun.body",
        "noun.cognition",
        "noun.communication",
        "noun.event",
        "noun.feeling",
        "noun.food",
        "noun.group",
        "noun.location",
        "noun.motive",
        "noun.object",
        "noun.person",
        "noun.phenomenon",
        "noun.plant",
        "noun.possession",
        "noun.process",
        "noun.quantity",
        "noun.relation",
        "noun.shape",
        "noun.state",
        "noun.substance",
        "noun.time",
        "verb.body",
        "verb.change",
        "verb.cognition",
        "verb.communication",
        "verb.competition",
        "verb.consumption",
        "verb.contact",
        "verb.creation",
        "verb.emotion",
        "verb.motion",
        "verb.perception",
        "verb.possession",
        "verb.social",
        "verb.stative",
        "verb.weather",
        "adj.ppl",
    ]
)
DATA_FILES: tuple[str, ...] = tuple(
    f"{kind}.{pos}" for kind in ("index", "data") for pos in ("noun", "verb", "adj", "adv")
) + tuple(f"{pos}.exc" for pos in ("noun", "verb", "adj", "adv"))
DEFAULT_SOURCE = Path("/usr/share/wordnet")
INSTALL_HINT = (
    "install WordNet 3.0 with `apt-get install wordnet-base` (./reproduce.sh does it), "
    "or point PROGAL_WORDNET to a directory holding its dict files"
)


def source_dir() -> Path:
    return Path(os.environ.get("PROGAL_WORDNET", DEFAULT_SOURCE))


def _cache_dir() -> Path:
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return base / "progal" / "wordnet-3.0"


def _prepared() -> Path:
    """The cache directory with the data files and ``lexnames`` (module docstring)."""
    src = source_dir()
    missing = [f for f in DATA_FILES if not (src / f).is_file()]
    if missing:
        raise ConfigError(f"WordNet data not found in {src} (missing {missing[0]}): {INSTALL_HINT}")
    dst = _cache_dir()
    stamp = dst / "lexnames"
    if stamp.is_file() and all((dst / f).is_file() for f in DATA_FILES):
        return dst
    tmp = dst.with_name(dst.name + f".tmp{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for f in DATA_FILES:
        shutil.copyfile(src / f, tmp / f)
    # NLTK reads "index name syntactic-category"; only the first two columns are used.
    lines = [f"{i:02d}\t{name}\t0\n" for i, name in enumerate(LEXNAMES)]
    (tmp / "lexnames").write_text("".join(lines))
    shutil.rmtree(dst, ignore_errors=True)
    tmp.rename(dst)
    return dst


@cache
def wordnet():  # -> nltk.corpus.reader.wordnet.WordNetCorpusReader
    """The process-wide WordNet reader (about 3 s to load)."""
    import nltk
    from nltk.corpus.reader.wordnet import WordNetCorpusReader

    class _Reader(WordNetCorpusReader):
        def map_wn(self, version: str = "wordnet") -> None:
            return None  # the database is WordNet 3.0 itself (module docstring)

    root = _prepared()
    if str(root) not in nltk.data.path:
        nltk.data.path.append(str(root))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "multilingual functions are not available"
        return _Reader(str(root), None)


def lemma_key(words: str) -> str:
    """WordNet's spelling of a phrase: "toby jug" -> "toby_jug"."""
    return "_".join(words.lower().split())
