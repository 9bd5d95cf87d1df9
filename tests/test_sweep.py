"""The baseline sweep: its grid, point names, the in-budget selection rule, and the errors a
user meets (a point off the grid, training before the sweep ran, a bad sweep section).

The sweep's training and validation rollouts run end to end in the smoke profile (CI), whose
``sweep`` section drives ``sweep_point`` / ``sweep_select`` before ``train_policy``.
"""

from __future__ import annotations

import dataclasses

import pytest

from progal.config import ConfigError, SweepConfig, load_profile, profile_from_dict
from progal.evaluation.rollout import EVAL_SEED_BASE, VALIDATION_SEED_BASE
from progal.training import sweep


def _profile(**sweep_section):
    data = {
        "name": "t",
        "seeds": [0],
        "cores": 1,
        "device": "cpu",
        "variants": ["progal", "no_gac", "base_vla", "base_oft"],
        "train": {"steps": 100},
        "sweep": {"variants": ["base_oft"], **sweep_section},
    }
    return profile_from_dict(data)


def _profile_file(tmp_path, name: str, seeds: list[int], variants: list[str], **extra):
    """A profile YAML in ``tmp_path`` (what a command's ``--profile`` reads) and its path."""
    import yaml

    cfg = tmp_path / "p.yaml"
    data = {"name": name, "seeds": seeds, "cores": 1, "device": "cpu", "variants": variants}
    cfg.write_text(yaml.safe_dump({**data, **extra}))
    return cfg


def test_grid_varies_one_axis_at_a_time_around_the_base_point() -> None:
    p = _profile(
        variants=["base_vla", "base_oft", "progal"],
        lr=[0.001, 0.0003],
        width=[64, 128],
        chunk=[1, 8],
        dropout=[0.0, 0.1],
        curve=[25, 50, 100],
    )
    names = sweep.grid(p, "base_vla")
    assert names == [
        "lr0.001_w64_c1",
        "lr0.0003_w64_c1",
        "lr0.001_w128_c1",
        "lr0.001_w64_c8",
        "lr0.001_w64_c1_d0.1",
    ]
    assert all(sweep.parse_point(p, "base_vla", n) for n in names)
    assert sweep.parse_point(p, "base_vla", "lr0.001_w64_c8") == (0.001, 64, 8, 0.0)
    assert sweep.parse_point(p, "base_vla", "lr0.001_w64_c1_d0.1").dropout == 0.1
    assert sweep.point_overrides("base_vla", sweep.parse_point(p, "base_vla", names[-1])) == {
        "dim": 64,
        "chunk": 1,
        "dropout": 0.1,
    }
    # Base OFT keeps its chunk of 8; the full model sweeps its learning rate only
    assert sweep.grid(p, "base_oft") == [
        "lr0.001_w64_c8",
        "lr0.0003_w64_c8",
        "lr0.001_w128_c8",
        "lr0.001_w64_c8_d0.1",
    ]
    assert sweep.grid(p, "progal") == ["lr0.001_w128_c8", "lr0.0003_w128_c8"]
    assert sweep.curve(p) == (25, 50, 100)
    with pytest.raises(ConfigError, match="not a point"):
        sweep.parse_point(p, "base_vla", "lr0.0003_w128_c1")  # two axes changed


def test_empty_curve_means_the_cap() -> None:
    assert sweep.curve(_profile()) == (100,)


def test_point_off_the_grid_names_the_grid() -> None:
    p = _profile(lr=[0.001])
    with pytest.raises(ConfigError, match=r"lr0\.001_w128_c8"):
        sweep.parse_point(p, "base_oft", "lr0.01_w128_c8")


def _point(
    name: str, rate: float, steps: int, lr: float = 1e-3, width: int = 128, loss: float = 0.1
) -> dict:
    return {
        "point": name,
        "validation_rate": rate,
        "steps": steps,
        "lr": lr,
        "width": width,
        "chunk": 8,
        "validation_loss": loss,
    }


