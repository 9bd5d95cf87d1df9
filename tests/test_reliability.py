"""Nothing a reviewer does by mistake loses a result or mislabels one.

Bad arguments and bad input files end in one line on stderr and exit status 2 (no traceback,
no file written); checkpoints carry the variant they were trained as and a content hash;
profile names cannot leave results/ or borrow a committed profile's tree; reproduce.sh
honours its options wherever they stand; equal content gives equal bytes.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch
import yaml

from progal.cli import main
from progal.config import REPO_ROOT, ConfigError, TrainConfig, load_profile, profile_from_dict
from progal.models.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from progal.models.configuration import trained_as, variant_config
from progal.models.modeling import make_policy
from progal.workflow import reap as reap_module


def _one_line_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and "\n" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["rollout", "--variant", "progal", "--suite", "spatail"], "spatail"),
        (["rollout", "--variant", "progal", "--episodes", "0"], "--episodes"),
        (["rollout", "--variant", "progal", "--episodes", "-2"], "--episodes"),
        (["train", "--variant", "progal", "--seed", "0", "--steps", "0"], "--steps"),
        (["train", "--variant", "progal", "--seed", "0", "--steps", "-5"], "--steps"),
        (["train", "--variant", "progal", "--seed", "0", "--steps", "many"], "--steps"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(argv, needle, capsys, tmp_path) -> None:
    out = tmp_path / "out"
    assert main([*argv, *(["--out", str(out)] if argv[0] == "rollout" else [])]) == 2
    _one_line_error(capsys, needle)
    assert not out.exists()


def test_zero_train_steps_are_refused_in_the_config_too() -> None:
    with pytest.raises(ConfigError, match="at least 1 step"):
        TrainConfig(steps=0)
    for lr in (float("inf"), float("nan"), 0.0):  # inf trained a network 99.8% NaN, exit 0
        with pytest.raises(ConfigError, match=r"train\.lr"):
            TrainConfig(lr=lr)


def _policy_checkpoint(path: Path, variant: str = "progal") -> Path:
    torch.manual_seed(0)
    return save_checkpoint(path, make_policy(variant_config(variant)), seed=0)


def _flip_a_weight_byte(path: Path) -> Path:
    """Flip one byte in the middle of the largest tensor record of a torch zip."""
    raw = bytearray(path.read_bytes())
    info = max(zipfile.ZipFile(path).infolist(), key=lambda i: i.file_size)
    name_len, extra_len = struct.unpack(
        "<HH", raw[info.header_offset + 26 : info.header_offset + 30]
    )
    raw[info.header_offset + 30 + name_len + extra_len + info.file_size // 2] ^= 0xFF
    bad = path.with_name("flipped.pt")
    bad.write_bytes(bytes(raw))
    return bad


def test_a_checkpoint_with_flipped_bytes_is_refused(tmp_path, capsys) -> None:
    bad = _flip_a_weight_byte(_policy_checkpoint(tmp_path / "policy.pt"))
    with pytest.raises(CheckpointError, match="content hash"):
        load_checkpoint(bad)
    out = tmp_path / "out"
    argv = ["rollout", "--variant", "progal", "--checkpoint", str(bad), "--out", str(out)]
    assert main(argv) == 2
    _one_line_error(capsys, str(bad), "content hash")
    assert not out.exists()


def test_a_checkpoint_of_another_variant_is_refused(tmp_path, capsys) -> None:
    ckpt = _policy_checkpoint(tmp_path / "policy.pt", "progal")
    out = tmp_path / "out"
    argv = ["rollout", "--variant", "base_oft", "--checkpoint", str(ckpt), "--out", str(out)]
    assert main(argv) == 2
    _one_line_error(capsys, "'progal'", "'base_oft'")
    assert not out.exists()
    load_checkpoint(ckpt, variant=trained_as("entropy_only"))  # shares progal's network: fine


def test_a_checkpoint_without_a_hash_still_loads_with_a_warning(tmp_path, capsys) -> None:
    """Files written before hashes existed: loadable, with a warning; the variant check then
    reads the stored config's name."""
    policy = make_policy(variant_config("progal"))
    old = tmp_path / "old.pt"
    torch.save(
        {
            "format": 1,
            "config": policy.config.to_dict(),
            "state_dict": policy.state_dict(),
            "git": {},
        },
        old,
    )
    loaded, _ = load_checkpoint(old, variant="progal")
    assert "predates content hashes" in capsys.readouterr().err
    for key, value in policy.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value)
    with pytest.raises(CheckpointError, match="not 'base_oft'"):
        load_checkpoint(old, variant="base_oft")


