"""The notebooks: parameters papermill can list, and every notebook executed on real results.

Each target's notebook (``notebooks/<nn>_<id>.py``, :mod:`progal.workflow.targets`) declares
its parameters in a ``parameters`` cell, typed and commented, so that papermill lists them
(``papermill --help-notebook``) and the workflow passes only what a notebook declares. The
last test executes every notebook with the workflow's own runner
(:func:`progal.workflow.commands.run_notebook`) on a copy of the committed default results,
and checks that none has an error output and that each one's tables are the committed ones.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import uuid
from pathlib import Path

import pytest

from progal.config import REPO_ROOT, RESULTS_ROOT_ENV, load_profile
from progal.workflow.targets import TARGETS

BUILT = [t for t in TARGETS.values() if t.built]


def test_every_target_has_a_notebook() -> None:
    assert list(TARGETS.values()) == BUILT, [t.id for t in TARGETS.values() if not t.built]


@pytest.mark.parametrize("target", BUILT, ids=lambda t: t.id)
def test_papermill_lists_every_parameter_typed_and_commented(target) -> None:
    """Every assignment of the parameters cell is listed by papermill with its type (an
    annotation papermill cannot parse, such as ``str | None``, hides the parameter), each has
    a comment line above it, and the workflow passes nothing the notebook does not declare."""
    from progal.workflow.commands import declared_parameters, notebook_parameters

    declared = declared_parameters(target)
    assert {"results_dir", "out_dir"} <= set(declared), f"{target.stem}: {sorted(declared)}"
    text = target.source.read_text()
    cell = text.split('# %% tags=["parameters"]', 1)[1].split("# %%", 1)[0]
    lines = [ln for ln in cell.strip().splitlines() if ln.strip()]
    assigned = [ln.split(":", 1)[0].split("=", 1)[0].strip() for ln in lines if "=" in ln]
    assert assigned == list(declared), f"{target.stem}: papermill lists {list(declared)}"
    for name, info in declared.items():
        assert info["inferred_type_name"] not in ("None", ""), f"{target.stem}: {name} untyped"
        i = next(k for k, ln in enumerate(lines) if ln.startswith(f"{name}:"))
        assert i > 0 and lines[i - 1].startswith("#"), f"{target.stem}: {name} has no comment"
    for profile in ("smoke", "default"):
        passed = notebook_parameters(target, load_profile(profile))
        assert set(passed) <= set(declared), f"{target.stem} gets undeclared {set(passed)}"


def _csv_rows(path: Path) -> list[list[str]]:
    with path.open(newline="") as f:
        return list(csv.reader(f))


def _cells_differ(got: list[list[str]], want: list[list[str]]) -> list[tuple]:
    """(row, column, got, want) of each cell that differs: text exactly, numbers to 1e-9
    relative. Another CPU sums in another order and moves a float's last bit (a bootstrap
    mean of 0.4847222222222222 on one AMD EPYC, 0.48472222222222217 on another); a table
    that changed in any digit a reader sees still fails."""
    if len(got) != len(want) or any(len(a) != len(b) for a, b in zip(got, want, strict=True)):
        return [("shape", None, [len(r) for r in got], [len(r) for r in want])]
    out = []
    for i, (a_row, b_row) in enumerate(zip(got, want, strict=True)):
        for j, (a, b) in enumerate(zip(a_row, b_row, strict=True)):
            if a == b:
                continue
            try:
                close = math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
            except ValueError:
                close = False
            if not close:
                out.append((i, j, a, b))
    return out


def test_cells_differ_by_a_digit_not_by_a_last_bit() -> None:
    rows = [["n", "rate"], ["720", "0.4847222222222222"]]
    assert _cells_differ([["n", "rate"], ["720", "0.48472222222222217"]], rows) == []
    assert _cells_differ([["n", "rate"], ["720", "0.4847"]], rows) == [
        (1, 1, "0.4847", "0.4847222222222222")
    ]
    assert _cells_differ([["n", "rate"], ["721", "0.4847222222222222"]], rows)[0][:2] == (1, 0)
    assert _cells_differ([["n", "rate"], ["nan", "x"]], [["n", "rate"], ["nan", "y"]])
    assert _cells_differ([["n"]], rows)[0][0] == "shape"


@pytest.mark.slow
def test_every_notebook_runs_on_the_committed_results(monkeypatch) -> None:
    """Each notebook executed by papermill as ``./reproduce.sh table ID`` runs it, on a copy of
    ``results/default`` under ``runs/`` (the results root a reproduction writes to, so nothing
    committed is touched): no error output in any cell, and every CSV table it writes equals
    the committed one cell for cell, numbers to 1e-9 relative (:func:`_cells_differ`;
    the notebooks only read and draw: the same results give the same tables, in another
    process). The claims notebook reads the committed
    ``claims/ours.json`` (its ``ours_path``) instead of redrawing 2000 bootstrap replicates per
    claim; ``tests/test_claims_ours.py`` covers that computation."""
    from progal.workflow.commands import declared_parameters, run_notebook

    committed = REPO_ROOT / "results" / "default"
    root = Path("runs") / f"pytest-notebooks-{uuid.uuid4().hex[:8]}"
    copy = REPO_ROOT / root / "default"
    skip = shutil.ignore_patterns("*.pt", "notebooks", "paper")  # the notebooks read no weights
    try:
        shutil.copytree(committed, copy, ignore=skip)
        monkeypatch.setenv(RESULTS_ROOT_ENV, str(root))
        profile = load_profile("default")
        assert profile.results_dir == copy
        for target in BUILT:
            overrides = {}
            if "ours_path" in declared_parameters(target):
                overrides["ours_path"] = str(root / "default" / target.id / "ours.json")
            nb = json.loads(run_notebook(target, profile, overrides).read_text())
            errors = [
                o for c in nb["cells"] for o in c.get("outputs", []) if o["output_type"] == "error"
            ]
            assert not errors, f"{target.stem}: {errors[0].get('ename')}"
            tables = sorted((copy / target.id).glob("*.csv"))
            assert tables, f"{target.stem} wrote no table under {target.id}/"
            for table in tables:
                want = committed / target.id / table.name
                differ = _cells_differ(_csv_rows(table), _csv_rows(want))
                assert not differ, f"{target.id}/{table.name} differs: {differ[:3]}"
    finally:
        shutil.rmtree(REPO_ROOT / root, ignore_errors=True)