def test_selection_stays_within_the_budget_and_breaks_ties_fixedly() -> None:
    points = [
        _point("a", 0.5, 100),
        _point("b", 0.9, 200),
        _point("c", 0.5, 50),
        _point("d", 0.5, 50, lr=3e-4),
    ]
    assert sweep.select(points, budget=100)["point"] == "d"  # b is over budget; ties: steps, lr
    assert sweep.select(points, budget=200)["point"] == "b"
    with pytest.raises(ConfigError, match="budget"):
        sweep.select(points, budget=10)


def test_equal_validation_success_goes_to_the_lower_validation_loss() -> None:
    """All-zero validation success (the first default Base OFT sweep) is decided by the loss
    on the validation demos, not by the fixed order alone."""
    points = [
        _point("slow", 0.0, 50, lr=3e-4, loss=0.20),
        _point("fast", 0.0, 50, loss=0.12),
        _point("long", 0.0, 100, loss=0.09),
    ]
    assert sweep.select(points, budget=100)["point"] == "long"
    assert sweep.select(points, budget=50)["point"] == "fast"
    assert sweep.select([*points, _point("good", 0.1, 50, loss=0.5)], 100)["point"] == "good"


def test_training_a_swept_variant_before_the_sweep_says_what_to_run(tmp_path) -> None:
    p = dataclasses.replace(
        _profile(variants=["progal", "base_oft"]), name=f"missing-{tmp_path.name}"
    )
    with pytest.raises(ConfigError, match="run the sweep first"):
        sweep.selected(p, "base_oft")
    with pytest.raises(ConfigError, match="sweeps progal"):  # an ablation: the full model's
        sweep.selected(p, "no_gac")
    assert sweep.selected(p, "base_vla") is None  # not swept: the profile's train section


def test_the_selected_budget_and_overrides_reach_training(tmp_path) -> None:
    from progal.utils.io import atomic_write_json

    p = dataclasses.replace(
        _profile(variants=["progal", "base_vla"]), name=f"selected-{tmp_path.name}"
    )
    try:
        for v, w, c in (("progal", 128, 8), ("base_vla", 64, 8)):
            atomic_write_json(
                sweep.sweep_dir(p, v) / "best.json",
                {"lr": 3e-4, "width": w, "chunk": c, "steps": 50},
            )
        vla = sweep.selected(p, "base_vla")
        assert (vla["lr"], vla["steps"], vla["overrides"]) == (
            3e-4,
            50,
            {"dim": 64, "chunk": 8, "dropout": 0.0},
        )
        ablation = sweep.selected(p, "no_gac")
        assert (ablation["steps"], ablation["overrides"]) == (50, {})
        assert sweep.selected(p, "base_oft") is None  # swept by nobody: the train section
    finally:
        import shutil

        shutil.rmtree(p.results_dir, ignore_errors=True)


def test_the_oracle_control_trains_with_base_ofts_selection(tmp_path) -> None:
    """base_oft_oracle is not swept: it takes Base OFT's lr, steps and width (its point's
    overrides), so it differs from the Base OFT it is compared with in oracle_maps only."""
    from progal.models.configuration import tuned_as
    from progal.utils.io import atomic_write_json

    assert tuned_as("base_oft_oracle") == "base_oft" and tuned_as("no_gac") == "progal"
    assert tuned_as("base_vla") == "base_vla"  # its own model: tuned only by its own sweep
    data = {
        "name": f"oracle-{tmp_path.name}",
        "seeds": [0],
        "cores": 1,
        "device": "cpu",
        "variants": ["base_oft", "base_oft_oracle", "base_vla"],
        "train": {"steps": 100},
        "sweep": {"variants": ["base_oft"]},
    }
    p = profile_from_dict(data)
    try:
        with pytest.raises(ConfigError, match="sweeps base_oft"):
            sweep.selected(p, "base_oft_oracle")
        atomic_write_json(
            sweep.sweep_dir(p, "base_oft") / "best.json",
            {"lr": 3e-4, "width": 128, "chunk": 8, "steps": 50},
        )
        oft, oracle = sweep.selected(p, "base_oft"), sweep.selected(p, "base_oft_oracle")
        assert oracle == oft and oracle["overrides"] == {"dim": 128, "chunk": 8, "dropout": 0.0}
        assert sweep.selected(p, "base_vla") is None
    finally:
        import shutil

        shutil.rmtree(p.results_dir, ignore_errors=True)


