"""The record of a profile's canonical demos: every shard's sha256 in its suite's index, the
committed manifest, and ``progal data-check``, which says whether a checkout's demos are the
ones the committed results trained on (the same seeds and code gave other trajectories before
every shard got an env of its own, so the bytes are what must be compared)."""

from __future__ import annotations

import copy
import hashlib
import json

import pytest
import yaml

from progal.cli import main
from progal.envs.demos import DemoSettings, demo_manifest, manifest_differences, write_index
from progal.envs.episode import SUITE_NAMES


def _fake_shards(out, shards: list[bytes]) -> list[list[int]]:
    """Shard files as write_shard leaves them (an .h5 of given bytes and its json)."""
    out.mkdir(parents=True, exist_ok=True)
    plan = []
    for k, data in enumerate(shards):
        (out / f"shard_{k:04d}.h5").write_bytes(data)
        rec = {"seeds": [k], "episodes": [{"elapsed_steps": 3 + k}], "skipped_seeds": []}
        (out / f"shard_{k:04d}.json").write_text(json.dumps(rec))
        plan.append([k])
    return plan


def test_the_index_records_each_shards_sha256(tmp_path) -> None:
    out = tmp_path / "object"
    plan = _fake_shards(out, [b"first", b"second"])
    index = write_index(out, plan, DemoSettings())
    assert [s["sha256"] for s in index["shards"]] == [
        hashlib.sha256(b"first").hexdigest(),
        hashlib.sha256(b"second").hexdigest(),
    ]
    assert index["steps"] == 3 + 4 and index["bytes"] == 11


def test_manifest_differences_name_the_shards_and_fields_that_differ(tmp_path) -> None:
    a, b = tmp_path / "a" / "long", tmp_path / "b" / "long"
    write_index(a, _fake_shards(a, [b"x", b"y", b"z"]), DemoSettings())
    write_index(b, _fake_shards(b, [b"x", b"Y", b"z"]), DemoSettings())
    ma, mb = demo_manifest({"train": [a]}), demo_manifest({"train": [b]})
    assert manifest_differences(ma, copy.deepcopy(ma)) == []
    # same sizes and steps, other bytes: only the sha256 tells them apart
    assert manifest_differences(ma, mb) == ["train/long: 1 shards differ (sha256): shard_0001.h5"]
    mb["train"]["long"]["steps"] += 1
    mb["validation"] = {"long": ma["train"]["long"]}
    assert manifest_differences(ma, mb) == [
        "train/long: steps 12, recorded 13",
        "train/long: 1 shards differ (sha256): shard_0001.h5",
        "validation/long: only in the recorded demos",
    ]
    # an index from before shards carried a sha256 compares by size
    old = copy.deepcopy(mb)
    for shard in old["train"]["long"]["shards"]:
        del shard["sha256"]
    old["train"]["long"]["steps"] -= 1
    del old["validation"]
    assert manifest_differences(ma, old) == []


def test_data_check_records_and_compares_a_profiles_demos(tmp_path, monkeypatch, capsys) -> None:
    import progal.config

    monkeypatch.setattr(progal.config, "REPO_ROOT", tmp_path)
    monkeypatch.delenv("PROGAL_RESULTS_ROOT", raising=False)
    cfg = tmp_path / "p.yaml"
    cfg.write_text(yaml.safe_dump({"name": "t", "seeds": [0], "cores": 1, "device": "cpu"}))
    demos = tmp_path / "results" / "t" / "demos"
    for suite in SUITE_NAMES:
        write_index(demos / suite, _fake_shards(demos / suite, [suite.encode()]), DemoSettings())
    assert main(["data-check", "--profile", str(cfg)]) == 0  # nothing recorded: nothing to say
    assert "no manifest recorded" in capsys.readouterr().out
    assert main(["data-check", "--profile", str(cfg), "--write"]) == 0
    capsys.readouterr()
    manifest = tmp_path / "results" / "t" / "data" / "demos_manifest.json"
    assert set(json.loads(manifest.read_text())["train"]) == set(SUITE_NAMES)
    assert main(["data-check", "--profile", str(cfg), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["recorded"] for r in rows} == {"same"} and len(rows) == len(SUITE_NAMES)
    # the same seeds recorded to other bytes
    write_index(demos / "goal", _fake_shards(demos / "goal", [b"other"]), DemoSettings())
    assert main(["data-check", "--profile", str(cfg)]) == 1
    assert "train/goal: 1 shards differ (sha256): shard_0000.h5" in capsys.readouterr().out
    before = manifest.read_bytes()
    assert main(["data-check", "--profile", str(cfg), "--write"]) == 2  # not over another record
    assert "pass --replace" in capsys.readouterr().err and manifest.read_bytes() == before
    assert main(["data-check", "--profile", str(cfg), "--write", "--replace"]) == 0
    assert manifest.read_bytes() != before


@pytest.mark.parametrize("recorded", [False, True])
def test_the_training_arrays_say_whether_they_read_the_recorded_demos(
    tmp_path, monkeypatch, capsys, recorded
) -> None:
    import progal.config
    from progal.config import load_profile
    from progal.training.data import demos_match_manifest, manifest_path

    monkeypatch.setattr(progal.config, "REPO_ROOT", tmp_path)
    monkeypatch.delenv("PROGAL_RESULTS_ROOT", raising=False)
    cfg = tmp_path / "p.yaml"
    cfg.write_text(yaml.safe_dump({"name": "t", "seeds": [0], "cores": 1, "device": "cpu"}))
    profile = load_profile(str(cfg))
    d = tmp_path / "results" / "t" / "demos" / "spatial"
    write_index(d, _fake_shards(d, [b"a"]), DemoSettings())
    assert demos_match_manifest(profile, [d]) is None
    manifest = demo_manifest({"train": [d]})
    if not recorded:
        manifest["train"]["spatial"]["shards"][0]["sha256"] = "0" * 64
    manifest_path(profile).parent.mkdir(parents=True)
    manifest_path(profile).write_text(json.dumps(manifest))
    assert demos_match_manifest(profile, [d]) is recorded
    warned = "not the ones" in capsys.readouterr().err
    assert warned is not recorded


def test_the_data_key_is_read_from_any_arrays_source() -> None:
    """Arrays carry their source as JSON, checkpoints as that string or a dict; hand-made
    arrays (tests, the sweep's validation arrays) may name no key, or not be JSON at all."""
    from progal.training.data import data_key_of

    assert data_key_of(json.dumps({"key": "abc", "chunk": 8})) == "abc"
    assert data_key_of({"key": "abc"}) == "abc"
    assert data_key_of(json.dumps({"demos": []})) is None
    assert data_key_of(repr({"demos": ["x"], "seed_offset": 1})) is None
    assert data_key_of(None) is None
