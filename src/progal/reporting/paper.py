"""``progal paper``: the replication report (``paper/main.tex``), built from results/.

The report's prose is ``paper/main.tex``; it types no result. Every number in the PDF comes
from a file this module writes under ``results/<profile>/paper/`` from the profile's results:

- ``tables/<target>-<stem>.tex``: each ``\\ProgalTable{target}{stem}{caption}`` of main.tex, a
  ``longtable`` rendered from the CSV the target's notebook wrote
  (``results/<profile>/<target>/<stem>.csv``), the same cells, nothing recomputed;
- each ``\\ProgalFigure{target}{stem}{caption}`` names the notebook's PDF figure
  (``results/<profile>/<target>/<stem>.pdf``), included as it is;
- ``md/<name>.tex``: the markdown notes of ``paper/`` (baselines, departures, reproducibility)
  in LaTeX, so that each is written once, in the repository's markdown;
- ``run.tex``: the profile, the commit the report was built at, the machine the latency was
  measured on and the compute ledger (``results/<profile>/budget.json``).

A table or figure that main.tex names and the results lack is one error naming every missing
file and the ``./reproduce.sh table|figure ID`` that writes it; nothing is half-written (each
file is written atomically, the PDF last). Where ``pdflatex`` is installed the report is
compiled twice (longtable widths, references) into ``results/<profile>/paper/report.pdf``,
with ``SOURCE_DATE_EPOCH`` fixed so that the same sources give the same bytes; where it is
not, the sources are written and the command says how to install TeX.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import tempfile
import unicodedata
from dataclasses import dataclass
from pathlib import Path

from progal.command_registry import command
from progal.config import REPO_ROOT, ConfigError, git_commit, load_profile, repo_relative
from progal.utils.io import atomic_write_json, atomic_write_text

PAPER_DIR = REPO_ROOT / "paper"
MAIN_TEX = PAPER_DIR / "main.tex"
#: the markdown notes of paper/ that main.tex includes (``\input{\resultsdir/paper/md/NAME}``)
NOTES = ("baselines", "departures", "reproducibility")

_LATEX_SPECIALS = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_\allowbreak{}",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "<": r"\textless{}",
    ">": r"\textgreater{}",
}
_UNICODE = {
    "\u2265": r"$\geq$",
    "\u2264": r"$\leq$",
    "\u00d7": r"$\times$",
    "\u00b1": r"$\pm$",
    "\u2212": "-",
    "\u2013": "--",
    "\u2014": "---",
    "\u2192": r"$\rightarrow$",
    "\u2026": r"\ldots{}",
    "\u00b0": r"\textdegree{}",
    "\u2018": "`",
    "\u2019": "'",
    "\u201c": "``",
    "\u201d": "''",
}


def escape(text: str) -> str:
    """``text`` as LaTeX that prints it verbatim under pdflatex: the specials escaped (a line
    may break after an underscore, so a long identifier fits a narrow column), a few
    typographic characters mapped, any other non-ASCII letter reduced to its ASCII base
    (NFKD), and what has none replaced by its Unicode name in brackets, so that a stray
    character never stops the build."""
    out = []
    for ch in str(text):
        if ch in _LATEX_SPECIALS:
            out.append(_LATEX_SPECIALS[ch])
        elif ord(ch) < 128:
            out.append(ch)
        elif ch in _UNICODE:
            out.append(_UNICODE[ch])
        else:
            base = unicodedata.normalize("NFKD", ch).encode("ascii", "ignore").decode()
            name = unicodedata.name(ch, f"U+{ord(ch):04X}")
            out.append(escape(base) if base else f"[{name}]")
    return "".join(out)


# ---------------------------------------------------------------------------------------------
# markdown -> LaTeX (markdown-it-py parses; this renders its tokens)

_SECTIONS = ("subsection", "subsubsection", "paragraph", "subparagraph")
#: markdown-it's block tokens (``<name>_open`` / ``<name>_close``) and their LaTeX environments
_ENVIRONMENTS = {"bullet_list": "itemize", "ordered_list": "enumerate", "blockquote": "quote"}


def _inline(children) -> str:
    out = []
    for tok in children or []:
        t = tok.type
        if t == "text":
            out.append(escape(tok.content))
        elif t == "code_inline":
            code = escape(tok.content).replace("/", r"/\allowbreak{}")  # a path may break
            out.append(r"\texttt{" + code + "}")
        elif t in ("strong_open", "strong_close"):
            out.append(r"\textbf{" if t.endswith("open") else "}")
        elif t in ("em_open", "em_close"):
            out.append(r"\emph{" if t.endswith("open") else "}")
        elif t == "softbreak":
            out.append(" ")
        elif t == "hardbreak":
            out.append(r"\\" + "\n")
        elif t in ("link_open", "link_close", "html_inline"):
            continue  # a link keeps its text; the repository's paths are printed as code
        else:
            out.append(escape(tok.content))
    return "".join(out)


def _column_widths(rows: list[list[str]], total: float) -> list[float]:
    """Column widths (fractions of the line) in proportion to the square root of each
    column's longest cell, so a column of short codes stays narrow and prose columns share
    the rest, but never narrower than 40% of its longest word (the cells' LaTeX may
    break after "_" and "/", :func:`escape`)."""
    n = max(len(r) for r in rows)
    longest = [max((len(r[i]) if i < len(r) else 0) for r in rows) for i in range(n)]
    words = [
        max((len(w) for r in rows if i < len(r) for w in re.split(r"[\s_/]+", r[i])), default=0)
        for i in range(n)
    ]
    weights = [max(math.sqrt(max(k, 3)), w / 2.5) for k, w in zip(longest, words, strict=True)]
    return [total * w / sum(weights) for w in weights]


def longtable(header: list[str], rows: list[list[str]], width: float = 0.98) -> str:
    """A ``longtable`` of LaTeX cells (already escaped), ragged-right ``p`` columns sized by
    :func:`_column_widths`, the header repeated on every page."""
    widths = _column_widths([header, *rows], width)
    n = len(widths)
    spec = "".join(
        r">{\raggedright\arraybackslash}p{\dimexpr" + f"{w:.3f}" + r"\linewidth-2\tabcolsep}"
        for w in widths
    )
    head = " & ".join(header) + r" \\"
    lines = [
        r"\setlength{\tabcolsep}{2pt}",
        r"\begin{longtable}{" + spec + "}",
        r"\toprule",
        head,
        r"\midrule",
        r"\endfirsthead",
        r"\toprule",
        head,
        r"\midrule",
        r"\endhead",
        r"\bottomrule",
        r"\endlastfoot",
    ]
    for r in rows:
        # a row that opens with "[" would be read as the optional argument of the "\\" before it
        cells = [("{}" + c if c.startswith("[") else c) for c in list(r) + [""] * (n - len(r))]
        lines.append(" & ".join(cells) + r" \\")
    lines.append(r"\end{longtable}")
    return "\n".join(lines) + "\n"


def small_table(header: list[str], rows: list[list[str]], width: float = 0.98) -> str:
    """:func:`longtable` in ``\\scriptsize`` with a bold header (``header`` already LaTeX):
    the form of every table of the report."""
    bold = [r"\textbf{" + h + "}" for h in header]
    return "{\\scriptsize\n" + longtable(bold, rows, width) + "}\n"


def markdown_to_latex(text: str, drop_title: bool = False) -> str:
    """LaTeX of a markdown note: its headings become ``\\subsection`` and below (the note is
    one section of the report), lists, block quotes, tables (as :func:`longtable`), inline
    code, bold and italics; the text is escaped (:func:`escape`). ``drop_title``: the note's
    opening ``#`` heading is left out (the report's section has its own title) and its ``##``
    headings become the subsections."""
    from markdown_it import MarkdownIt

    tokens = MarkdownIt("commonmark").enable("table").parse(text)
    shift = 1
    if drop_title and tokens[:1] and tokens[0].type == "heading_open" and tokens[0].tag == "h1":
        tokens, shift = tokens[3:], 2  # heading_open, inline, heading_close
    out: list[str] = []
    table: list[list[str]] | None = None
    row: list[str] = []
    for tok in tokens:
        t = tok.type
        if t == "heading_open":
            level = max(int(tok.tag[1]) - shift, 0)
            out.append("\\" + _SECTIONS[min(level, len(_SECTIONS) - 1)] + "*{")
        elif t == "heading_close":
            out.append("}\n\n")
        elif t == "inline":
            if table is not None:
                row.append(_inline(tok.children))
            else:
                out.append(_inline(tok.children))
        elif t == "paragraph_close" and table is None:
            out.append("\n" if tok.hidden else "\n\n")
        elif t.removesuffix("_open").removesuffix("_close") in _ENVIRONMENTS:
            env = _ENVIRONMENTS[t.removesuffix("_open").removesuffix("_close")]
            out.append(("\\begin{" if t.endswith("_open") else "\\end{") + env + "}\n")
        elif t == "list_item_open":
            out.append("\\item ")
        elif t in ("fence", "code_block"):
            out.append("\\begin{verbatim}\n" + tok.content + "\\end{verbatim}\n")
        elif t == "hr":
            out.append("\\medskip\\hrule\\medskip\n")
        elif t == "table_open":
            table = []
        elif t == "tr_open":
            row = []
        elif t == "tr_close" and table is not None:
            table.append(row)
        elif t == "table_close" and table is not None:
            out.append(small_table(table[0], table[1:]))
            table = None
    return "".join(out)


# ---------------------------------------------------------------------------------------------
# tables and figures named by main.tex

#: ``\ProgalTable``, ``\ProgalWideTable`` (a landscape page) and ``\ProgalFigure``
_MACRO = re.compile(r"\\Progal(?:Wide)?(Table|Figure)\{([a-z0-9-]+)\}\{([A-Za-z0-9_-]+)\}")


@dataclass(frozen=True)
class Include:
    kind: str  # "table" or "figure"
    target: str
    stem: str

    def source(self, results_dir: Path) -> Path:
        ext = "csv" if self.kind == "table" else "pdf"
        return results_dir / self.target / f"{self.stem}.{ext}"

    @property
    def generated(self) -> str:
        return f"tables/{self.target}-{self.stem}.tex"


def includes(main_tex: str) -> list[Include]:
    """Every ``\\ProgalTable`` and ``\\ProgalFigure`` of main.tex, in order, each once; an
    error naming the target when it is not one of the workflow's (``progal targets``)."""
    from progal.workflow.targets import TARGETS

    found = list(dict.fromkeys(Include(k.lower(), t, s) for k, t, s in _MACRO.findall(main_tex)))
    unknown = sorted({i.target for i in found if i.target not in TARGETS})
    if unknown:
        raise ConfigError(
            f"{repo_relative(MAIN_TEX)} names targets that do not exist: {', '.join(unknown)} "
            f"(the targets are {', '.join(TARGETS)})"
        )
    return found