def test_bad_sweep_sections_are_refused() -> None:
    with pytest.raises(ConfigError, match="trains its own network"):
        SweepConfig(variants=("entropy_only",))
    with pytest.raises(ConfigError, match="not in the profile's variants"):
        profile_from_dict(
            {
                "name": "t",
                "seeds": [0],
                "cores": 1,
                "device": "cpu",
                "variants": ["progal"],
                "sweep": {"variants": ["base_vla"]},
            }
        )
    with pytest.raises(ConfigError, match="sweep"):
        _profile(learning_rate=[0.1])
    with pytest.raises(ConfigError, match="never beyond"):
        _profile(curve=[50, 200])
    with pytest.raises(ConfigError, match="increasing"):
        _profile(curve=[50, 25])


def test_validation_scenes_are_disjoint_from_evaluation_scenes() -> None:
    # evaluate() uses seed_base + 10_000 * seed + i; seeds < 100 and i < 10_000 never overlap
    assert abs(VALIDATION_SEED_BASE - EVAL_SEED_BASE) >= 100 * 10_000


@pytest.mark.parametrize("name", ["smoke", "default", "paper"])
def test_shipped_profiles_sweep_both_baselines(name: str) -> None:
    p = load_profile(name)
    assert {"base_vla", "base_oft"} <= set(p.sweep.variants)
    assert len(sweep.grid(p, "base_vla")) >= (1 if name == "smoke" else 4)  # smoke: CI time
    if name != "smoke":  # learning curves with at least 40 validation episodes a snapshot
        assert len(sweep.curve(p)) >= 3 and 4 * p.sweep.episodes_per_suite >= 40


def test_shared_network_variants_train_nothing() -> None:
    import argparse

    from progal.training.commands import train_cmd

    args = argparse.Namespace(variant="entropy_only", seed=0, profile="smoke", steps=None)
    with pytest.raises(ConfigError, match="trains nothing of its own"):
        train_cmd(args)


def test_nominal_table_pools_seeds_and_lists_missing_variants(tmp_path, capsys) -> None:
    """``progal nominal --variant all`` reads rollout files only: pooled counts per suite with
    the Wilson interval as typed fields in ``--json`` (formatted in the text table), and no
    seeds and no rates for a variant without rollouts."""
    import json
    import shutil

    from progal.cli import main
    from progal.utils.io import atomic_write_json

    name = f"test-nominal-{tmp_path.name}"
    cfg = _profile_file(tmp_path, name, [0, 1], ["progal", "base_oft"])
    profile = load_profile(cfg)
    try:
        for seed, k in ((0, 3), (1, 4)):
            for suite in ("spatial", "object", "goal", "long"):
                atomic_write_json(
                    profile.results_dir / "rollouts" / "progal" / f"seed{seed}" / f"{suite}.json",
                    {"successes": k, "n": 5},
                )
        assert main(["nominal", "--variant", "all", "--profile", str(cfg), "--json"]) == 0
        rows = json.loads(capsys.readouterr().out)
        spatial = rows[0]["spatial"]
        assert {k: spatial[k] for k in ("successes", "n", "rate")} == {
            "successes": 7,
            "n": 10,
            "rate": 0.7,
        }
        assert spatial["lo"] < 0.7 < spatial["hi"] and rows[0]["seeds"] == [0, 1]
        assert (rows[0]["all"]["successes"], rows[0]["all"]["n"]) == (28, 40)
        # across seeds: per suite, seed 0 scores 3/5 and seed 1 4/5. The IQM of the eight
        # (seed, suite) rates 0.6, 0.6, 0.6, 0.6, 0.8, 0.8, 0.8, 0.8 is the mean of the middle
        # four, 0.7; the bootstrap resamples seeds within suites, so it stays within
        # [0.6, 0.8] and straddles 0.7
        assert rows[0]["IQM"] == pytest.approx(0.7) and rows[0]["split"] == ["validation"]
        assert rows[0]["data"] == "unrecorded"  # these suite files name no demo build
        ci = rows[0]["seeds 95%"]
        assert 0.6 <= ci["lo"] < 0.7 < ci["hi"] <= 0.8
        assert rows[1] == {
            "variant": "base_oft",
            "seeds": [],
            "split": None,
            "data": None,
            "seeds 95%": None,
            "IQM": None,
            "spatial": None,
            "object": None,
            "goal": None,
            "long": None,
            "all": None,
        }
        assert main(["nominal", "--variant", "all", "--profile", str(cfg)]) == 0
        text = capsys.readouterr().out  # the same rows, formatted for people
        assert "7/10 70.0 [" in text and "28/40" in text and "base_oft" in text
    finally:
        shutil.rmtree(profile.results_dir, ignore_errors=True)


