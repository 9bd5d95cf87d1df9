"""Checkpoint I/O: state_dict + resolved config + git commit, written atomically.

A checkpoint is a ``torch.save`` of a plain dict (a pickled module may not load elsewhere):
``{"format": 1, "config": ProgalConfig.to_dict(), "state_dict": ..., "git": git_commit()}``.
:func:`load_checkpoint` rebuilds the policy from the stored config and checks the weights
match it; a missing, truncated or foreign file raises :class:`CheckpointError` saying what to do.
"""

from __future__ import annotations

from pathlib import Path

import torch

from progal.config import git_commit
from progal.models.configuration import config_from_dict
from progal.models.modeling import make_policy
from progal.utils.io import atomic_save

FORMAT = 1


class CheckpointError(RuntimeError):
    """A checkpoint is missing or unusable; the message says how to remake it."""


def save_checkpoint(path: str | Path, policy: torch.nn.Module, **extra: object) -> Path:
    payload = {
        "format": FORMAT,
        "config": policy.config.to_dict(),
        "state_dict": policy.state_dict(),
        "git": git_commit(),
        **extra,
    }
    return atomic_save(path, lambda tmp: torch.save(payload, tmp))


def load_checkpoint(path: str | Path) -> tuple[torch.nn.Module, dict]:
    """Return the policy (eval mode) and the checkpoint's metadata (config, git, extras)."""
    path = Path(path)
    redo = "retrain it (the training stage writes it) or point at another checkpoint"
    if not path.exists():
        raise CheckpointError(f"checkpoint {path} does not exist: {redo}.")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises several types for truncated or foreign files
        raise CheckpointError(f"checkpoint {path} is corrupt ({err}): {redo}.") from err
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path} has no format {FORMAT} header: {redo}.")
    try:
        policy = make_policy(config_from_dict(payload["config"]))
        policy.load_state_dict(payload["state_dict"])
    except (TypeError, RuntimeError, ValueError) as err:
        msg = f"checkpoint {path} does not match its config ({err}): {redo}."
        raise CheckpointError(msg) from err
    policy.eval()
    meta = {k: v for k, v in payload.items() if k != "state_dict"}
    return policy, meta
