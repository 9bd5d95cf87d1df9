"""pi_slow never sees the held-out words, and the sealed lexicon is built by its stated rule."""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

import pytest
from sklearn.feature_extraction.text import ENGLISH_STOP_WORDS

from progal.envs.instructions import FUNCTION_WORDS, HELD_OUT_LEXICON, TRAIN_LEXICON

PLANNING = Path(__file__).resolve().parents[1] / "src" / "progal" / "planning"
# Content words that only the held-out lists contain: general English function words ("to",
# "from", "side") are not theirs, so they stay usable.
HELD_OUT_ONLY = sorted(
    HELD_OUT_LEXICON.words() - TRAIN_LEXICON.words() - FUNCTION_WORDS - ENGLISH_STOP_WORDS
)


def _texts(path: Path) -> list[tuple[int, str]]:
    """Every string literal (docstrings included) and comment of a module, with its line."""
    source = path.read_text()
    out = [
        (node.lineno, node.value)
        for node in ast.walk(ast.parse(source))
        if isinstance(node, ast.Constant) and isinstance(node.value, str)
    ]
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            out.append((tok.start[0], tok.string))
    return out


@pytest.mark.parametrize("path", sorted(PLANNING.glob("*.py")), ids=lambda p: p.name)
def test_planning_code_never_names_the_held_out_lists_or_their_words(path: Path) -> None:
    tree = ast.parse(path.read_text())
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    names |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    names |= {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names}
    modules = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not [n for n in names if "HELD_OUT" in n.upper()], f"{path.name} names a held-out list"
    assert "progal.envs.instructions" not in modules, f"{path.name} imports the word lists' module"
    leaks = [
        (line, w)
        for line, text in _texts(path)
        for w in re.findall(r"[a-z]+", text.lower())
        if w in HELD_OUT_ONLY
    ]
    assert not leaks, f"{path.name} names held-out-only words (line, word): {leaks}"


def test_the_leak_check_sees_a_leak(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text(f'"""doc"""\nX = "the {HELD_OUT_ONLY[0]} one"  # fine\n')
    assert any(HELD_OUT_ONLY[0] in t for _, t in _texts(bad))


def test_planning_code_never_imports_the_evaluation() -> None:
    for path in PLANNING.glob("*.py"):
        tree = ast.parse(path.read_text())
        modules = {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        modules |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert not [m for m in modules if m.startswith("progal.evaluation")], path.name


def test_sealed_lexicon_is_disjoint_seeded_and_committed() -> None:
    import json

    from progal.evaluation.lexicon import HALVES, SLOTS, build

    lex = build(0)
    assert build(0) == lex and build(1) != lex
    forms = {f for lx in (TRAIN_LEXICON, HELD_OUT_LEXICON) for f in _forms(lx)}
    for slot in SLOTS:
        owners: dict[str, str] = {}
        for value, halves in lex.words[slot].items():
            assert set(halves) == set(HALVES)
            tune, sealed = halves["tune"], halves["sealed"]
            assert not set(tune) & set(sealed) and len(tune) - len(sealed) in (0, 1)
            for w in tune + sealed:
                assert w not in forms and not set(w.split()) & set(HELD_OUT_ONLY), (slot, w)
                assert owners.setdefault(w, value) == value, (slot, w)
    committed = Path(__file__).resolve().parents[1] / "results" / "lexicon" / "sealed_v1.json"
    assert json.loads(committed.read_text())["words"] == lex.words  # the file is the rule's


def _forms(lex) -> set[str]:
    out = {*lex.grasp_verbs, *lex.place_verbs}
    for table in (lex.categories, lex.colours, lex.sizes, lex.relations, lex.receptacles):
        out |= {f for fs in table.values() for f in fs}
    return out


def test_sealed_half_needs_final_and_tune_half_scores(tmp_path: Path) -> None:
    from progal.cli import main

    lex = Path(__file__).resolve().parents[1] / "results" / "lexicon" / "sealed_v1.json"
    assert main(["plan-eval", "--lexicon", str(lex), "--half", "sealed", "--n", "1"]) == 2
    out = tmp_path / "tune.json"
    assert main(["plan-eval", "--lexicon", str(lex), "--n", "2", "--out", str(out)]) == 0
    import json

    rows = json.loads(out.read_text())["rows"]
    assert {r["key"] for r in rows} >= {"category", "colour", "relation", "all"}
    for r in rows:
        assert r["correct"] + r["refused"] + r["wrong"] == pytest.approx(1.0)