def test_saving_the_same_state_twice_gives_the_same_bytes(tmp_path) -> None:
    a = _policy_checkpoint(tmp_path / "a" / "policy.pt").read_bytes()
    b = _policy_checkpoint(tmp_path / "b" / "policy.pt").read_bytes()
    c = _policy_checkpoint(tmp_path / "other-name.pt").read_bytes()
    assert a == b == c
    assert not list(tmp_path.rglob("*.part"))  # no temporary left behind


def test_a_torch_file_written_through_atomic_save_does_not_embed_its_temp_name(tmp_path) -> None:
    """The backbone, the training arrays and the resume state are torch.save'd to the temporary
    path that atomic_save hands out: its name must not reach the bytes."""
    from progal.utils.io import atomic_save

    state = {"w": torch.arange(10.0), "meta": "x"}
    for run in ("a", "b"):
        atomic_save(tmp_path / run / "state.pt", lambda p: torch.save(state, p))
    assert (tmp_path / "a" / "state.pt").read_bytes() == (tmp_path / "b" / "state.pt").read_bytes()


def test_rollout_files_are_byte_identical_and_keep_timings_apart(tmp_path, monkeypatch) -> None:
    import progal.evaluation.agents as agents
    import progal.evaluation.rollout as rollout
    from progal.evaluation.nominal import rollout_suites
    from progal.utils.tables import json_value

    ckpt = _policy_checkpoint(tmp_path / "policy.pt")
    clock = iter(range(1, 100))

    def evaluate(agent, suite, episodes, **kwargs):
        return [
            rollout.EpisodeResult(
                suite,
                i,
                None,
                i % 2 == 0,
                "success",
                10,
                False,
                None,
                "pick up the mug",
                "plain",
                3,
                float(next(clock)),
            )
            for i in range(episodes)
        ]

    monkeypatch.setattr(rollout, "evaluate", evaluate)
    monkeypatch.setattr(agents, "make_agent", lambda *a, **k: object())
    profile = load_profile("smoke")
    files = []
    for run in ("a", "b"):
        rows = rollout_suites(profile, "progal", 0, ckpt, ("object",), 2, out=tmp_path / run)
        files.append((tmp_path / run / "object.json").read_bytes())
    assert files[0] == files[1]
    pooled = json_value(rows)[-1]  # the table's "all" row, as --json prints it: typed
    assert pooled["suite"] == "all"
    assert (pooled["success"]["successes"], pooled["success"]["n"]) == (1, 2)
    assert "wall_s" not in files[0].decode()
    timing = json.loads((tmp_path / "b" / "object.timing.json").read_text())
    assert timing["wall_s"] == [3.0, 4.0] and timing["latency_ms"] == [{}, {}]


def _demo_suite(root: Path, record_bytes: bool = True) -> Path:
    import h5py

    suite = root / "object"
    suite.mkdir(parents=True)
    with h5py.File(suite / "shard_0000.h5", "w") as f:
        f.create_group("traj_0").create_dataset("actions", data=torch.zeros(400, 7).numpy())
    (suite / "shard_0000.json").write_text(json.dumps({"episodes": [{"episode_id": 0}]}))
    shard = {"h5": "shard_0000.h5", "json": "shard_0000.json"}
    if record_bytes:
        shard["bytes"] = (suite / "shard_0000.h5").stat().st_size
    (suite / "index.json").write_text(json.dumps({"shards": [shard]}))
    return suite


@pytest.mark.parametrize("record_bytes", [True, False])
def test_a_truncated_demo_file_is_named(tmp_path, record_bytes: bool) -> None:
    from progal.envs.demos import iter_demos
    from progal.errors import UserError

    suite = _demo_suite(tmp_path, record_bytes)
    assert len(list(iter_demos(suite))) == 1
    h5 = suite / "shard_0000.h5"
    h5.write_bytes(h5.read_bytes()[:1000])
    with pytest.raises(UserError, match=r"shard_0000\.h5") as err:
        list(iter_demos(suite))
    assert "rerun the demos" in str(err.value)