def test_training_summary_reads_train_records_and_sweep_time(tmp_path) -> None:
    """``progal train-summary`` rows: demos, frames, steps and batch and per-seed seconds from
    ``train.json`` and its timing file; the sweep's summed seconds from its points' records,
    in either layout (seconds beside them or, written before they moved out, inside); a
    variant sharing another's network says whose, and an untrained one says so."""
    import shutil

    from progal.training.commands import training_summary
    from progal.training.runs import run_dir
    from progal.utils.io import atomic_write_json, read_json, write_record

    name = f"test-summary-{tmp_path.name}"
    cfg = _profile_file(
        tmp_path,
        name,
        [0, 1],
        ["progal", "entropy_only", "base_oft"],
        sweep={"variants": ["base_oft"]},
    )
    profile = load_profile(cfg)
    try:
        for seed, secs in ((0, 10.0), (1, 12.4)):
            write_record(
                run_dir(profile, "progal", seed) / "train.json",
                {"samples": 900, "demos": 30, "steps": 50, "batch_size": 8, "train_seconds": secs,
                 "data_key": "k1"},
            )  # fmt: skip
        assert "train_seconds" not in read_json(run_dir(profile, "progal", 0) / "train.json")
        points = sweep.sweep_dir(profile, "base_oft")
        write_record(points / "lr0.001_w64_c8" / "train.json", {"train_seconds": 3.2})
        atomic_write_json(points / "lr0.0003_w64_c8" / "train.json", {"train_seconds": 4.1})
        rows = {r["variant"]: r for r in training_summary(profile)}
        assert rows["progal"] == {
            "variant": "progal",
            "seeds": [0, 1],
            "demos": 30,
            "frames": 900,
            "steps": 50,
            "batch": 8,
            "data": "k1",
            "train s per seed": {0: 10, 1: 12},
            "sweep points": None,
            "sweep train s": None,
        }
        # a seed trained on another demo build (or before train.json recorded it) shows
        write_record(
            run_dir(profile, "progal", 1) / "train.json",
            {"samples": 900, "demos": 30, "steps": 50, "batch_size": 8, "train_seconds": 1.0},
        )
        mixed = {r["variant"]: r for r in training_summary(profile)}["progal"]["data"]
        assert mixed == "k1, unrecorded (MIXED)"
        assert rows["entropy_only"]["seeds"] == "progal's network"
        assert rows["base_oft"]["seeds"] == []
        assert (rows["base_oft"]["sweep points"], rows["base_oft"]["sweep train s"]) == (2, 7)
    finally:
        shutil.rmtree(profile.results_dir, ignore_errors=True)


