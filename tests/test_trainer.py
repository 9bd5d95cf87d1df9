"""The shared training loop: determinism, resume equals an unbroken run, clear checkpoint errors."""

from __future__ import annotations

import dataclasses
import json
import os
import signal

import pytest
import torch
import yaml
from torch import nn

from progal.config import CONFIG_DIR, ConfigError, TrainConfig, validate_profile_dict
from progal.errors import Terminated
from progal.models.checkpoint import CheckpointError, torch_bytes
from progal.training.trainer import LOSS_LOG, load_train_state, lr_lambda, train
from progal.utils.io import read_json, read_jsonl, read_timed_jsonl, timing_path


class Regressor(nn.Module):
    """A two-layer regressor with the policy interface forward(batch) -> (loss, loss_dict)."""

    def __init__(self) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(4, 16), nn.ReLU(), nn.Linear(16, 2))

    def forward(self, batch):
        loss = ((self.net(batch["x"]) - batch["y"]) ** 2).mean()
        return loss, {"action": loss.detach()}


def _data() -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    x = torch.randn(64, 4, generator=g)
    return {"x": x, "y": torch.stack([x[:, 0] - x[:, 1], x[:, 2] * 0.5], 1)}


CFG = TrainConfig(steps=40, batch_size=8, lr=1e-2, warmup_steps=5, checkpoint_every=15)
META = {"config": {"variant": "toy"}, "name": "toy"}
SMOKE = CONFIG_DIR / "smoke.yaml"


def _fit(tmp_path, cfg=CFG, name="a.pt", stop_at=None):
    torch.manual_seed(123)
    model = Regressor()
    res = train(
        model,
        _data(),
        cfg,
        seed=3,
        ckpt_path=tmp_path / name,
        meta=META,
        progress=False,
        stop_at=stop_at,
    )
    return model, res


def test_training_reduces_the_loss_and_is_deterministic(tmp_path) -> None:
    m1, r1 = _fit(tmp_path, name="a.pt")
    m2, _ = _fit(tmp_path, name="b.pt")
    for p1, p2 in zip(m1.parameters(), m2.parameters(), strict=True):
        assert torch.equal(p1, p2)
    torch.manual_seed(123)
    untrained_loss, _ = Regressor()(_data())
    assert r1.final_losses["action"] < 0.5 * float(untrained_loss.detach())


def test_resume_equals_an_unbroken_run(tmp_path) -> None:
    full, _ = _fit(tmp_path, name="full.pt")
    _fit(tmp_path, name="part.pt", stop_at=22)
    resumed, res = _fit(tmp_path, name="part.pt")
    assert res.resumed_from == 22
    for p1, p2 in zip(full.parameters(), resumed.parameters(), strict=True):
        torch.testing.assert_close(p1, p2)


def test_a_resumed_run_reports_the_seconds_and_losses_of_all_its_runs(tmp_path) -> None:
    """The wall time in train.json is the whole cost of the weights: a run resumed from a part
    (or rerun after it finished) adds to the state's seconds and keeps its last losses."""
    _, part = _fit(tmp_path, name="p.pt", stop_at=22)
    _, rest = _fit(tmp_path, name="p.pt")
    assert rest.seconds > part.seconds > 0
    _, again = _fit(tmp_path, name="p.pt")  # already finished: trains nothing
    assert again.resumed_from == CFG.steps and again.seconds >= rest.seconds
    assert again.final_losses == rest.final_losses and "action" in again.final_losses