def test_a_closed_stdout_pipe_exits_quietly() -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT / "src")}
    proc = subprocess.Popen(
        [sys.executable, "-m", "progal", "targets", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    proc.stdout.close()  # the reader went away before the first write (| head)
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141
    assert "Traceback" not in err and "BrokenPipe" not in err, err


@pytest.mark.parametrize("name", ["../../x", "a/b", "..", ".hidden", ""])
def test_profile_names_are_plain_names(name: str) -> None:
    with pytest.raises(ConfigError, match="name"):
        profile_from_dict({"name": name, "seeds": [0], "cores": 1, "device": "cpu"})


def test_a_copied_profile_may_not_keep_a_committed_name(tmp_path) -> None:
    data = yaml.safe_load((REPO_ROOT / "configs" / "smoke.yaml").read_text())
    copy = tmp_path / "smoke.yaml"
    copy.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"committed profile configs/smoke\.yaml"):
        load_profile(copy)
    copy.write_text(yaml.safe_dump({**data, "name": "my-smoke"}))
    assert load_profile(copy).name == "my-smoke"
    assert load_profile(REPO_ROOT / "configs" / "smoke.yaml").name == "smoke"
    assert load_profile("smoke").name == "smoke"


def _parse(*args: str) -> subprocess.CompletedProcess:
    # without the parse-only hook the script would start a real run: fail instead
    assert "PROGAL_REPRODUCE_PARSE_ONLY" in (REPO_ROOT / "reproduce.sh").read_text()
    env = {**os.environ, "PROGAL_REPRODUCE_PARSE_ONLY": "1"}
    return subprocess.run(
        [str(REPO_ROOT / "reproduce.sh"), *args],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )


@pytest.mark.parametrize(
    ("args", "parsed"),
    [
        (("run", "--profile", "smoke"), "verb=run profile=smoke cluster= args="),
        (("--profile", "smoke"), "verb=run profile=smoke cluster= args="),
        (("table", "T1", "--profile", "paper"), "verb=table profile=paper cluster= args=T1"),
        (("--profile=smoke", "figure", "F2"), "verb=figure profile=smoke cluster= args=F2"),
        (("targets", "--json"), "verb=targets profile=default cluster= args=--json"),
        (("unlock", "--profile", "smoke"), "verb=unlock profile=smoke cluster= args="),
        (("--update-committed",), "verb=run profile=default cluster= args= update-committed"),
        (
            ("test", "-k", "x", "--profile", "y"),
            "verb=test profile=default cluster= args=-k x --profile y",
        ),
    ],
)
def test_reproduce_honours_options_wherever_they_stand(args, parsed: str) -> None:
    proc = _parse(*args)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == parsed


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("run", "--profle", "smoke"), "unknown option '--profle'"),
        (("run", "smoke"), "unknown argument 'smoke'"),
        (("table",), "needs an id"),
        (("table", "T1", "T2"), "one id"),
        (("--cluster", "nope"), "unknown --cluster 'nope'"),
        (("run", "--profile"), "--profile needs"),
        (("table", "T1", "--update-committed"), "an option of run only"),
    ],
)
def test_reproduce_refuses_what_it_does_not_take(args, needle: str) -> None:
    proc = _parse(*args)
    assert proc.returncode == 2 and proc.stdout == ""
    assert needle in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


