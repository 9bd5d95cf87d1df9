"""``progal verify`` re-simulates committed episodes alone and compares them with their records."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from progal.evaluation.verify import ENTROPY_TOL, compare, sample


def _rec(**kw) -> dict:
    base = {
        "success": False,
        "outcome": "planning_fail",
        "steps": 16,
        "frames": 2,
        "clarified": False,
        "instruction": "put the red block on the blue plate",
        "instruction_type": "relational",
        "first_entropy": 0.25,
    }
    return base | kw


def test_compare_is_exact_on_discrete_fields_and_tolerant_on_the_entropy() -> None:
    assert compare(_rec(), _rec(first_entropy=0.25 + ENTROPY_TOL / 2)) == {}
    assert set(compare(_rec(), _rec(first_entropy=0.25 + 2 * ENTROPY_TOL))) == {"first_entropy"}
    assert compare(_rec(), _rec(steps=17)) == {"steps": (16, 17)}
    assert set(compare(_rec(), _rec(first_entropy=None))) == {"first_entropy"}


def test_the_sample_holds_every_table_and_variant_and_is_seeded() -> None:
    from progal.evaluation.verify import Sampled

    items = [
        Sampled(t, v, 0, Path("p.pt"), "", {"i": i}, Path("r"))
        for t in ("nominal", "perturbations")
        for v in ("progal", "base_oft")
        for i in range(5)
    ]
    a, b = sample(items, 2, seed=3), sample(items, 2, seed=3)
    assert a == b and len(a) == 8
    assert {(s.table, s.variant) for s in a} == {(s.table, s.variant) for s in items}
    assert sample(items, 2, seed=4) != a


@pytest.mark.render
@pytest.mark.slow
def test_verify_reproduces_a_run_and_catches_a_changed_record(tmp_path, monkeypatch, capsys):
    """Nominal rollouts and one perturbation episode of an (untrained) oracle-perception model,
    written by the library's own evaluation paths, re-simulate identically one by one; a record
    changed afterwards is reported by field, exit 1."""
    import progal.config as config_mod
    from progal.cli import main
    from progal.config import REPO_ROOT, load_profile
    from progal.evaluation.evaluator import AgentSpec, Cell, run_cells
    from progal.evaluation.nominal import rollout_suites
    from progal.models.checkpoint import save_checkpoint
    from progal.models.configuration import variant_config
    from progal.models.modeling import make_policy
    from progal.seeds import EVAL_SEED_BASE
    from progal.utils.io import file_digest

    profile = yaml.safe_load((REPO_ROOT / "configs" / "smoke.yaml").read_text())
    profile["name"] = "verify-test"
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(profile))
    monkeypatch.setattr(config_mod, "results_root", lambda: tmp_path / "results")
    p = load_profile(str(tmp_path / "p.yaml"))
    ckpt = p.results_dir / "checkpoints" / "progal_oracle" / "seed0" / "policy.pt"
    ckpt.parent.mkdir(parents=True)
    save_checkpoint(ckpt, make_policy(variant_config("progal_oracle")), seed=0)
    out = p.results_dir / "rollouts" / "progal_oracle" / "seed0"
    rollout_suites(p, "progal_oracle", 0, ckpt, ["spatial"], 2, out=out, split="evaluation")
    rec = json.loads((out / "spatial.json").read_text())
    spec = AgentSpec("progal_oracle", checkpoint=str(ckpt))
    cell = Cell("perturbations", 0, "light/intensity:3", 0, "goal", EVAL_SEED_BASE + 1)
    identity = {"policy": "progal_oracle", "checkpoint_sha256": file_digest(ckpt)}
    folder = p.results_dir / "eval" / "perturbations" / "evaluation" / "progal_oracle"
    run_cells(spec, [cell], folder, identity, final=True, resolution=64, max_steps=16,
              progress=False)  # fmt: skip

    args = ["verify", "--profile", str(tmp_path / "p.yaml"), "--per-variant", "2", "--json"]
    assert main(args) == 0
    table = {r["table"]: r for r in json.loads(capsys.readouterr().out)}
    assert table["nominal"]["identical"] == "2/2" and table["perturbations"]["identical"] == "1/1"

    rec["episodes"][1]["steps"] += 1
    (out / "spatial.json").write_text(json.dumps(rec))
    assert main(args) == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out)[0]["identical"] == "1/2"
    assert "'steps'" in captured.err and "spatial.json" in captured.err


def test_cab_and_language_ignorance_records_are_compared_by_their_own_fields() -> None:
    row = {"text": "grasp the red mug", "pick": "correct", "correct": 1, "entropy": 0.3}
    assert compare(row, row | {"entropy": 0.3 + ENTROPY_TOL / 2}, "cab") == {}
    assert set(compare(row, row | {"pick": "wrong", "correct": 0}, "cab")) == {"pick", "correct"}
    probe = {"instructions": ["a", "b"], "classes": ["sector1", "clarify"]}
    rerun = {"instructions": ("a", "b"), "classes": ("sector1", "clarify")}
    assert compare(probe, rerun, "language-ignorance") == {}
    moved = rerun | {"classes": ("sector1", "sector2")}
    assert set(compare(probe, moved, "language-ignorance")) == {"classes"}


def test_every_table_lists_the_committed_records_of_the_default_profile() -> None:
    """Each table of verify finds records in the committed default results, and each record
    names a checkpoint path and the file it came from."""
    from progal.config import load_profile
    from progal.evaluation.verify import TABLES

    results = load_profile("default").results_dir
    for table, records in ((t, f(results)) for t, f in TABLES.items()):
        assert records, table
        assert all(r.table == table and r.source.is_file() for r in records)
        assert {r.kind for r in records} <= {"episode", "cab", "language-ignorance"}


def test_the_cpu_kernels_are_pinned_to_avx2_where_the_cpu_has_it() -> None:
    """Importing progal pins ATen's, oneDNN's and MKL's code paths to AVX2 on a CPU that has
    it (so an AVX-512 machine computes as the committed AVX2 one did), and keeps a user's own
    setting."""
    import os
    import subprocess
    import sys

    cpuinfo = Path("/proc/cpuinfo")
    has_avx2 = cpuinfo.exists() and " avx2" in cpuinfo.read_text(errors="replace")
    names = ("ATEN_CPU_CAPABILITY", "ONEDNN_MAX_CPU_ISA", "MKL_CBWR")
    env = {k: v for k, v in os.environ.items() if k not in names}
    code = f"import os, progal; print([os.environ.get(n) for n in {names!r}])"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    expected = ["avx2", "AVX2", "AVX2"] if has_avx2 else [None, None, None]
    assert out.stdout.strip() == repr(expected)
    env["MKL_CBWR"] = "COMPATIBLE"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip().endswith("'COMPATIBLE']")
