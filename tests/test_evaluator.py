"""The evaluator: cells, resumable row files, the policy protocol (the expert through it)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from progal.config import ConfigError
from progal.evaluation.evaluator import RowFile, plan_cells, summarise
from progal.seeds import EVAL_SEED_BASE, VALIDATION_SEED_BASE


def test_cells_spread_suites_pair_scenes_and_filter() -> None:
    cells = plan_cells("perturbations", [0], 2, VALIDATION_SEED_BASE)
    assert len(cells) == 24 * 5 * 2 and len({c.key for c in cells}) == len(cells)
    assert {c.suite for c in cells} == {"object", "spatial", "goal", "long"}
    # the same episode index is the same scene under every perturbation (paired design)
    assert {c.scene_seed for c in cells if c.episode == 0} == {VALIDATION_SEED_BASE}
    cam = plan_cells("perturbations", [0, 1], 1, VALIDATION_SEED_BASE, only="camera/viewpoint")
    assert {c.perturbation for c in cam} == {f"camera/viewpoint:{k}" for k in range(1, 6)}
    assert {c.scene_seed for c in cam if c.seed == 1} == {VALIDATION_SEED_BASE + 10_000}
    with pytest.raises(ConfigError, match="matches no perturbation"):
        plan_cells("perturbations", [0], 1, VALIDATION_SEED_BASE, only="nonsense")
    with pytest.raises(ConfigError, match="at least 1"):
        plan_cells("nominal", [0], 0, VALIDATION_SEED_BASE)
    top = plan_cells("perturbations", [0], 1, VALIDATION_SEED_BASE, levels=[5])
    assert len(top) == 24 and all(c.perturbation.endswith(":5") for c in top)
    assert len(plan_cells("nominal", [0], 1, VALIDATION_SEED_BASE, levels=[5])) == 4


def test_the_nominal_plan_runs_every_suite_on_the_rollouts_scenes() -> None:
    """``eval.episodes_per_cell`` nominal episodes in each suite, seed ``i`` of each suite being
    ``progal rollout``'s episode ``i`` (:func:`progal.evaluation.rollout.evaluate`); 10 per
    cell used to give 3/3/2/2 episodes over the suites."""
    from collections import Counter

    cells = plan_cells("nominal", [0, 2], 10, VALIDATION_SEED_BASE)
    assert Counter(c.suite for c in cells) == {s: 20 for s in ("spatial", "object", "goal", "long")}
    assert len({c.key for c in cells}) == len(cells) == 80
    spatial = [c.scene_seed for c in cells if c.suite == "spatial" and c.seed == 2]
    assert spatial == [VALIDATION_SEED_BASE + 20_000 + i for i in range(10)]


def test_a_filtered_plan_holds_the_full_plans_cells() -> None:
    """--only and the profile's levels pick cells out of the full plan; they never move an
    episode to another suite (rows of a filtered run and of a full one may share a file)."""
    full = set(plan_cells("perturbations", [0, 1], 2, VALIDATION_SEED_BASE))
    for kw in ({"only": "light"}, {"only": "sensor/gaussian"}, {"levels": [5]}):
        part = plan_cells("perturbations", [0, 1], 2, VALIDATION_SEED_BASE, **kw)
        assert part and set(part) <= full


def _fake_task(history: dict):
    """A run_task whose episode outcome depends on what its env ran before (as ManiSkill's
    does): success iff the episode is the first of its env."""
    from types import SimpleNamespace

    def run(args):
        _, cells, *_ = args
        out = []
        for n, c in enumerate(cells):
            history.setdefault(c.key, []).append(n)
            r = SimpleNamespace(
                success=n == 0,
                outcome="success" if n == 0 else "timeout",
                steps=n,
                frames=n,
                clarified=False,
                first_entropy=None,
                instruction="i",
                instruction_type="simple",
                wall_s=0.0,
                extra={},
            )
            out.append((c, r, False))
        return out

    return run


def test_a_resumed_or_extended_run_writes_the_rows_of_an_unbroken_one(
    tmp_path, monkeypatch, capsys
) -> None:
    from progal.evaluation import evaluator
    from progal.evaluation.evaluator import AgentSpec, run_cells

    history: dict = {}
    monkeypatch.setattr(evaluator, "run_task", _fake_task(history))
    spec, ident = AgentSpec("fake"), {"policy": "fake", "checkpoint_sha256": "a"}
    cells = plan_cells("nominal", [0], 2, VALIDATION_SEED_BASE)  # two episodes per suite
    run_cells(spec, cells, tmp_path / "whole", ident, progress=False)
    whole = (tmp_path / "whole" / "seed0.jsonl").read_bytes()
    # a run cut after one episode of every task, then resumed
    first = [c for c in cells if c.episode < 1]
    run_cells(spec, first, tmp_path / "cut", ident, progress=False)
    run_cells(spec, cells, tmp_path / "cut", ident, progress=False)
    assert (tmp_path / "cut" / "seed0.jsonl").read_bytes() == whole
    # each resumed task reran its recorded episode first, and kept its recorded row
    assert history[cells[0].key] == [0, 0, 0] and "differ" not in capsys.readouterr().err
    # a row that its rerun contradicts (a run that was not deterministic) is kept and
    # reported: extending the plan by a 3rd episode a suite reruns every task (0, 1 and 2)
    path = tmp_path / "cut" / "seed0.jsonl"
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    assert rows[4]["episode"] == 1 and rows[4]["suite"] == rows[0]["suite"]
    rows[4]["success"] = not rows[4]["success"]
    path.write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))
    more = plan_cells("nominal", [0], 3, VALIDATION_SEED_BASE)
    run_cells(spec, more, tmp_path / "cut", ident, progress=False)
    assert json.loads(path.read_text().splitlines()[4]) == rows[4]
    assert "1 recorded rows differ from their rerun" in capsys.readouterr().err


def test_profile_levels_are_validated() -> None:
    from progal.config import EvalConfig

    assert EvalConfig().perturbation_levels == (1, 2, 3, 4, 5)
    assert EvalConfig(perturbation_levels=[5, 3]).perturbation_levels == (5, 3)
    for bad in ([], [0], [6], [2, 2]):
        with pytest.raises(ConfigError, match="perturbation_levels"):
            EvalConfig(perturbation_levels=bad)
    assert EvalConfig().max_steps == 0  # each suite's own limit
    with pytest.raises(ConfigError, match="max_steps"):
        EvalConfig(max_steps=-1)


def _row(key: str, perturbation: str = "", episode: int = 0, **kw) -> dict:
    return {"key": key, "perturbation": perturbation, "episode": episode, **kw}


def test_row_file_resumes_cuts_a_torn_line_and_refuses_another_checkpoint(tmp_path) -> None:
    path = tmp_path / "seed0.jsonl"
    ident = {"policy": "p", "checkpoint_sha256": "aa", "config_hash": "c"}
    f = RowFile(path, ident)
    f.append(_row("b", "x", 1), {"wall_s": 1.0})
    f.append(_row("a", "x", 0), {"wall_s": 2.0})
    with open(path, "a") as fh:
        fh.write('{"key": "c", "perturb')  # a run killed mid-write
    again = RowFile(path, ident)
    assert set(again.rows) == {"a", "b"} and path.read_text().endswith("}\n")
    again.canonical()
    first = path.read_bytes()
    RowFile(path, ident).canonical()
    assert path.read_bytes() == first  # the same bytes, whatever the completion order was
    assert [json.loads(line)["key"] for line in first.decode().splitlines()] == ["a", "b"]
    assert (
        "wall_s" not in first.decode() and "wall_s" in (tmp_path / "seed0.timing.jsonl").read_text()
    )
    with pytest.raises(ConfigError, match="never pooled"):
        RowFile(path, {**ident, "checkpoint_sha256": "bb"})


def test_summary_has_both_totals() -> None:
    rows = [{"dimension": "camera", "success": s} for s in (1, 1, 1, 0)]
    rows += [{"dimension": "light", "success": s} for s in (1, 0)]
    table = {r["dimension"]: r for r in summarise(rows)}
    assert table["micro"]["rate"] == pytest.approx(4 / 6)
    assert table["mean of dimensions"]["rate"] == pytest.approx((0.75 + 0.5) / 2)


def test_load_policy_errors() -> None:
    from progal.evaluation.protocol import load_policy

    for spec, match in [
        ("nocolon", "package.module:Class"),
        ("no.such.module:X", "cannot import"),
        ("progal.evaluation.protocol:Nope", "has no Nope"),
        ("progal.evaluation.protocol:load_policy", "has no class load_policy"),
        ("progal.evaluation.protocol:AgentStep", "lacks reset, act"),
    ]:
        with pytest.raises(ConfigError, match=match):
            load_policy(spec)


def test_a_bad_policy_is_refused_before_anything_is_written(tmp_path: Path, capsys) -> None:
    """`progal eval --policy` checks the class before it plans a cell: one line, exit 2, and
    no output folder (it used to open the progress bar and make the folder first)."""
    from progal.cli import main

    out = tmp_path / "rows"
    args = ["eval", "--benchmark", "nominal", "--profile", "smoke", "--seeds", "0"]
    assert main([*args, "--policy", "progal.evaluation.protocol:Nope", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no Nope" in err[0]
    assert not out.exists()


@pytest.mark.render
def test_the_expert_through_the_protocol(tmp_path: Path, capsys) -> None:
    """`progal eval --policy ...:ExpertPolicy` runs the real closed loop; a rerun adds nothing.
    The smoke profile without its episode cap: the expert needs the suite's own limit."""
    import yaml

    from progal.cli import main
    from progal.config import REPO_ROOT

    profile = yaml.safe_load((REPO_ROOT / "configs" / "smoke.yaml").read_text())
    profile["eval"]["max_steps"] = 0
    profile["name"] = "smoke-uncapped"
    (tmp_path / "smoke.yaml").write_text(yaml.safe_dump(profile))
    args = [
        "eval",
        "--benchmark",
        "nominal",
        "--profile",
        str(tmp_path / "smoke.yaml"),
        "--seeds",
        "0",
        "--episodes-per-cell",
        "1",
        "--workers",
        "1",
        "--out",
        str(tmp_path),
        "--json",
        "--policy",
        "progal.evaluation.protocol:ExpertPolicy",
    ]
    assert main(args) == 0
    table = json.loads(capsys.readouterr().out)
    rows = [json.loads(line) for line in (tmp_path / "seed0.jsonl").read_text().splitlines()]
    # one episode in each suite, on the first validation scene
    assert sorted(r["suite"] for r in rows) == ["goal", "long", "object", "spatial"]
    assert all(r["privileged"] and r["success"] for r in rows)
    assert {r["scene_seed"] for r in rows} == {VALIDATION_SEED_BASE} and table[0]["n"] == 4
    before = (tmp_path / "seed0.jsonl").read_bytes()
    assert main(args) == 0
    assert (tmp_path / "seed0.jsonl").read_bytes() == before
    assert main([*args[:-2], "--split", "evaluation", "--policy", args[-1]]) == 2  # needs --final
    assert EVAL_SEED_BASE > VALIDATION_SEED_BASE


def test_latency_table_weights_frames() -> None:
    from progal.evaluation.eval_commands import latency_table
    from progal.evaluation.rollout import EpisodeResult

    def result(frames: int, agent: float) -> EpisodeResult:
        return EpisodeResult(
            "object",
            0,
            None,
            True,
            "success",
            10 * frames,
            False,
            None,
            "",
            "simple",
            frames,
            1.0,
            {"latency_ms": {"agent_ms": agent, "render_ms": 10.0}},
        )

    table = {r["component"]: r["value"] for r in latency_table([result(1, 10.0), result(3, 30.0)])}
    assert table["agent"] == pytest.approx(25.0) and table["render"] == pytest.approx(10.0)
    assert table["fps (render + agent)"] == pytest.approx(1000 / 35)
    assert table["control loop (whole episodes)"] == pytest.approx(40 / 2)