def test_a_table_refuses_rollouts_of_two_checkpoints_or_two_splits(tmp_path) -> None:
    """An interrupted rollout rerun after retraining leaves suites of two checkpoints in one
    seed folder; pooling them would label a mix as one model. Two scene splits likewise, and
    seeds trained on two demo builds."""
    from progal.config import ConfigError
    from progal.evaluation.nominal import pool_rollouts
    from progal.utils.io import atomic_write_json

    def write(seed, suite, sha, split="validation", key=None):
        atomic_write_json(
            tmp_path / f"seed{seed}" / f"{suite}.json",
            {
                "successes": 1,
                "n": 2,
                "episodes": [{"success": True}, {"success": False}],
                "checkpoint": f"runs/seed{seed}/policy.pt",
                "checkpoint_sha256": sha,
                "split": split,
                **({"data_key": key} if key else {}),
            },
        )

    for suite in ("spatial", "object", "goal", "long"):
        write(0, suite, "a" * 64)
        write(1, suite, "b" * 64)  # another seed, another checkpoint: fine
    assert pool_rollouts(tmp_path, [0, 1])["all"]["n"] == 16
    write(0, "goal", "c" * 64)
    with pytest.raises(ConfigError, match=r"seed0 mixes the rollouts of different checkpoints"):
        pool_rollouts(tmp_path, [0, 1])
    write(0, "goal", "a" * 64)
    write(1, "long", "b" * 64, split="evaluation")
    with pytest.raises(ConfigError, match="mixes scene splits"):
        pool_rollouts(tmp_path, [0, 1])
    for suite in ("spatial", "object", "goal", "long"):
        write(0, suite, "a" * 64, key="k0")
        write(1, suite, "b" * 64)  # written before rollouts recorded the key: not compared
    assert pool_rollouts(tmp_path, [0, 1])["all"]["data_keys"] == ["k0"]
    for suite in ("spatial", "object", "goal", "long"):
        write(1, suite, "b" * 64, key="k1")
    with pytest.raises(ConfigError, match=r"different demo builds \(data keys k0, k1\)"):
        pool_rollouts(tmp_path, [0, 1])


def _killed_run(tmp_path, leader_lives: bool) -> tuple[subprocess.Popen, int]:
    """A process group like a workflow run's: a job (``progal-job``, a sleep) whose group
    leader (Snakemake's place) exits at once, as after SIGKILL, or stays."""
    script = "(exec -a progal-job sleep 60) & echo $! ; " + ("sleep 60" if leader_lives else "")
    leader = subprocess.Popen(
        ["bash", "-c", script], stdout=subprocess.PIPE, text=True, start_new_session=True
    )
    job = int(leader.stdout.readline())
    (tmp_path / ".snakemake").mkdir(exist_ok=True)
    (tmp_path / ".snakemake" / "progal-run.pgid").write_text(f"{leader.pid}\n")
    return leader, job


@pytest.mark.skipif(not reap_module.PROC.is_dir(), reason="reads the Linux process table")
def test_the_jobs_of_a_killed_workflow_are_stopped_before_the_next_run(tmp_path) -> None:
    import time

    from progal.workflow.reap import _stat, reap, stale_lock

    leader, job = _killed_run(tmp_path, leader_lives=False)
    leader.wait()
    for _ in range(50):  # the job runs on in the dead leader's group
        if (st := _stat(job)) and "progal-job" in st[1]:
            break
        time.sleep(0.1)
    assert reap(tmp_path, grace_s=2) == [job]
    assert _stat(job) is None and not (tmp_path / ".snakemake" / "progal-run.pgid").exists()
    (tmp_path / ".snakemake" / "locks").mkdir()
    assert not stale_lock(tmp_path)  # no lock yet
    (tmp_path / ".snakemake" / "locks" / "0.input.lock").write_text("x")
    assert stale_lock(tmp_path)  # a lock and no Snakemake here: reproduce.sh unlocks


@pytest.mark.skipif(not reap_module.PROC.is_dir(), reason="reads the Linux process table")
def test_a_live_workflow_run_is_left_alone(tmp_path) -> None:
    from progal.workflow.reap import _stat, reap

    leader, job = _killed_run(tmp_path, leader_lives=True)
    try:
        assert reap(tmp_path, grace_s=1) == [] and _stat(job) is not None
    finally:
        os.killpg(leader.pid, 9)
        leader.wait()