def test_held_out_action_fit_without_validation_demos_names_the_command(tmp_path) -> None:
    p = dataclasses.replace(_profile(), name=f"novalidation-{tmp_path.name}")
    with pytest.raises(ConfigError, match="progal sweep-validation"):
        sweep.load_validation_arrays(p)


def test_showing_the_sweep_table_writes_nothing(tmp_path, capsys) -> None:
    """``sweep-select --show`` prints best.json and leaves it (and its mtime) alone: a rewrite
    would make the workflow retrain every seed of the baseline."""
    import argparse
    import json
    import os

    from progal.utils.io import atomic_write_json, move_timings_out, read_json

    cfg = _profile_file(tmp_path, f"show-{tmp_path.name}", [0], ["base_oft"])
    p = load_profile(cfg)
    args = argparse.Namespace(variant="base_oft", profile=str(cfg), show=True, json=True)
    with pytest.raises(ConfigError, match="run 'progal sweep-select"):
        sweep.sweep_select_cmd(args)
    row = {
        "point": "lr0.001_w64_c8",
        "lr": 1e-3,
        "width": 64,
        "chunk": 8,
        "steps": 50,
        "selected": "yes",
        "validation success": "1/4",
        "validation loss": 0.5,
        "train s": 2.0,
    }
    path = sweep.sweep_dir(p, "base_oft") / "best.json"
    try:
        atomic_write_json(path, {"budget_steps": 50, "table": [row]})  # seconds in the table
        os.utime(path, (1_000_000, 1_000_000))
        assert sweep.sweep_select_cmd(args) == 0
        count = {"successes": 1, "n": 4, "rate": 0.25}  # recorded as "1/4", printed typed
        assert json.loads(capsys.readouterr().out) == [{**row, "validation success": count}]
        assert path.stat().st_mtime == 1_000_000
        assert move_timings_out(path)  # the current layout: the seconds in best.timing.json
        assert "train s" not in read_json(path)["table"][0]
        assert path.stat().st_mtime == 1_000_000
        assert sweep.sweep_select_cmd(args) == 0
        assert json.loads(capsys.readouterr().out) == [{**row, "validation success": count}]
    finally:
        import shutil

        shutil.rmtree(p.results_dir, ignore_errors=True)


def test_plateau_curve_steps_extend_the_sweep_curve_by_doublings() -> None:
    from progal.training.plateau import plateau_steps

    p = _profile(curve=[25, 50, 100])
    assert plateau_steps(p, 100) == (25, 50, 100)
    assert plateau_steps(p, 800) == (25, 50, 100, 200, 400, 800)
    assert plateau_steps(p, 300) == (25, 50, 100, 200, 300)
    assert plateau_steps(p, 40) == (25, 40)


def test_plateau_snapshots_named_by_the_user_end_with_the_cap() -> None:
    from progal.config import ConfigError
    from progal.training.plateau import snapshot_steps

    p = _profile(curve=[25, 50, 100])
    assert snapshot_steps(p, 800, None) == (25, 50, 100, 200, 400, 800)
    assert snapshot_steps(p, 800, "100,800") == (100, 800)
    for bad in ("100,600", "800,100", "x,800", "", "0,800", "800,800"):
        with pytest.raises(ConfigError, match="--snapshots"):
            snapshot_steps(p, 800, bad)


