"""The shared training loop: determinism, resume equals an unbroken run, clear checkpoint errors."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from torch import nn

from progal.config import TrainConfig
from progal.models.checkpoint import CheckpointError
from progal.training.trainer import load_train_state, train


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


def test_an_interrupted_run_saves_its_steps_and_resumes_to_the_same_weights(tmp_path) -> None:
    """Ctrl-C at step 23 (between checkpoints 15 and 30) keeps all 23 steps."""
    full, _ = _fit(tmp_path, name="full.pt")

    class Interrupted(Regressor):
        calls = 0

        def forward(self, batch):
            Interrupted.calls += 1
            if Interrupted.calls == 24:
                raise KeyboardInterrupt
            return super().forward(batch)

    torch.manual_seed(123)
    with pytest.raises(KeyboardInterrupt):
        train(
            Interrupted(),
            _data(),
            CFG,
            seed=3,
            ckpt_path=tmp_path / "cut.pt",
            meta=META,
            progress=False,
        )
    assert load_train_state(tmp_path / "cut.pt")["step"] == 23
    resumed, res = _fit(tmp_path, name="cut.pt")
    assert res.resumed_from == 23
    for p1, p2 in zip(full.parameters(), resumed.parameters(), strict=True):
        torch.testing.assert_close(p1, p2)