def test_agreement_compares_every_committed_table_cell_by_cell(tmp_path, capsys) -> None:
    from progal.workflow.agreement import agreement, is_timing

    run, ref = tmp_path / "run", tmp_path / "committed"
    for d in (run, ref):
        (d / "cab").mkdir(parents=True)
        (d / "latency").mkdir(parents=True)
    (ref / "cab" / "t.csv").write_text("variant,auroc,n\nprogal,0.8125,40\nbase_vla,0.5,40\n")
    (run / "cab" / "t.csv").write_text(
        "variant,auroc,n\nprogal,0.81250000001,40\nbase_vla,0.6,40\n"
    )
    (ref / "latency" / "l.csv").write_text("variant,ms per step,wall_s\nprogal,20.1,3.0\n")
    (run / "latency" / "l.csv").write_text("variant,ms per step,wall_s\nprogal,35.7,9.0\n")
    (ref / "cab" / "gone.csv").write_text("a\n1\n")
    rows = {r["table"]: r for r in agreement(run, ref)}
    assert rows["cab/t.csv"]["status"] == "differs" and rows["cab/t.csv"]["agree"] == 5
    assert rows["cab/t.csv"]["examples"] == [
        {"row": 1, "column": "auroc", "run": "0.6", "committed": "0.5"}
    ]
    assert rows["latency/l.csv"]["status"] == "agrees"  # only its timing columns differ
    assert rows["latency/l.csv"]["timing_columns"] == ["ms per step", "wall_s"]
    assert rows["cab/gone.csv"]["status"] == "missing in the run"
    assert is_timing("train_seconds") and not is_timing("successes") and not is_timing("steps")
    # the exit status is the verdict: a table that differs (or is missing) is not a success
    assert main(["agreement", "--run", str(run), "--committed", str(ref), "--json"]) == 1
    assert "2 of 3 tables do not agree" in capsys.readouterr().err
    assert json.loads((run / "agreement.json").read_text())["tables_agreeing"] == 1
    (ref / "cab" / "gone.csv").unlink()
    (run / "cab" / "t.csv").write_bytes((ref / "cab" / "t.csv").read_bytes())
    assert main(["agreement", "--run", str(run), "--committed", str(ref)]) == 0


def test_a_run_directory_stays_inside_the_repository(monkeypatch, tmp_path) -> None:
    from progal.config import results_root

    monkeypatch.setenv("PROGAL_RESULTS_ROOT", "runs")
    assert load_profile("smoke").results_dir == REPO_ROOT / "runs" / "smoke"
    for bad in (str(tmp_path), "../x"):  # absolute, or leaving the repository
        monkeypatch.setenv("PROGAL_RESULTS_ROOT", bad)
        with pytest.raises(ConfigError, match="inside the repository"):
            results_root()
    monkeypatch.delenv("PROGAL_RESULTS_ROOT")
    assert load_profile("smoke").results_dir == REPO_ROOT / "results" / "smoke"


#: The committed checkpoints' total stays under what a repository may hold.
COMMITTED_CHECKPOINT_LIMIT_MB = 50


def test_committed_checkpoints_are_the_networks_the_committed_rollouts_ran() -> None:
    """Seed 0's final checkpoints are committed (the backbone beside them), so any seed-0
    evaluation cell reruns without retraining: every committed seed-0 suite file names a
    checkpoint that is in the tree, and that checkpoint's content hash is the one the file
    recorded when it ran. Their total stays under the repository's limit."""
    from progal.envs.episode import SUITE_NAMES

    results = REPO_ROOT / "results" / "default"
    suite_files = [
        p for p in sorted(results.glob("rollouts/*/seed0/*.json")) if p.stem in SUITE_NAMES
    ]
    if not suite_files:
        pytest.skip("no committed seed-0 rollouts")
    hashes: dict[Path, str] = {}
    for path in suite_files:
        doc = json.loads(path.read_text())
        ckpt = REPO_ROOT / doc["checkpoint"]
        assert ckpt.is_file(), f"{path} ran {doc['checkpoint']}, which is not committed"
        if ckpt not in hashes:
            _, meta = load_checkpoint(ckpt, variant=trained_as(doc["variant"]))
            hashes[ckpt] = meta["sha256"]
        assert hashes[ckpt] == doc["checkpoint_sha256"], f"{path}: another network ran"
    assert (results / "checkpoints" / "backbone" / "backbone.pt").is_file()
    committed = [
        *results.glob("checkpoints/*/seed0/policy.pt"),
        *results.glob("checkpoints/backbone/*.pt"),
    ]
    total_mb = sum(p.stat().st_size for p in committed) / 2**20
    assert total_mb < COMMITTED_CHECKPOINT_LIMIT_MB, f"{total_mb:.1f} MB of checkpoints"