_LONG_FLOAT = re.compile(r"(?<![\w.])-?\d+\.\d{5,}(?![\w.])")


def cell(text: str) -> str:
    """One CSV cell as LaTeX: a number that is not an integer printed to 4 significant
    digits (the CSV keeps the full value), an empty cell as "-", text escaped."""
    if text == "":
        return "-"
    if re.fullmatch(r"[-+]?(\d+\.\d*|\.\d+|\d+)([eE][-+]?\d+)?", text) and not text.isdigit():
        value = float(text)
        if value != int(value) or "e" in text.lower():
            return escape(f"{value:.4g}")
    # numbers inside text (an interval "[0.1183, 0.2061]") to 4 significant digits as well
    text = _LONG_FLOAT.sub(lambda m: f"{float(m.group()):.4g}", text)
    # a path may break after "/" (not a count "11/120")
    return re.sub(r"/(?!\d)", lambda _: r"/\allowbreak{}", escape(text))


def table_tex(csv_path: Path) -> str:
    """The CSV a notebook wrote, as a ``longtable`` of its cells (:func:`cell`), in
    ``\\scriptsize``."""
    import pandas as pd

    try:
        frame = pd.read_csv(csv_path, dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ConfigError(
            f"{repo_relative(csv_path)} is not a readable table ({err}): rebuild it with "
            f"./reproduce.sh table {csv_path.parent.name}"
        ) from None
    rows = [[cell(v) for v in r] for r in frame.itertuples(index=False)]
    return small_table([escape(c) for c in frame.columns], rows)


def missing_sources(found: list[Include], results_dir: Path) -> list[str]:
    """One line per table or figure main.tex names whose results file does not exist."""
    from progal.workflow.targets import TARGETS

    lines = []
    for inc in found:
        path = inc.source(results_dir)
        if not path.exists():
            kind = TARGETS[inc.target].kind
            lines.append(f"{repo_relative(path)} (./reproduce.sh {kind} {inc.target})")
    return lines


# ---------------------------------------------------------------------------------------------
# the run: commit, machine, compute


def commit() -> str:
    """The commit the report is built at (12 digits), ``+changes`` when tracked files differ
    from it."""
    git = git_commit()
    return git["commit"][:12] + ("+changes" if git["dirty"] else "")


def machines(results_dir: Path) -> list[str]:
    """The machines the latency table was measured on (its ``machine`` column)."""
    import pandas as pd

    path = results_dir / "latency" / "latency_files.csv"
    if not path.exists():
        return []
    frame = pd.read_csv(path, dtype=str, keep_default_na=False)
    return sorted({m for m in frame.get("machine", []) if m})


def read_budget(results_dir: Path) -> dict | None:
    """``progal budget``'s ``budget.json`` (None when there is none); one clear error when it
    is not a budget record."""
    path = results_dir / "budget.json"
    if not path.exists():
        return None
    try:
        record = json.loads(path.read_text())
        if not isinstance(record["summary"], list) or not isinstance(record["cores"], int):
            raise TypeError("summary must be a list and cores an integer")
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise ConfigError(
            f"{repo_relative(path)} is not a budget record ({err}): rebuild it with "
            "progal budget --profile PROFILE"
        ) from None
    return record


def budget_rows(summary: list[dict]) -> list[list[str]]:
    """The compute ledger per workflow rule (the ``summary`` of ``budget.json``): jobs, the
    CPU seconds measured by the runs that made the results, those estimated for jobs whose
    run was not timed, and the rules no estimate prices."""
    rows = []
    for s in summary:
        rows.append(
            [
                escape(s["rule"]),
                str(s["jobs"]),
                f"{s['measured_s'] / 3600:.2f}",
                f"{s['estimated_s'] / 3600:.2f}",
                str(s.get("unpriced", 0)),
            ]
        )
    return rows


def run_tex(profile_name: str, results_dir: Path, built_at: str) -> str:
    """``run.tex``: macros for the profile, the commit (``built_at``), the machine and the
    results folder."""
    found = machines(results_dir)
    machine = "; ".join(escape(m) for m in found) or "not recorded (no latency results)"
    lines = [
        r"\newcommand{\ProgalProfile}{" + escape(profile_name) + "}",
        r"\newcommand{\ProgalCommit}{\texttt{" + escape(built_at) + "}}",
        r"\newcommand{\ProgalMachine}{" + machine + "}",
        r"\newcommand{\ProgalResults}{\texttt{" + escape(repo_relative(results_dir)) + "}}",
    ]
    return "\n".join(lines) + "\n"


def budget_tex(results_dir: Path) -> str:
    """``budget.tex``: the compute ledger (:func:`budget_rows`) as a table, and its total."""
    record = read_budget(results_dir)
    if record is None:
        return r"\emph{No compute ledger: run} \texttt{progal budget} \emph{first.}" + "\n"
    names = ["rule", "jobs", "measured CPU h", "estimated CPU h", "unpriced jobs"]
    table = small_table(names, budget_rows(record["summary"]), width=0.8)
    total = next((s for s in record["summary"] if s["rule"] == "[total]"), None)
    if total is None or "wall_h_lower_bound" not in total:
        return table
    return table + (
        f"The ledger's total, {total['cpu_h']:.1f} CPU hours, is at least "
        f"{total['wall_h_lower_bound']:.1f} hours of wall time on {record['cores']} cores, "
        "without the jobs no estimate prices.\n"
    )


def summary_tex(results_dir: Path) -> str:
    """``summary.tex``: page 1's answer, from the claims notebook's ``claims/claims.json``: the
    verdict rule, the verdicts counted by group (within ProGAL, against the baselines,
    absolute levels), ProGAL-VLA's headline levels beside the paper's with our intervals, and
    the comparisons that can be tested here (the rows README's "What we found" shows,
    :mod:`progal.reporting.readme`)."""
    from progal.reporting.claims import EXCEED_FACTOR, GROUPS, NOMINAL_FLOOR, VERDICTS
    from progal.reporting.readme import HEADLINE, headline_rows, testable_rows
    from progal.utils.io import read_json

    path = results_dir / "claims" / "claims.json"
    if not path.exists():
        return (
            r"\emph{No claims table: run} \texttt{./reproduce.sh table claims} \emph{first.}" + "\n"
        )
    doc = read_json(path)
    counts = doc["counts_by_group"]
    rule = (
        "Each claim of the paper is judged by a rule fixed in code before the results were "
        "read (\\texttt{src/progal/reporting/claims.py}): a comparison with a model whose "
        f"nominal success is below {NOMINAL_FLOOR * 100:.0f}\\% is \\emph{{not testable: the "
        "baseline fails nominally}; our 95\\% interval must exclude zero and hold the paper's "
        f"value, or our effect have its sign and 0.5--{EXCEED_FACTOR:g} times its size, to "
        f"\\emph{{replicate}}; beyond {EXCEED_FACTOR:g} times it \\emph{{exceeds}}; an interval "
        "holding both zero and the paper's value is \\emph{inconclusive at this n}; a level "
        "replicates when our interval holds the paper's number. Counts by group:"
    )
    header = ["verdict", *GROUPS, "all"]
    rows = [
        [escape(v), *(str(counts[g][v]) for g in GROUPS), str(counts["all"][v])]
        for v in VERDICTS
        if counts["all"][v]
    ]
    levels = [
        [f"{escape(m)} ({escape(t)})", p, escape(o), escape(v)]
        for m, t, p, o, v in headline_rows(doc["rows"], HEADLINE)
    ]
    tested = [[escape(c), p, escape(o), escape(v)] for c, _, p, o, v in testable_rows(doc["rows"])]
    source = escape(repo_relative(path))
    return (
        "\\section*{The answer}\n"
        + rule
        + "\n\n"
        + small_table([escape(h) for h in header], rows, width=0.8)
        + "\n\\noindent ProGAL-VLA's headline levels, the paper's and ours (95\\% interval: a "
        "two-level bootstrap over training seeds and episodes; Wilson's for Recall@1):\n\n"
        + small_table(["metric (paper table)", "paper", "ours", "verdict"], levels, width=0.8)
        + "\n\\noindent The comparisons that can be tested here (the reference model succeeds "
        "nominally):\n\n"
        + small_table(["claim", "paper", "ours", "verdict"], tested, width=0.8)
        + f"\n\\noindent Source: \\texttt{{{source}}}, written by \\texttt{{./reproduce.sh table "
        "claims} (notebook \\texttt{61\\_claims}); every claim's row is in the claims "
        "table below.\n"
    )


def run_data_keys(results_dir: Path) -> list[str]:
    """The demo builds the profile's final policies trained on (each ``train.json``'s
    ``data_key``; ``unrecorded`` for runs from before it was recorded), sorted."""
    from progal.builds import UNRECORDED
    from progal.utils.io import read_json

    found = {
        str(read_json(p).get("data_key") or UNRECORDED)
        for p in results_dir.glob("checkpoints/*/seed*/train.json")
    }
    return sorted(found)


#: CSV columns that hold a row's episode or query count (the first one found is named).
_COUNT_COLUMNS = ("n", "episodes", "queries", "instructions", "scenes")


def source_line(inc: Include, profile_name: str, results_dir: Path, built_at: str) -> str:
    """The provenance that ends the caption of ``inc``: the target and the command that
    rebuilds it, the file the report reads, the run (commit, data key), the seeds and where
    the counts are (a table's count column; a figure draws the table of its target)."""
    import pandas as pd

    from progal.config import load_profile
    from progal.workflow.targets import TARGETS

    target = TARGETS[inc.target]
    try:
        seeds = ", ".join(str(s) for s in load_profile(profile_name).seeds)
    except ConfigError:
        seeds = "as its files record"
    keys = run_data_keys(results_dir)
    data = (
        "data key " + ", ".join(keys) + (" (MIXED)" if len(keys) > 1 else "")
        if keys
        else "no trained policy"
    )
    counts = "n: in its figure's table"
    if inc.kind == "table":
        try:
            cols = list(pd.read_csv(inc.source(results_dir), nrows=0).columns)
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError):
            cols = []
        named = next((c for c in _COUNT_COLUMNS if c in cols), None)
        counts = f"n: column {named}" if named else "n: in its cells"
    return (
        f"[{target.id}: ./reproduce.sh {target.kind} {target.id} (notebooks/{target.stem}.py); "
        f"{repo_relative(inc.source(results_dir))}; run at {built_at}, {data}; "
        f"seeds {seeds}; {counts}]"
    )


