"""Contracts of the foundation: imports, profiles, atomic I/O, the CLI, doctor."""

from __future__ import annotations

import argparse
import ast
import copy
import inspect
import io
import json
import re
import subprocess
import sys
from collections.abc import Callable, Iterator
from importlib import resources
from pathlib import Path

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


def _calls_print_table(fn: Callable) -> bool:
    """Does ``fn``, or a function of its module that it calls (transitively), call
    ``print_table``? Read from the module's source, so a command that prints a table through
    a helper of its own module counts."""
    module = inspect.getmodule(fn)
    tree = ast.parse(inspect.getsource(module))
    defs = {n.name: n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    seen, todo = set(), [fn.__name__]
    while todo:
        name = todo.pop()
        if name in seen or name not in defs:
            continue
        seen.add(name)
        for node in ast.walk(defs[name]):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                if node.func.id == "print_table":
                    return True
                todo.append(node.func.id)
    return False


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    return build_parser()._subparsers._group_actions[0].choices


#: ``table=True`` commands whose ``--json`` prints one JSON document of their own, not a table.
JSON_NOT_A_TABLE = {"plan": "--json prints the plan (sub-goals, unresolved words) as one object"}


def test_every_table_command_has_json() -> None:
    """A command that prints a table is registered ``table=True`` (which gives it ``--json``),
    and a ``table=True`` command prints one: a table printed without ``--json`` is a table a
    script has to parse."""
    subs = _subparsers()
    for cmd in COMMANDS.values():
        prints_table = _calls_print_table(cmd.run) or cmd.name in JSON_NOT_A_TABLE
        assert prints_table == cmd.table, (
            f"{cmd.name}: table={cmd.table}, but it "
            f"{'prints' if not cmd.table else 'never prints'} a table (print_table)"
        )
        has_json = any("--json" in a.option_strings for a in subs[cmd.name]._actions)
        assert has_json == cmd.table, cmd.name


def _walk(parser: argparse.ArgumentParser, prog: str) -> Iterator[tuple[str, argparse.Action]]:
    """Every (command, argument) of ``parser`` and of its sub-commands, at any depth."""
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        yield prog, action
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _walk(sub, f"{prog} {name}")


def test_every_flag_has_help() -> None:
    """``progal <command> --help`` says what every argument is for."""
    missing = [
        f"{prog}: {'/'.join(a.option_strings) or a.dest}"
        for prog, a in _walk(build_parser(), "progal")
        if not a.help
    ]
    assert not missing, f"arguments without help: {missing}"


def test_profile_flag_is_the_shared_one() -> None:
    """``--profile`` is defined once (the registry's parent parser, ``profile=True``): every
    command that takes it has the same default and its registered help, and no command module
    adds one of its own."""
    from progal.command_registry import PROFILE_HELP

    subs = _subparsers()
    for cmd in COMMANDS.values():
        flag = [a for a in subs[cmd.name]._actions if "--profile" in a.option_strings]
        assert len(flag) == (cmd.profile is not None), cmd.name
        if flag:
            assert (flag[0].default, flag[0].help) == ("default", cmd.profile), cmd.name
    assert sum(c.profile == PROFILE_HELP for c in COMMANDS.values()) > 10
    src = Path(progal.__file__).parent
    own = [p for p in src.rglob("*.py") if '"--profile", default=' in p.read_text()]
    assert own == [src / "command_registry.py"], own


#: A string that is numbers formatted for people: a number, a count (``7/10``, with its rate
#: after it), a rate and its interval (``70.0 [39.7, 89.2]``), numbers joined (``10 / 12``).
NUMBER = r"-?\d+(?:\.\d+)?%?"
DISPLAY_NUMBERS = re.compile(
    rf"{NUMBER}|\d+/\d+(?:\s.*)?|{NUMBER}\s*\[{NUMBER},\s*{NUMBER}\]|{NUMBER}(?:\s*[/x,]\s*{NUMBER})+"
)


def _display_strings(value: object) -> list[str]:
    """Every string in a JSON value that carries formatted numbers."""
    if isinstance(value, str):
        return [value] if DISPLAY_NUMBERS.fullmatch(value.strip()) else []
    if isinstance(value, dict):
        value = list(value.values())
    if isinstance(value, list):
        return [s for v in value for s in _display_strings(v)]
    return []


def test_table_json_is_typed() -> None:
    """``--json`` of a table has numbers as numbers and a rate as its fields; the text table
    is the same rows formatted."""
    from progal.evaluation.metrics import wilson
    from progal.utils.tables import Count, print_table

    rows = [
        {"suite": "all", "success": wilson(7, 10), "per seed": {0: Count(3, 5)}, "s": 1.5},
        {"suite": "none", "success": None, "per seed": {}, "s": None},
    ]
    out = io.StringIO()
    print_table(rows, as_json=True, stream=out)
    first, second = json.loads(out.getvalue())
    assert set(first["success"]) == {"successes", "n", "rate", "lo", "hi"}
    assert (first["success"]["successes"], first["success"]["n"]) == (7, 10)
    assert first["per seed"] == {"0": {"successes": 3, "n": 5, "rate": 0.6}}
    assert second == {"suite": "none", "success": None, "per seed": {}, "s": None}
    assert not _display_strings([first, second])
    text = io.StringIO()
    print_table(rows, stream=text)
    assert "7/10 70.0 [39.7, 89.2]" in text.getvalue() and "0=3/5" in text.getvalue()


@pytest.mark.parametrize(
    "argv",
    [("targets",), ("variants",), ("profile", "smoke"), ("perturbations", "list")],
)
def test_table_commands_print_typed_json(argv: tuple[str, ...], capsys) -> None:
    """The table commands that read no results print JSON without formatted numbers."""
    assert main([*argv, "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows and not _display_strings(rows), _display_strings(rows)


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


_DRY_RUN = """
[Thu Dec 17 06:05:24 2026]
rule train_policy:
    output: results/p/checkpoints/progal/seed0/policy.pt
    benchmark: results/p/benchmarks/train_policy_progal_seed0.tsv
    wildcards: variant=progal, seed=0
    threads: 2
[Thu Dec 17 06:05:24 2026]
rule train_policy:
    benchmark: results/p/benchmarks/train_policy_progal_seed1.tsv
    wildcards: variant=progal, seed=1
[Thu Dec 17 06:05:24 2026]
localrule train_policy:
    benchmark: results/p/benchmarks/train_policy_base_oft_seed0.tsv
    wildcards: variant=base_oft, seed=0
[Thu Dec 17 06:05:24 2026]
rule train_policy:
    benchmark: results/p/benchmarks/train_policy_base_vla_seed0.tsv
    wildcards: variant=base_vla, seed=0
[Thu Dec 17 06:05:24 2026]
rule sweep_point:
    benchmark: results/p/benchmarks/sweep_base_oft_lr0.001_w64_c8.tsv
    wildcards: variant=base_oft, point=lr0.001_w64_c8
[Thu Dec 17 06:05:24 2026]
rule eval_latency:
    benchmark: results/p/benchmarks/eval_latency_progal.tsv
    wildcards: variant=progal
[Thu Dec 17 06:05:24 2026]
localrule all:
    input: results/p/checkpoints/progal/seed0/policy.pt
"""


def test_the_budget_prices_every_planned_job_by_its_kin_and_counts_the_rest() -> None:
    """A job's own benchmark, else another seed of its variant, else its (or its reference's)
    sweep point for a final training; a rule nothing has measured stays unpriced."""
    from progal.workflow.budget import parse_dry_run, price, summary

    jobs = parse_dry_run(_DRY_RUN)
    assert [j.rule for j in jobs] == ["train_policy"] * 4 + ["sweep_point", "eval_latency", "all"]
    assert jobs[0].wildcards == {"variant": "progal", "seed": "0"} and jobs[0].threads == 2
    measured = {"train_policy_progal_seed0": 300.0, "sweep_base_oft_lr0.001_w64_c8": 3000.0}
    rows = {r["job"]: r for r in price(jobs, measured)}
    assert len(rows) == 6  # `all` has no benchmark: it does no work of its own
    assert (
        rows["train_policy_progal_seed1"]["basis"],
        rows["train_policy_progal_seed1"]["cpu_s"],
    ) == ("kin", 300.0)
    assert rows["train_policy_base_oft_seed0"]["basis"] == "sweep point"
    assert rows["train_policy_base_vla_seed0"]["basis"] == "sweep point of base_oft"
    assert rows["eval_latency_progal"]["basis"] == "unpriced"
    # the sweep seed's final run of a variant selected at the cap is the sweep's own run
    again = {r["job"]: r for r in price(jobs, measured, frozenset({"train_policy_base_oft_seed0"}))}
    assert (
        again["train_policy_base_oft_seed0"]["basis"],
        again["train_policy_base_oft_seed0"]["cpu_s"],
    ) == ("the sweep's run", 0.0)
    assert again["train_policy_progal_seed0"]["basis"] == "measured"
    total = summary(list(rows.values()), cores=2)[-1]
    assert (total["measured_s"], total["estimated_s"], total["unpriced"]) == (3300.0, 6300.0, 1)
    assert total["wall_h_lower_bound"] == 9600.0 / 3600 / 2
    # a resumed training's benchmark measured its last leg; its record sums every leg
    resumed = {"train_policy_progal_seed0": 1200.0, "sweep_base_oft_lr0.001_w64_c8": 10.0}
    third = {r["job"]: r for r in price(jobs, measured, resumed=resumed)}
    assert (
        third["train_policy_progal_seed0"]["basis"],
        third["train_policy_progal_seed0"]["cpu_s"],
    ) == ("measured, resumed", 1200.0)
    assert third["train_policy_progal_seed1"]["cpu_s"] == 1200.0  # its kin's corrected price
    assert third["sweep_base_oft_lr0.001_w64_c8"]["basis"] == "measured"  # the larger stays
    resumed_total = summary(list(third.values()), cores=2)[-1]
    assert resumed_total["measured_s"] == 4200.0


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


def test_readme_maps_every_built_target_to_its_notebook() -> None:
    """README's 'From a paper table to the code' lists every built target with its notebook,
    so the chain id -> notebook -> rule -> command -> module is written down for each."""
    from progal.config import REPO_ROOT
    from progal.workflow.targets import TARGETS

    readme = (REPO_ROOT / "README.md").read_text()
    section = readme.split("## From a paper table to the code that makes it", 1)[1]
    section = section.split("\n## ", 1)[0]
    for target in TARGETS.values():
        if target.built:
            row = next(
                (ln for ln in section.splitlines() if ln.startswith(f"| `{target.id}` |")), None
            )
            assert row is not None, f"README's table lacks target {target.id}"
            assert f"`{target.stem}.py`" in row, f"{target.id}: README names another notebook"


def test_a_notebook_gets_the_profile_settings_its_parameters_cell_declares():
    from progal.config import load_profile
    from progal.workflow.commands import notebook_parameters
    from progal.workflow.targets import TARGETS

    smoke = load_profile("smoke")
    claims = notebook_parameters(TARGETS["claims"], smoke)
    assert claims == {
        "results_dir": "results/smoke",
        "out_dir": "results/smoke/claims",
        "boot": smoke.report.boot,
    }
    assert "boot" not in notebook_parameters(TARGETS["robustness"], smoke)
    assert load_profile("default").report.boot == 2000  # the committed claims' replicates