def test_missing_and_corrupt_checkpoints_say_what_to_do(tmp_path) -> None:
    with pytest.raises(CheckpointError, match="train it first"):
        load_train_state(tmp_path / "none.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="delete it and retrain"):
        load_train_state(bad)


def test_resume_refuses_another_config(tmp_path) -> None:
    _fit(tmp_path, cfg=dataclasses.replace(CFG, steps=5), name="c.pt")
    with pytest.raises(CheckpointError, match="another config"):
        train(
            Regressor(),
            _data(),
            CFG,
            seed=3,
            ckpt_path=tmp_path / "c.pt",
            meta={"config": {"variant": "other"}},
            progress=False,
        )


def _ctrl_c() -> None:
    raise KeyboardInterrupt


def _sigterm() -> None:  # what a scheduler's time limit or Snakemake's shutdown sends
    os.kill(os.getpid(), signal.SIGTERM)


@pytest.mark.parametrize(
    ("interrupt", "raised"), [(_ctrl_c, KeyboardInterrupt), (_sigterm, Terminated)]
)
def test_an_interrupted_run_saves_its_steps_and_resumes_to_the_same_weights(
    tmp_path, interrupt, raised
) -> None:
    """Ctrl-C or SIGTERM at step 23 (between checkpoints 15 and 30) keeps all 23 steps, and
    the SIGTERM handler is the caller's again afterwards."""
    full, _ = _fit(tmp_path, name="full.pt")

    class Interrupted(Regressor):
        calls = 0

        def forward(self, batch):
            Interrupted.calls += 1
            if Interrupted.calls == 24:
                interrupt()
            return super().forward(batch)

    before = signal.getsignal(signal.SIGTERM)
    torch.manual_seed(123)
    with pytest.raises(raised):
        train(
            Interrupted(),
            _data(),
            CFG,
            seed=3,
            ckpt_path=tmp_path / "cut.pt",
            meta=META,
            progress=False,
        )
    assert signal.getsignal(signal.SIGTERM) is before
    assert load_train_state(tmp_path / "cut.pt")["step"] == 23
    resumed, res = _fit(tmp_path, name="cut.pt")
    assert res.resumed_from == 23
    for p1, p2 in zip(full.parameters(), resumed.parameters(), strict=True):
        torch.testing.assert_close(p1, p2)


def test_the_command_line_exits_143_when_training_was_terminated(monkeypatch, capsys) -> None:
    """``progal`` reports a SIGTERM'd training as a shell reports a terminated process."""
    from progal import cli

    def terminated(args):
        raise Terminated("signal 15")

    cli.build_parser()  # registers the commands
    stopped = dataclasses.replace(cli.COMMANDS["train"], run=terminated)
    monkeypatch.setitem(cli.COMMANDS, "train", stopped)
    assert cli.main(["train", "--variant", "progal", "--seed", "0"]) == 143
    assert "terminated (SIGTERM); work so far saved" in capsys.readouterr().err


def _log(where) -> list[dict]:
    return read_jsonl(where / LOSS_LOG)


def test_the_loss_log_has_a_row_per_window_and_at_the_last_step(tmp_path) -> None:
    """Rows at every log_every steps and the last: the window's mean of each term, its lr."""
    cfg = dataclasses.replace(CFG, log_every=15)
    _fit(tmp_path / "w15", cfg=cfg)
    rows = _log(tmp_path / "w15")
    assert [(r["step"], r["window"]) for r in rows] == [(15, 15), (30, 15), (40, 10)]
    schedule = lr_lambda(cfg)
    assert [r["lr"] for r in rows] == pytest.approx(
        [CFG.lr * schedule(s - 1) for s in (15, 30, 40)]
    )
    assert not any("seconds" in r for r in rows)  # the log's bytes hold no clock reading
    timed = read_timed_jsonl(tmp_path / "w15" / LOSS_LOG)
    assert [r["step"] for r in timed] == [15, 30, 40]
    assert 0 < timed[0]["seconds"] <= timed[1]["seconds"] <= timed[2]["seconds"]
    _fit(tmp_path / "w1", cfg=dataclasses.replace(CFG, log_every=1))  # a row per step
    each = [r["losses"]["action"] for r in _log(tmp_path / "w1")]
    assert len(each) == CFG.steps
    assert rows[0]["losses"]["action"] == pytest.approx(sum(each[:15]) / 15)
    assert rows[2]["losses"]["action"] == pytest.approx(sum(each[30:]) / 10)


def test_logged_runs_are_deterministic_and_resume_under_another_log_every(tmp_path) -> None:
    """The same seed and config give the same weights, loss log and training state, to the
    byte (the seconds are in their timing files); log_every changes no weight, so a state
    resumes under another one."""

    def run(where, cfg, stop_at=None):
        torch.manual_seed(123)
        model = Regressor()
        meta = {**META, "train": dataclasses.asdict(cfg)}
        res = train(
            model,
            _data(),
            cfg,
            seed=3,
            ckpt_path=where / "s.pt",
            meta=meta,
            progress=False,
            stop_at=stop_at,
        )
        return model, res

    a, _ = run(tmp_path / "a", CFG)
    b, _ = run(tmp_path / "b", CFG)
    assert torch_bytes(a.state_dict()) == torch_bytes(b.state_dict())
    for name in (LOSS_LOG, "s.pt"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert read_json(tmp_path / "a" / "s.timing.json")["step"] == CFG.steps
    run(tmp_path / "c", CFG, stop_at=20)
    _, res = run(tmp_path / "c", dataclasses.replace(CFG, log_every=7))
    assert res.resumed_from == 20
    assert [r["step"] for r in _log(tmp_path / "c")] == [21, 28, 35, 40]


def test_a_resumed_run_neither_duplicates_nor_loses_rows(tmp_path) -> None:
    """A run stopped at 22 (between rows and checkpoints) and resumed logs the rows of an
    unbroken run; rows a crashed run wrote after its last state, and a torn line, are dropped."""
    cfg = dataclasses.replace(CFG, log_every=10)
    _fit(tmp_path / "full", cfg=cfg)
    _fit(tmp_path / "part", cfg=cfg, stop_at=22)
    log = tmp_path / "part" / LOSS_LOG
    assert [r["step"] for r in read_jsonl(log)] == [10, 20]
    with open(log, "a") as f:  # what a run killed after its state at 22 could leave behind
        f.write(
            json.dumps(
                {"step": 30, "window": 10, "lr": 0.0, "seconds": 0.0, "losses": {"action": 9.0}}
            )
            + '\n{"step": 4'
        )
    assert [r["step"] for r in read_jsonl(log)] == [10, 20, 30]  # the torn line is no row
    _, res = _fit(tmp_path / "part", cfg=cfg)
    assert res.resumed_from == 22

    full = read_jsonl(tmp_path / "full" / LOSS_LOG)
    assert [r["step"] for r in full] == [10, 20, 30, 40]
    assert log.read_bytes() == (tmp_path / "full" / LOSS_LOG).read_bytes()
    timing = [r["step"] for r in read_jsonl(timing_path(log))]
    assert timing == [10, 20, 30, 40]  # the crashed run's timing rows were dropped with its rows
    _fit(tmp_path / "part", cfg=cfg)  # already finished: trains and logs nothing more
    assert log.read_bytes() == (tmp_path / "full" / LOSS_LOG).read_bytes()


def test_log_every_is_validated() -> None:
    with pytest.raises(ConfigError, match="log_every"):
        TrainConfig(log_every=0)
    with pytest.raises(ConfigError, match=r"train\.log_every"):
        validate_profile_dict({**yaml.safe_load(SMOKE.read_text()), "train": {"log_every": 0}})
    assert TrainConfig(steps=6000).steps // TrainConfig().log_every in range(60, 121)