def test_demo_subsets_are_nested_whole_episodes() -> None:
    import json

    import torch

    from progal.training.data import episode_subset

    episode = torch.arange(20).repeat_interleave(3)
    arrays = {
        "episode": episode,
        "x": torch.arange(60.0),
        "instructions": ["a"],
        "source": json.dumps({"demos": []}),
    }
    quarter, half = episode_subset(arrays, 0.25), episode_subset(arrays, 0.5)
    assert episode_subset(arrays, 1.0) is arrays
    kept_q, kept_h = set(quarter["episode"].tolist()), set(half["episode"].tolist())
    assert len(kept_q) == 5 and len(kept_h) == 10 and kept_q < kept_h
    assert len(quarter["x"]) == 15 and quarter["instructions"] == ["a"]  # whole episodes
    assert json.loads(quarter["source"])["demos_fraction"] == 0.25
    assert torch.equal(episode_subset(arrays, 0.25)["x"], quarter["x"])  # seeded
    with pytest.raises(ConfigError, match="fraction"):
        episode_subset(arrays, 0)


@pytest.fixture
def swept_point(monkeypatch, tmp_path, token_arrays):
    """A tiny profile whose Base OFT sweep point has really trained (on 12 made-up rows of
    backbone tokens) and been "rolled out" by a stand-in that builds no scene but records,
    as the real rollouts do, the checkpoint it ran; its snapshots' validation losses are
    recorded, on made-up validation arrays. Returns (profile file, profile, point)."""
    import torch

    import progal.config as config_mod
    import progal.evaluation.nominal as nominal_mod
    import progal.training.data as data_mod
    from progal.models.checkpoint import load_checkpoint
    from progal.utils.io import atomic_write_json

    arrays = token_arrays(episodes=4)

    def fake_rollouts(profile, variant, seed, ckpt, suites, episodes, out=None, **kw):
        sha = load_checkpoint(ckpt, variant=variant)[1]["sha256"]
        for s in suites:  # what the sweep reads back
            atomic_write_json(out / f"{s}.json", {"successes": 0, "n": 1, "checkpoint_sha256": sha})
        return []

    monkeypatch.setattr(data_mod, "training_arrays", lambda *a, **k: arrays)
    monkeypatch.setattr(nominal_mod, "rollout_suites", fake_rollouts)
    monkeypatch.setattr(config_mod, "results_root", lambda: tmp_path / "results")
    path = _profile_file(
        tmp_path,
        "reuse",
        [0, 1],
        ["progal", "base_oft"],
        train={"steps": 4, "batch_size": 4, "warmup_steps": 1},
        sweep={
            "variants": ["base_oft"],
            "lr": [0.001],
            "width": [32],
            "chunk": [8],
            "curve": [2, 4],
        },
    )
    p = load_profile(path)
    validation = {**token_arrays(episodes=2), "source": "validation demos (test)"}
    vpath = sweep.validation_arrays_path(p, sweep.validation_detector("base_oft"))
    vpath.parent.mkdir(parents=True, exist_ok=True)
    torch.save(validation, vpath)  # the arrays of the detector base_oft perceives through
    monkeypatch.setattr(data_mod, "demo_count", lambda profile: 4)
    point = sweep.grid(p, "base_oft")[0]
    out = sweep.sweep_dir(p, "base_oft") / point
    sweep.learning_curve(
        p, "base_oft", point, sweep.parse_point(p, "base_oft", point), out, score=True
    )
    return path, p, point


