"""The training loop every variant shares: AdamW, linear warm-up, resume, determinism.

A policy is any ``nn.Module`` whose ``forward(batch) -> (loss, loss_dict)`` (lerobot style);
for ProGAL the loss is L_total = L_action + lambda * L_GAC (paper eq. 10), for the baselines
their own imitation losses. The loop knows nothing of the variant, so every model gets the
same budget: the same demos, the same number of gradient steps and batch size, as a fair
baseline needs.

Resume: a training state (model, optimiser, scheduler, step and last losses so far) is
written atomically every ``checkpoint_every`` steps and at the end; rerunning the same command
continues from it. The training seconds so far go beside it, to ``train_state.timing.json``
(:func:`progal.utils.io.timing_path`), so the state's bytes depend only on the computation.
Loss curve: ``losses.jsonl`` beside the state gets a row every ``log_every`` steps and at the
last (:class:`LossLog`), its seconds in ``losses.timing.jsonl``; a resumed run keeps the rows
up to its step and drops the later ones of the run it replaces, so the file equals an unbroken
run's byte for byte.
Determinism: one seed fixes initialisation and batch order; the CPU path uses deterministic
algorithms, so the same seed and config give the same weights.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn
from tqdm.auto import tqdm

from progal.config import TrainConfig
from progal.errors import Terminated
from progal.models.checkpoint import CheckpointError, torch_bytes
from progal.utils.io import (
    append_timed_row,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    read_json,
    read_jsonl,
    timing_path,
)

Batch = Mapping[str, torch.Tensor]

#: The loss curve's file name, beside the training state.
LOSS_LOG = "losses.jsonl"
#: TrainConfig keys that change what is logged, never the weights: a resume ignores them (so a
#: state written before one existed still resumes).
LOG_ONLY_KEYS = frozenset({"log_every"})


def seed_everything(seed: int) -> None:
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True, warn_only=False)


def batches(
    data: Mapping[str, torch.Tensor],
    batch_size: int,
    seed: int,
    lengths: Sequence[int] | None = None,
) -> Iterator[Batch]:
    """Endless shuffled mini-batches over the rows of ``data`` (tensors sharing dim 0).

    ``lengths`` (one int per row, a policy's :meth:`~progal.models.policy.Policy.batch_lengths`):
    length-grouped batches, Hugging Face's ``get_length_grouped_indices`` (the Trainer's
    ``group_by_length``): each epoch's random permutation is cut into mega-batches of 50
    batches, each sorted by length, so a batch holds rows of similar sequence length and pads
    little. Every row is still seen once per epoch. The order depends only on ``seed``, the
    epoch and ``lengths``, so a resumed run can skip ahead.
    """
    n = len(next(iter(data.values())))
    if n == 0:
        raise ValueError("the training set is empty: were the demonstrations made?")
    if lengths is not None and len(lengths) != n:
        raise ValueError(f"batches: {len(lengths)} lengths for {n} rows")
    epoch = 0
    while True:
        g = torch.Generator().manual_seed(seed * 100_003 + epoch)
        if lengths is None:
            perm = torch.randperm(n, generator=g)
        else:
            from transformers.trainer_pt_utils import get_length_grouped_indices

            perm = torch.tensor(get_length_grouped_indices(lengths, batch_size, generator=g))
        for i in range(0, n - batch_size + 1 if n >= batch_size else 1, batch_size):
            idx = perm[i : i + batch_size]
            yield {k: v[idx] for k, v in data.items()}
        epoch += 1


def lr_lambda(cfg: TrainConfig) -> Callable[[int], float]:
    """Linear warm-up, then cosine decay to 10% (a standard schedule; the paper names warm-up)."""

    def f(step: int) -> float:
        if cfg.warmup_steps and step < cfg.warmup_steps:
            return (step + 1) / cfg.warmup_steps
        t = (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps)
        return 0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(1.0, t)))

    return f


def timed_steps(
    model: nn.Module, it: Iterator[Batch], lr: float, steps: int, warmup: int = 3
) -> list[float]:
    """Wall seconds of each of ``steps`` optimiser steps (forward, backward, AdamW; no
    clipping or schedule) after ``warmup`` untimed ones, on the batches of ``it``: the cost of
    a training step that ``progal train-bench`` and ``progal bench`` report."""
    opt = torch.optim.AdamW(model.parameters(), lr=lr)
    model.train()
    times = []
    for i in range(warmup + steps):
        t0 = time.perf_counter()
        loss, _ = model(next(it))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if i >= warmup:
            times.append(time.perf_counter() - t0)
    model.eval()
    return times


@dataclass
class TrainResult:
    """``seconds`` is the training-loop time summed over every run that built these weights
    (a resumed run adds its own to the state's), so a resumed run reports the full cost."""

    steps: int
    seconds: float
    final_losses: dict[str, float]
    resumed_from: int


class LossLog:
    """``losses.jsonl``: a row every ``every`` completed steps and at the last step, with the
    mean of each loss term over the steps since the previous row (``window`` of them), the
    learning rate of the window's last step and the step; the training seconds so far go to the
    same step's row of ``losses.timing.jsonl``.

    The open window (sums and count) travels in the training state, so a run stopped or
    interrupted between rows resumes into the same rows. A row is appended with one ``write``
    of a whole line; readers (:func:`progal.utils.io.read_jsonl`) leave out a torn last line,
    and opening the log for step ``start`` rewrites it atomically with the rows up to ``start``
    (none for a fresh run). The loss values are the floats the loop reads anyway: no extra
    device syncs.
    """

    def __init__(self, path: Path, every: int, start: int, window: Mapping[str, Any]) -> None:
        self.path, self.every = path, every
        path.parent.mkdir(parents=True, exist_ok=True)
        for log in (path, timing_path(path)):
            if log.exists():
                kept = [row for row in read_jsonl(log) if row["step"] <= start]
                atomic_write_text(log, "".join(json.dumps(r, sort_keys=True) + "\n" for r in kept))
        self.sums = {k: float(v) for k, v in window.get("sums", {}).items()}
        self.count = int(window.get("count", 0))

    def state(self) -> dict[str, Any]:
        return {"sums": dict(self.sums), "count": self.count}

    def add(self, step: int, losses: Mapping[str, float], lr: float, seconds: float | None) -> None:
        """Add the losses of completed step ``step``; write a row when ``seconds`` is given."""
        for k, v in losses.items():
            self.sums[k] = self.sums.get(k, 0.0) + v
        self.count += 1
        if seconds is None:
            return
        row = {
            "step": step,
            "window": self.count,
            "lr": lr,
            "seconds": round(seconds, 3),
            "losses": {k: v / self.count for k, v in self.sums.items()},
        }
        self.sums, self.count = {}, 0  # first: an interrupt may lose a row, never count twice
        append_timed_row(self.path, row)  # its seconds to losses.timing.jsonl


def _weights_meta(key: str, value: Any) -> Any:
    """``meta[key]`` as a resume compares it: the train config without its logging keys."""
    if key == "train" and isinstance(value, dict):
        return {k: v for k, v in value.items() if k not in LOG_ONLY_KEYS}
    return value


def _state_seconds(ckpt_path: Path, ckpt: Mapping[str, Any]) -> float:
    """The training seconds that built a saved state: its timing file's (a state saved before
    timings moved out carries them itself; a state without either counts from 0)."""
    timing = timing_path(ckpt_path)
    if timing.exists():
        return float(read_json(timing)["seconds"])
    return float(ckpt.get("seconds", 0.0))


def load_train_state(path: str | Path) -> dict[str, Any]:
    """Load a resumable training state, with an error that says what to do when it is bad.

    (The finished policy is saved apart by :func:`progal.models.checkpoint.save_checkpoint`.)
    """
    path = Path(path)
    if not path.exists():
        raise CheckpointError(
            f"no checkpoint at {path}: train it first (progal train --variant ... --seed ...)"
        )
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:
        raise CheckpointError(
            f"{path} is not a readable checkpoint ({type(err).__name__}: {err}); it was "
            f"probably cut off by an interrupted run: delete it and retrain"
        ) from err
    if not isinstance(ckpt, dict) or "model" not in ckpt or "config" not in ckpt:
        raise CheckpointError(f"{path} is not a progal checkpoint (no model/config entries)")
    return ckpt


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM into :class:`Terminated` while the block runs (main thread only; elsewhere
    signal handlers cannot be set, and the default handler stays)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise Terminated(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def train(
    model: nn.Module,
    data: Mapping[str, torch.Tensor],
    cfg: TrainConfig,
    seed: int,
    ckpt_path: str | Path,
    meta: dict[str, Any],
    progress: bool = True,
    stop_at: int | None = None,
    log_path: str | Path | None = None,
) -> TrainResult:
    """Train ``model`` for ``cfg.steps`` steps, resuming from ``ckpt_path`` when it exists.

    ``meta`` (the resolved variant config, commit, data description) is stored in every
    checkpoint; a resume refuses a checkpoint whose config differs. The loss curve goes to
    ``log_path`` (default: ``losses.jsonl`` beside ``ckpt_path``; :class:`LossLog`).
    """
    seed_everything(seed)
    ckpt_path = Path(ckpt_path)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_lambda(cfg))
    start, before, losses, window = 0, 0.0, {}, {}
    if ckpt_path.exists():
        ckpt = load_train_state(ckpt_path)
        changed = [
            k
            for k in meta
            if k != "name" and _weights_meta(k, ckpt.get(k)) != _weights_meta(k, meta[k])
        ]
        if changed:
            raise CheckpointError(
                f"{ckpt_path} was trained with another {', '.join(changed)}; "
                f"move it away (or delete it) to retrain"
            )
        model.load_state_dict(ckpt["model"])
        if "optimizer" in ckpt:
            opt.load_state_dict(ckpt["optimizer"])
            sched.load_state_dict(ckpt["scheduler"])
        start = int(ckpt["step"])
        before, losses = _state_seconds(ckpt_path, ckpt), dict(ckpt.get("losses", {}))
        window = ckpt.get("loss_window", {})
    log = LossLog(
        Path(log_path) if log_path else ckpt_path.parent / LOSS_LOG, cfg.log_every, start, window
    )
    group = getattr(model, "batch_lengths", None)  # a Policy's length grouping, if it has one
    it = batches(data, cfg.batch_size, seed, group(data) if group else None)
    for _ in range(start):  # replay the batch order so a resumed run equals an unbroken one
        next(it)

    def seconds() -> float:
        return before + time.perf_counter() - t0

    def save(step: int) -> float:
        spent = seconds()
        state = {
            "model": model.state_dict(),
            "optimizer": opt.state_dict(),
            "scheduler": sched.state_dict(),
            "step": step,
            "losses": losses,
            "loss_window": log.state(),
            **meta,
        }
        atomic_write_bytes(ckpt_path, torch_bytes(state))  # same state -> same bytes
        atomic_write_json(timing_path(ckpt_path), {"seconds": spent, "step": step})
        return spent

    t0 = time.perf_counter()
    model.train()
    bar = tqdm(
        range(start, cfg.steps),
        initial=start,
        total=cfg.steps,
        disable=not progress,
        desc=meta.get("name", "train"),
        dynamic_ncols=True,
        mininterval=0.2 if sys.stderr.isatty() else 30.0,  # a log file gets a line per 30 s
    )
    done = start  # steps completed: what an interrupted run saves
    with sigterm_as_interrupt():
        try:
            for step in bar:
                if stop_at is not None and step >= stop_at:
                    return TrainResult(step, save(step), losses, start)
                batch = next(it)
                loss, loss_dict = model(batch)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
                lr = opt.param_groups[0]["lr"]  # this step's (a Python float: no sync)
                opt.step()
                sched.step()
                done = step + 1
                losses = {k: float(v) for k, v in loss_dict.items()}
                row = done % cfg.log_every == 0 or done == cfg.steps
                log.add(done, losses, lr, seconds() if row else None)
                bar.set_postfix({k: f"{v:.3g}" for k, v in losses.items()}, refresh=False)
                if (step + 1) % cfg.checkpoint_every == 0 and step + 1 < cfg.steps:
                    save(step + 1)
        except KeyboardInterrupt:
            # Ctrl-C (SIGINT) or SIGTERM (Terminated) keeps the steps since the last checkpoint:
            # the state is saved at the last completed step, and the same command resumes from
            # it (batches are replayed).
            save(done)
            print(
                f"\n[progal] interrupted: training state saved at step {done} in {ckpt_path}; "
                "rerun the same command to resume",
                file=sys.stderr,
            )
            raise
    spent = save(cfg.steps)
    model.eval()
    return TrainResult(cfg.steps, spent, losses, start)
