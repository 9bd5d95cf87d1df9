"""The replication report (progal.reporting.paper): its LaTeX rendering, the tables and
figures paper/main.tex names, and a build on a copy of the committed results (compiled where
pdflatex is installed)."""

from __future__ import annotations

import json
import shutil
import subprocess
import uuid
from types import SimpleNamespace

import pytest

from progal.config import REPO_ROOT, ConfigError
from progal.reporting import paper as P

COMMITTED = REPO_ROOT / "results" / "default"


def test_escape_prints_every_special_and_a_stray_character():
    assert P.escape(r"a_b & 50% $x #1 {y} ~ ^ \ <>") == (
        r"a\_\allowbreak{}b \& 50\% \$x \#1 \{y\} \textasciitilde{} "
        r"\textasciicircum{} \textbackslash{} \textless{}\textgreater{}"
    )
    assert P.escape("\u2265 3 \u00d7 caf\u00e9") == r"$\geq$ 3 $\times$ cafe"
    assert P.escape("\u4e00") == "[CJK UNIFIED IDEOGRAPH-4E00]"


def test_cell_rounds_long_numbers_for_print_and_keeps_counts():
    assert P.cell("0.123456789") == "0.1235"
    assert P.cell("[0.118377, 0.2061234] 11/120") == "[0.1184, 0.2061] 11/120"
    assert P.cell("12") == "12" and P.cell("1.0") == "1.0" and P.cell("") == "-"
    assert P.cell("runs/a_b.json") == r"runs/\allowbreak{}a\_\allowbreak{}b.json"


def test_markdown_note_renders_headings_lists_code_and_tables():
    md = (
        "# Title\n\nSome **bold** and *it* and `a_b/c.py`.\n\n## Part\n\n- one\n- two\n\n"
        "> quoted\n\n| x | y |\n|---|---|\n| 1 | [2] |\n"
    )
    tex = P.markdown_to_latex(md)
    assert r"\subsection*{Title}" in tex and r"\subsubsection*{Part}" in tex
    assert r"\textbf{bold}" in tex and r"\emph{it}" in tex
    assert r"\texttt{a\_\allowbreak{}b/\allowbreak{}c.py}" in tex
    assert tex.count(r"\item ") == 2 and r"\begin{quote}" in tex
    assert r"\begin{longtable}" in tex and r"\textbf{x} & \textbf{y} \\" in tex
    assert r"1 & {}[2] \\" in tex  # a row opening with "[" is not an optional argument


def test_column_widths_fill_the_line_and_follow_the_content():
    widths = P._column_widths([["id", "a long cell of prose " * 5], ["b", "c"]], 0.9)
    assert sum(widths) == pytest.approx(0.9)
    assert widths[0] < widths[1]


def test_main_tex_names_known_targets_and_the_committed_results_have_them():
    found = P.includes(P.MAIN_TEX.read_text())
    assert {i.kind for i in found} == {"table", "figure"}
    assert P.missing_sources(found, COMMITTED) == []


def test_an_unknown_target_is_refused():
    with pytest.raises(ConfigError, match="targets that do not exist: nope"):
        P.includes(r"\ProgalTable{nope}{x}{caption}")


@pytest.fixture
def results_copy(monkeypatch):
    """A copy of the committed results the report reads, under runs/ (inside the repository,
    where pdflatex finds it), as PROGAL_RESULTS_ROOT."""
    root = REPO_ROOT / "runs" / f"pytest-paper-{uuid.uuid4().hex[:8]}"
    found = P.includes(P.MAIN_TEX.read_text())
    extra = [COMMITTED / "budget.json", COMMITTED / "latency" / "latency_files.csv"]
    extra.append(COMMITTED / "claims" / "claims.json")  # page 1's summary
    for src in [i.source(COMMITTED) for i in found] + extra:
        dst = root / "default" / src.relative_to(COMMITTED)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(src, dst)
    monkeypatch.setenv("PROGAL_RESULTS_ROOT", str(root.relative_to(REPO_ROOT)))
    yield root / "default"
    shutil.rmtree(root)


def _profile(results_dir):
    return SimpleNamespace(name="default", results_dir=results_dir)


def test_build_writes_every_table_and_note(results_copy):
    record = P.build(_profile(results_copy), compile_pdf=False)
    out = results_copy / "paper"
    tables = [i for i in P.includes(P.MAIN_TEX.read_text()) if i.kind == "table"]
    assert all((out / i.generated).exists() for i in tables)
    assert len(record["tables"]) == len(tables) and record["pdf"] is None
    for name in (
        "run.tex",
        "budget.tex",
        "variants.tex",
        "summary.tex",
        *(f"md/{n}.tex" for n in P.NOTES),
    ):
        assert (out / name).stat().st_size > 0
    assert r"\newcommand{\ProgalMachine}" in (out / "run.tex").read_text()
    assert "hours of wall time on 2 cores" in (out / "budget.tex").read_text()
    summary = (out / "summary.tex").read_text()  # page 1: the verdicts by group, from the claims
    assert "not testable: the baseline fails nominally" in summary and "within ProGAL" in summary
    # the robustness table keeps the notebook's cells: its first row's variant is there
    assert "progal" in (out / "tables" / "robustness-robustness.tex").read_text()
    assert json.loads((out / "build.json").read_text())["profile"] == "default"


def test_a_missing_table_names_the_command_that_writes_it(results_copy):
    (results_copy / "cab" / "cab.csv").unlink()
    with pytest.raises(ConfigError, match=r"cab/cab.csv \(./reproduce.sh table cab\)"):
        P.build(_profile(results_copy), compile_pdf=False)
    assert not (results_copy / "paper").exists()  # nothing written before the check


def test_a_corrupted_table_is_one_clear_error(results_copy):
    (results_copy / "cab" / "cab.csv").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match="is not a readable table"):
        P.build(_profile(results_copy), compile_pdf=False)


@pytest.mark.skipif(P.pdflatex() is None, reason="pdflatex is not installed")
def test_report_compiles_and_the_same_sources_give_the_same_pdf(results_copy):
    first = P.build(_profile(results_copy))
    pdf = REPO_ROOT / first["pdf"]
    digest = pdf.read_bytes()
    P.build(_profile(results_copy))
    assert pdf.read_bytes() == digest
    if shutil.which("pdfinfo"):  # poppler's, where installed
        info = subprocess.run(["pdfinfo", str(pdf)], capture_output=True, text=True, check=True)
        pages = next(ln for ln in info.stdout.splitlines() if ln.startswith("Pages"))
        assert int(pages.split()[1]) > 5


def test_a_note_keeps_its_title_out_of_the_report_section():
    tex = P.markdown_to_latex("# Title\n\ntext\n\n## Part\n\nmore\n", drop_title=True)
    assert "Title" not in tex and r"\subsection*{Part}" in tex and "text" in tex