@pytest.mark.slow
def test_the_sweep_seeds_final_run_starts_from_the_sweep_point_it_repeats(swept_point) -> None:
    """``progal train`` of the sweep seed at the selected point and the cap is the sweep
    point's run: it copies the point's training state instead of training again, and its
    policy is byte for byte the point's. Another seed trains from scratch, and so does the
    sweep seed when the point was trained with other settings (the resume check refuses the
    copy)."""
    import argparse
    import shutil

    from progal.training.commands import train_cmd
    from progal.utils.io import atomic_write_json, read_json
    from progal.workflow.budget import reused_trainings

    path, p, point = swept_point
    best = {"point": point, "lr": 0.001, "width": 32, "chunk": 8, "steps": 4}
    atomic_write_json(sweep.sweep_dir(p, "base_oft") / "best.json", best)

    def train(seed: int) -> dict:
        train_cmd(argparse.Namespace(variant="base_oft", seed=seed, profile=str(path), steps=None))
        return read_json(p.results_dir / "checkpoints" / "base_oft" / f"seed{seed}" / "train.json")

    assert reused_trainings(p) == {"train_policy_base_oft_seed0"}  # `progal budget` prices it at 0
    first, second = train(0), train(1)
    ckpt = p.results_dir / "checkpoints" / "base_oft"
    src = sweep.sweep_dir(p, "base_oft") / point
    assert first["resumed_from"] == 4 and first["started_from"].endswith(f"base_oft/{point}")
    assert (ckpt / "seed0" / "policy.pt").read_bytes() == (src / "policy.pt").read_bytes()
    assert second["resumed_from"] == 0 and "started_from" not in second
    assert (ckpt / "seed1" / "policy.pt").read_bytes() != (src / "policy.pt").read_bytes()

    # the point's run at another learning rate than the selection's: refused, retrained
    shutil.rmtree(ckpt / "seed0")
    atomic_write_json(sweep.sweep_dir(p, "base_oft") / "best.json", {**best, "lr": 0.0005})
    again = train(0)
    assert again["resumed_from"] == 0 and "started_from" not in again
    assert again["lr"] == 0.0005


@pytest.mark.slow
def test_a_points_lost_checkpoints_are_restored_only_if_they_are_the_networks_it_ran(
    swept_point,
) -> None:
    """A clone has a point's records but not its .pt files, which sweep-select scores:
    ``sweep-point --restore`` retrains them and keeps them only when each has the content
    hash its recorded rollouts name; the records are left untouched, and a mismatch keeps
    nothing."""
    import argparse

    from progal.errors import CheckpointError
    from progal.utils.io import atomic_write_json, read_json

    path, p, point = swept_point
    out = sweep.sweep_dir(p, "base_oft") / point
    names = ("point.json", "train.json", "losses.jsonl", sweep.LOSSES_FILE)
    records = {f: (out / f).read_bytes() for f in names}
    (out / sweep.LOSSES_FILE).unlink()  # a point recorded before its losses were
    original = (out / "policy_s2.pt").read_bytes()
    for f in ("policy_s2.pt", "policy.pt", "train_state.pt"):
        (out / f).unlink()
    with pytest.raises(ConfigError, match="--restore"):
        sweep.sweep_select_cmd(
            argparse.Namespace(variant="base_oft", show=False, profile=str(path))
        )
    args = argparse.Namespace(
        variant="base_oft", point=point, restore=True, profile=str(path), json=True
    )
    assert sweep.sweep_point_cmd(args) == 0
    assert (out / "policy_s2.pt").read_bytes() == original
    assert (out / "policy.pt").exists() and (out / "train_state.pt").exists()
    assert not (out / ".restore").exists()
    assert {f: (out / f).read_bytes() for f in records} == records  # the same losses again

    rec = read_json(out / "s2" / "goal.json")  # a record that names another network
    atomic_write_json(out / "s2" / "goal.json", {**rec, "checkpoint_sha256": "0" * 64})
    for f in ("policy_s2.pt", "policy.pt"):
        (out / f).unlink()
    with pytest.raises(CheckpointError, match="different checkpoints"):
        sweep.sweep_point_cmd(args)
    for s in ("goal", "long", "object", "spatial"):
        atomic_write_json(out / "s2" / f"{s}.json", {**rec, "checkpoint_sha256": "0" * 64})
    with pytest.raises(CheckpointError, match="not the network its rollouts ran"):
        sweep.sweep_point_cmd(args)
    assert not (out / "policy_s2.pt").exists() and not (out / "policy.pt").exists()