def sources_tex(found: list[Include], profile_name: str, results_dir: Path, built_at: str) -> str:
    """``sources.tex``: one macro per table and figure of main.tex, its provenance
    (:func:`source_line`), which ``\\ProgalSource{target}{stem}`` prints at the end of the
    caption."""
    lines = []
    for inc in found:
        text = cell(source_line(inc, profile_name, results_dir, built_at))
        name = f"ProgalSrc@{inc.target}@{inc.stem}"
        lines.append(rf"\expandafter\def\csname {name}\endcsname{{\footnotesize {text}}}")
    return "\n".join(lines) + "\n"


def variants_tex() -> str:
    """``variants.tex``: the registered variants (the rows of ``progal variants``)."""
    from progal.models.commands import variant_rows

    rows = variant_rows()
    body = [[escape(str(v)) for v in r.values()] for r in rows]
    return small_table([escape(k) for k in rows[0]], body)


# ---------------------------------------------------------------------------------------------
# build


def pdflatex() -> str | None:
    return shutil.which("pdflatex")


def build(profile, compile_pdf: bool = True) -> dict:
    """Write the report's generated sources for ``profile`` and, where TeX is installed and
    ``compile_pdf``, compile it; returns the build record (also ``paper/build.json``)."""
    results_dir = profile.results_dir
    built_at = commit()  # before this build rewrites its own files
    if not MAIN_TEX.exists():
        raise ConfigError(f"{repo_relative(MAIN_TEX)} does not exist: the report has no source")
    found = includes(MAIN_TEX.read_text())
    missing = missing_sources(found, results_dir)
    if missing:
        raise ConfigError("the report needs results that are not there: " + "; ".join(missing))
    out = results_dir / "paper"
    (out / "tables").mkdir(parents=True, exist_ok=True)
    (out / "md").mkdir(parents=True, exist_ok=True)
    for inc in found:
        if inc.kind == "table":
            atomic_write_text(out / inc.generated, table_tex(inc.source(results_dir)))
    for name in NOTES:
        note = PAPER_DIR / f"{name}.md"
        atomic_write_text(
            out / "md" / f"{name}.tex", markdown_to_latex(note.read_text(), drop_title=True)
        )
    atomic_write_text(out / "run.tex", run_tex(profile.name, results_dir, built_at))
    atomic_write_text(out / "budget.tex", budget_tex(results_dir))
    atomic_write_text(out / "variants.tex", variants_tex())
    atomic_write_text(out / "summary.tex", summary_tex(results_dir))
    atomic_write_text(out / "sources.tex", sources_tex(found, profile.name, results_dir, built_at))
    record = {
        "profile": profile.name,
        "commit": built_at,
        "tables": [repo_relative(i.source(results_dir)) for i in found if i.kind == "table"],
        "figures": [repo_relative(i.source(results_dir)) for i in found if i.kind == "figure"],
        "pdf": None,
    }
    tex = pdflatex()
    if compile_pdf and tex:
        record["pdf"] = repo_relative(compile_report(tex, results_dir, out))
    elif compile_pdf:
        record["note"] = (
            "pdflatex is not installed: the sources are written; install TeX "
            "(apt-get install texlive-latex-recommended texlive-fonts-recommended) and rerun"
        )
    atomic_write_json(out / "build.json", record)
    return record


