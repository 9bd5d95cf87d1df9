"""Contracts of the foundation: imports, profiles, atomic I/O, the CLI, doctor."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from importlib import resources

import pytest

import progal
from progal.cli import COMMANDS, build_parser, main
from progal.config import (
    ConfigError,
    available_profiles,
    load_profile,
    profile_from_dict,
    profile_schema,
    schema_disagreements,
)
from progal.utils.io import CorruptResultError, atomic_write_json, atomic_write_text, read_json
from progal.workflow.targets import TARGETS, UnknownTargetError, get_target

SCHEMA = resources.files("progal.workflow").joinpath("config.schema.yaml")
SUBPACKAGES = [
    "envs",
    "perception",
    "planning",
    "models",
    "training",
    "evaluation",
    "theory",
    "workflow",
]


@pytest.mark.parametrize("sub", SUBPACKAGES)
def test_subpackages_import(sub: str) -> None:
    __import__(f"progal.{sub}")
    assert progal.__version__


@pytest.mark.parametrize("name", ["smoke", "default", "paper"])
def test_profiles_load(name: str) -> None:
    prof = load_profile(name)
    assert prof.name == name
    assert prof.seeds and prof.cores >= 1


def test_default_profile_has_three_seeds() -> None:
    assert len(load_profile("default").seeds) == 3


def test_profiles_on_disk_are_the_three_named() -> None:
    assert set(available_profiles()) >= {"smoke", "default", "paper"}


def _base() -> dict:
    return {"name": "t", "seeds": [0], "cores": 1, "device": "cpu"}


def test_unknown_key_is_named_with_the_valid_ones() -> None:
    with pytest.raises(ConfigError, match=r"'trian' was unexpected.*Valid keys here: .*train"):
        profile_from_dict({**_base(), "trian": {"steps": 1}})


def test_nested_unknown_key() -> None:
    with pytest.raises(ConfigError, match=r"train: .*'stepz' was unexpected"):
        profile_from_dict({**_base(), "train": {"stepz": 1}})


@pytest.mark.parametrize(
    ("patch", "match"),
    [
        ({"cores": 0}, "cores"),
        ({"device": "tpu"}, "device"),
        ({"seeds": []}, "seeds"),
        ({"train": {"batch_size": 10000}}, "batch_size"),
    ],
)
def test_bad_values_raise(patch: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        profile_from_dict({**_base(), **patch})


def test_unknown_profile_lists_choices() -> None:
    with pytest.raises(ConfigError, match="smoke"):
        load_profile("no-such-profile")


def test_schema_defaults_are_the_dataclasses() -> None:
    """Every key and default of the committed schema is a field and default of the
    dataclasses (the source of truth), and the other way round."""
    assert schema_disagreements() == []


def test_schema_disagreements_names_each_kind() -> None:
    schema = copy.deepcopy(profile_schema())
    train = schema["properties"]["train"]["properties"]
    train["lr"]["default"] = "1e-3"  # YAML 1.1 reads 1e-3 (no dot) as a string
    del train["log_every"]
    train["stepz"] = {"type": "integer"}
    del schema["properties"]["render"]["default"]
    schema["required"].remove("device")
    problems = "\n".join(schema_disagreements(schema))
    for expected in (
        'train.lr: schema default "1e-3", TrainConfig has 0.001',
        "train.log_every: a field of TrainConfig, not in the schema",
        "train.stepz: in the schema, not a field of TrainConfig",
        "render: schema default null, a section's is {}",
        "(top level): schema requires",
    ):
        assert expected in problems


def test_snakemake_fills_a_profile_as_the_dataclasses_do() -> None:
    """The Snakefile's ``validate`` fills absent keys (whole sections too) from the schema's
    defaults: a minimal profile reads the same in the rules as in the Python commands."""
    from snakemake.utils import validate

    data = {**_base(), "train": {"steps": 1000}}  # >= warmup_steps, which steps would clamp
    validate(data, str(SCHEMA))
    assert data == json.loads(json.dumps(profile_from_dict(copy.deepcopy(data)).to_dict()))


def test_atomic_write_keeps_old_file_on_failure(tmp_path) -> None:
    path = tmp_path / "r.json"
    atomic_write_json(path, {"a": 1})
    with pytest.raises(TypeError):
        atomic_write_json(path, {"a": object()})
    assert read_json(path) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]


def test_atomic_json_is_deterministic(tmp_path) -> None:
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    atomic_write_json(a, {"b": 2, "a": [1.5, 2]})
    atomic_write_json(b, {"a": [1.5, 2], "b": 2})
    assert a.read_bytes() == b.read_bytes()


def test_corrupt_results_file_says_what_to_do(tmp_path) -> None:
    path = atomic_write_text(tmp_path / "r.json", '{"a": 1')
    with pytest.raises(CorruptResultError, match="delete it and rerun"):
        read_json(path)


def test_every_table_command_has_json() -> None:
    parser = build_parser()
    for cmd in COMMANDS.values():
        if cmd.table:
            sub = parser._subparsers._group_actions[0].choices[cmd.name]
            assert any("--json" in a.option_strings for a in sub._actions), cmd.name


def test_targets_json(capsys) -> None:
    assert main(["targets", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["id"] for r in rows} == set(TARGETS)


def test_unbuilt_target_does_not_pretend() -> None:
    unbuilt = [t for t in TARGETS.values() if not t.built]
    for t in unbuilt:
        with pytest.raises(UnknownTargetError, match="not built yet"):
            get_target(t.kind, t.id)
    with pytest.raises(UnknownTargetError, match="unknown table"):
        get_target("table", "nope")


def test_profile_command_reports_bad_profile(capsys) -> None:
    assert main(["profile", "no-such-profile"]) == 2
    assert "choose one of" in capsys.readouterr().err


@pytest.mark.render
def test_doctor_reports_a_render_device() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "progal", "doctor", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    rows = {r["check"]: r["value"] for r in json.loads(out.stdout)}
    assert rows["render device"] != "none"
    assert rows["torch"].startswith("2.13.0")
    assert rows["mani-skill"] == "3.0.1"


def test_run_record_of_a_dirty_tree_carries_its_patch(tmp_path, monkeypatch) -> None:
    """A run made from uncommitted code is still named exactly: commit + run.diff (SHA-256)."""
    import hashlib

    from progal import config as config_mod

    monkeypatch.setattr(config_mod, "git_commit", lambda: {"commit": "abc", "dirty": True})
    config_mod.write_run_record(tmp_path, config_mod.EvalConfig())
    record = json.loads((tmp_path / "run.json").read_text())
    patch = (tmp_path / "run.diff").read_text()
    assert record["git"]["diff_sha256"] == hashlib.sha256(patch.encode()).hexdigest()


def test_stage_times_from_benchmark_files(tmp_path) -> None:
    from progal.workflow.commands import stage_times

    head = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"
    (tmp_path / "record_demos_object.tsv").write_text(
        head + "10.5\t0:00:10\t100\t0\t0\t0\t0\t0\t0\t20\n"
    )
    (tmp_path / "record_demos_goal.tsv").write_text(
        head + "4.5\t0:00:04\t300\t0\t0\t0\t0\t0\t0\t5\n"
    )
    (tmp_path / "train_policy_progal_seed0.tsv").write_text(
        head + "30\t0:00:30\t50\t0\t0\t0\t0\t0\t0\t55\n"
    )
    rows = {r["job"]: r for r in stage_times(tmp_path)}
    assert rows["[record_demos]"]["wall_s"] == 15.0 and rows["[record_demos]"]["cpu_s"] == 25.0
    assert rows["[record_demos]"]["max_rss_mb"] == 300.0
    assert rows["[total]"]["wall_s"] == 45.0 and rows["[total]"]["cpu_s"] == 80.0


def _imported_after(statement: str, modules: tuple[str, ...]) -> list[str]:
    """Which of ``modules`` a fresh interpreter has imported after running ``statement``."""
    code = (
        f"import sys; {statement}; "
        f"print(','.join(m for m in {modules!r} if m in sys.modules), file=sys.stderr)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return [m for m in out.stderr.strip().split(",") if m]


def test_the_command_line_starts_without_heavy_imports() -> None:
    """`progal --help` builds every subcommand's parser without importing torch, sklearn or the
    config validators (heavy imports live inside the commands): it starts in well under 1 s."""
    heavy = ("torch", "sklearn", "jsonschema", "scipy", "pandas")
    assert _imported_after("import progal.cli as c; c.build_parser()", heavy) == []


def test_reading_a_profile_imports_neither_torch_nor_the_iri_grammar() -> None:
    """`progal profile default` validates and prints a profile without torch, and without the
    grammar jsonschema's optional IRI checker builds on import (about 1 s): it starts fast."""
    statement = "from progal.cli import main; main(['profile', 'default'])"
    assert _imported_after(statement, ("torch", "sklearn", "rfc3987_syntax")) == []