def test_the_budget_reads_the_summed_seconds_of_resumed_trainings(tmp_path) -> None:
    """A training resumed from its own earlier legs is priced by the seconds its record sums;
    one started from a sweep point's run, or never resumed, is not corrected."""
    import shutil

    from progal.training.runs import run_dir
    from progal.utils.io import write_record
    from progal.workflow.budget import PlannedJob, resumed_training_seconds

    profile = load_profile(
        _profile_file(tmp_path, f"resumed-{tmp_path.name}", [0, 1], ["base_oft"])
    )
    point = sweep.sweep_dir(profile, "base_oft") / "lr0.001_w64_c8"
    try:
        write_record(point / "train.json", {"resumed_from": 3000, "train_seconds": 4382.2})
        write_record(
            run_dir(profile, "base_oft", 0) / "train.json",
            {"resumed_from": 6000, "started_from": "x", "train_seconds": 4382.2},
        )
        write_record(
            run_dir(profile, "base_oft", 1) / "train.json",
            {"resumed_from": 0, "train_seconds": 9.0},
        )
        jobs = [
            PlannedJob(
                "sweep_point",
                {"variant": "base_oft", "point": "lr0.001_w64_c8"},
                "b/sweep_base_oft_lr0.001_w64_c8.tsv",
            ),
            PlannedJob(
                "train_policy",
                {"variant": "base_oft", "seed": "0"},
                "b/train_policy_base_oft_seed0.tsv",
            ),
            PlannedJob(
                "train_policy",
                {"variant": "base_oft", "seed": "1"},
                "b/train_policy_base_oft_seed1.tsv",
            ),
        ]
        assert resumed_training_seconds(profile, jobs) == {"sweep_base_oft_lr0.001_w64_c8": 4382.2}
    finally:
        shutil.rmtree(profile.results_dir, ignore_errors=True)


@pytest.mark.slow
def test_the_selection_reads_the_recorded_validation_losses_of_the_networks_that_ran(
    swept_point,
) -> None:
    """A finished point records each snapshot's validation loss beside the content hash of
    the network scored, so ``sweep-select`` needs no ``.pt`` file (a clone has none); a
    record that scored another network than the rollouts ran counts as none."""
    import argparse

    from progal.utils.io import atomic_write_json, read_json

    path, p, point = swept_point
    out = sweep.sweep_dir(p, "base_oft") / point
    rec = read_json(out / sweep.LOSSES_FILE)
    ran = sweep.recorded_networks(out, (2, 4))
    assert [(r["steps"], r["checkpoint_sha256"]) for r in rec["curve"]] == sorted(ran.items())
    for f in ("policy_s2.pt", "policy.pt", "train_state.pt"):
        (out / f).unlink()
    args = argparse.Namespace(variant="base_oft", show=False, profile=str(path), json=True)
    assert sweep.sweep_select_cmd(args) == 0
    best = read_json(sweep.sweep_dir(p, "base_oft") / "best.json")
    losses = [round(r["validation_loss"], 4) for r in rec["curve"]]
    assert [r["validation loss"] for r in best["table"]] == losses
    assert best["steps"] == [2, 4][losses.index(min(losses))]  # both 0/4: the lower loss

    atomic_write_json(
        out / sweep.LOSSES_FILE,
        {**rec, "curve": [{**r, "checkpoint_sha256": "0" * 64} for r in rec["curve"]]},
    )
    assert sweep.recorded_losses(out, (2, 4), None) is None
    with pytest.raises(ConfigError, match="--restore"):
        sweep.sweep_select_cmd(args)
    atomic_write_json(out / sweep.LOSSES_FILE, rec)
    assert sweep.recorded_losses(out, (2, 4), "other validation arrays") is None


def test_only_rows_at_the_highest_success_need_a_validation_loss() -> None:
    """The loss breaks ties at the top, so a point that cannot win needs no score (a clone
    need not retrain it); a row at the top without one is refused."""
    rows = [_point("a", 0.5, 100), {**_point("b", 0.25, 100), "validation_loss": None}]
    assert sweep.select(rows, 100)["point"] == "a"
    with pytest.raises(ConfigError, match="no validation loss"):
        sweep.select([{**rows[0], "validation_loss": None}, rows[1]], 100)