def test_an_executed_notebook_keeps_no_clock_readings_and_numbers_its_cells() -> None:
    """The same run gives the same notebook bytes: papermill's and the kernel's timestamps
    go to the notebook's timing file, and the random cell ids become cell-000, ..."""
    import copy

    from progal.workflow.commands import split_timings

    def run(t: str, ids: tuple[str, str]) -> dict:
        stamp = {"start_time": t, "end_time": t, "duration": 0.5}
        return {
            "metadata": {"papermill": {**stamp, "parameters": {"results_dir": "results/x"}}},
            "cells": [
                {
                    "id": ids[0],
                    "metadata": {"papermill": {**stamp, "status": "completed"}, "tags": []},
                    "outputs": [{"text": "42"}],
                },
                {"id": ids[1], "metadata": {"execution": {"iopub.status.idle": t}}},
            ],
        }

    a, b = run("2026-01-01T00:00:00", ("x1", "y1")), run("2026-02-02T00:00:00", ("x2", "y2"))
    before = copy.deepcopy(a)
    ta, tb = split_timings(a), split_timings(b)
    assert a == b  # the notebooks now have the same content
    assert a["cells"][0]["id"] == "cell-000" and a["cells"][0]["outputs"] == [{"text": "42"}]
    assert a["metadata"]["papermill"] == {"parameters": {"results_dir": "results/x"}}
    assert a["cells"][0]["metadata"]["papermill"] == {"status": "completed"}
    assert ta["notebook"]["start_time"] == before["metadata"]["papermill"]["start_time"]
    assert ta["cells"][1]["execution"] == {"iopub.status.idle": "2026-01-01T00:00:00"}
    assert ta != tb


def test_records_keep_their_seconds_in_timing_files_and_old_ones_are_moved_out(tmp_path) -> None:
    """A training record's bytes hold no clock reading: its seconds go to ``<stem>.timing.json``
    and come back when read. A record in the old layout reads the same, and
    ``move_timings_out`` (scripts/split_timings.py) moves its seconds out, keeping the mtime
    so the workflow reruns nothing: a flat record, a sweep's best.json table, a loss log."""
    from progal.utils.io import (
        atomic_write_json,
        move_timings_out,
        read_json,
        read_record,
        read_timed_jsonl,
        timing_path,
        write_record,
    )

    rec = {"steps": 40, "train_seconds": 12.5, "wall_seconds": 13.0}
    write_record(tmp_path / "a" / "train.json", rec)
    write_record(tmp_path / "b" / "train.json", {**rec, "train_seconds": 99.0})
    assert (tmp_path / "a" / "train.json").read_bytes() == (
        tmp_path / "b" / "train.json"
    ).read_bytes()
    assert read_json(tmp_path / "a" / "train.timing.json") == {
        "train_seconds": 12.5,
        "wall_seconds": 13.0,
    }
    assert read_record(tmp_path / "a" / "train.json") == rec

    old = tmp_path / "old" / "train.json"
    atomic_write_json(old, rec)
    assert read_record(old) == rec  # the old layout reads the same
    os.utime(old, ns=(1_000_000_000, 1_000_000_000))
    assert move_timings_out(old) and not move_timings_out(old)  # once, then nothing to move
    assert old.read_bytes() == (tmp_path / "a" / "train.json").read_bytes()
    assert read_record(old) == rec
    assert old.stat().st_mtime_ns == timing_path(old).stat().st_mtime_ns == 1_000_000_000

    best = tmp_path / "best.json"
    table = [
        {"point": "p1", "steps": 4, "train s": 3.0},
        {"point": "p1", "steps": 8, "train s": 3.0},
    ]
    atomic_write_json(best, {"point": "p1", "table": table})
    assert move_timings_out(best)
    assert read_json(best)["table"] == [{"point": "p1", "steps": 4}, {"point": "p1", "steps": 8}]
    assert read_json(timing_path(best)) == {"train_seconds": {"p1": 3.0}}

    log = tmp_path / "losses.jsonl"
    rows = [{"step": s, "lr": 0.1, "seconds": s / 10, "losses": {"a": 1.0}} for s in (5, 10)]
    log.write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert move_timings_out(log)
    assert "seconds" not in log.read_text()
    assert read_timed_jsonl(log) == rows
    assert timing_path(log).name == "losses.timing.jsonl"