def compile_report(tex: str, results_dir: Path, out: Path) -> Path:
    """Run pdflatex twice from the repository root on main.tex with ``\\resultsdir`` set to
    the profile's results; the PDF replaces ``out/report.pdf`` only when both passes
    succeed. A failure is one error naming the log and its first LaTeX error."""
    env = dict(os.environ, SOURCE_DATE_EPOCH="0", FORCE_SOURCE_DATE="1")
    rel = repo_relative(results_dir)
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            tex,
            "-interaction=nonstopmode",
            "-halt-on-error",
            f"-output-directory={tmp}",
            "-jobname=report",
            r"\def\resultsdir{" + rel + r"}\input{paper/main.tex}",
        ]
        for _ in range(2):
            done = subprocess.run(cmd, cwd=REPO_ROOT, env=env, capture_output=True, text=True)
            log = out / "report.log"
            shutil.copy(Path(tmp) / "report.log", log)
            if done.returncode != 0:
                first = next(
                    (
                        ln
                        for ln in log.read_text(errors="replace").splitlines()
                        if ln.startswith("!")
                    ),
                    "no error line",
                )
                raise ConfigError(
                    f"pdflatex failed on paper/main.tex: {first} (log: {repo_relative(log)})"
                )
        pdf = out / "report.pdf"
        part = out / ".report.pdf.part"
        shutil.move(Path(tmp) / "report.pdf", part)  # the temporary folder may be another disk
        os.replace(part, pdf)
    return pdf


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--sources-only",
        action="store_true",
        help="write the generated LaTeX sources, do not run pdflatex",
    )


@command(
    "paper",
    "build the replication report (paper/main.tex) from the profile's results",
    _configure,
    profile=True,
)
def paper_cmd(args: argparse.Namespace) -> int:
    record = build(load_profile(args.profile), compile_pdf=not args.sources_only)
    print(json.dumps(record, indent=1))
    if record.get("note"):
        print(record["note"])
    return 0
