"""Checkpoint I/O: state_dict + resolved config + variant + content hash, written atomically.

A checkpoint is a ``torch.save`` of a plain dict (never a pickled module):
``{"format": 1, "variant": ..., "sha256": ..., "config": ProgalConfig.to_dict(),
"state_dict": ..., "git": git_commit()}``. ``variant`` is the variant the weights were
trained as, so that a rollout labelled ``base_oft`` can never run ProGAL's network;
``sha256`` is the hash of the variant, config and every tensor's bytes, so that a file whose
bytes changed after it was written (a flipped bit, an edit, a cut-off copy that still
unpickles) is refused instead of silently evaluated. ``record_sha256`` covers that hash and
everything else a result is labelled by (:func:`record_hash`): the training seed, the data
(the demo build's key and the backbone's sha256, in ``data``), the training record (``train``:
lr, steps, batch, schedule), the snapshot's ``steps`` and the profile, so that a checkpoint
whose seed or data was edited is refused too. ``sha256`` stays the network's identity (what a
rollout records as ``checkpoint_sha256``, what the sweep compares). :func:`load_checkpoint`
rebuilds the policy from the stored config and checks them; a missing, truncated or foreign
file raises :class:`CheckpointError` saying what to do. Checkpoints written before either hash
existed still load by the rule of their time: without ``sha256``, with a warning; without
``record_sha256`` (the committed checkpoints), their network checked by ``sha256``.

The bytes of a checkpoint depend only on its content: torch's zip names its records after the
file it writes to, so the payload is serialised in memory (a fixed record name) and then
written atomically (:func:`progal.utils.io.atomic_write_bytes`).
"""

from __future__ import annotations

import hashlib
import io
import json
import sys
from pathlib import Path
from typing import Any

import torch

from progal.config import git_commit
from progal.errors import CheckpointError
from progal.models.configuration import config_from_dict
from progal.models.modeling import make_policy
from progal.utils.io import atomic_write_bytes

FORMAT = 1


def torch_bytes(obj: Any) -> bytes:
    """``torch.save(obj)`` as bytes that depend on ``obj`` only (not on a file name)."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def content_hash(variant: str, config: dict[str, Any], state_dict: dict[str, Any]) -> str:
    """SHA-256 of what a checkpoint means: its variant, its config and every tensor (name,
    dtype, shape, bytes), independent of how torch lays the file out."""
    h = hashlib.sha256()
    h.update(json.dumps({"variant": variant, "config": config}, sort_keys=True).encode())
    for key in sorted(state_dict):
        t = state_dict[key]
        if not isinstance(t, torch.Tensor):
            h.update(f"{key}:{t!r};".encode())
            continue
        t = t.detach().cpu().contiguous()
        h.update(f"{key}:{t.dtype}:{tuple(t.shape)};".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


#: The payload keys that are not a checkpoint's labels (the rest are: :func:`record_hash`).
NOT_LABELS = frozenset(
    {"format", "variant", "sha256", "record_sha256", "config", "state_dict", "git"}
)


def record_hash(payload: dict[str, Any]) -> str:
    """SHA-256 of the network's content hash and every label of the checkpoint: each payload
    key but :data:`NOT_LABELS` (seed, profile, train, data, steps, and any added later)."""
    labels = {k: v for k, v in payload.items() if k not in NOT_LABELS}
    text = json.dumps({"sha256": payload["sha256"], "labels": labels}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def save_checkpoint(
    path: str | Path, policy: torch.nn.Module, *, variant: str | None = None, **extra: object
) -> Path:
    """Write ``policy`` as trained for ``variant`` (default: its config's name), with the
    content hash of both; ``extra`` (provenance: seed, profile, steps) is stored beside."""
    config = policy.config.to_dict()
    variant = variant or config["name"]
    state = policy.state_dict()
    payload = {
        "format": FORMAT,
        "variant": variant,
        "sha256": content_hash(variant, config, state),
        "config": config,
        "state_dict": state,
        "git": git_commit(),
        **extra,
    }
    payload["record_sha256"] = record_hash(payload)
    return atomic_write_bytes(path, torch_bytes(payload))


def load_checkpoint(path: str | Path, variant: str | None = None) -> tuple[torch.nn.Module, dict]:
    """Return the policy (eval mode) and the checkpoint's metadata (config, git, extras).

    ``variant``: the variant whose network the caller means to run (for a variant that shares
    another's network, that one: :func:`progal.models.configuration.trained_as`); a checkpoint
    trained as another variant is refused, never relabelled."""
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
    config = payload.get("config")
    if not isinstance(config, dict) or not isinstance(payload.get("state_dict"), dict):
        raise CheckpointError(f"checkpoint {path} has no config or weights: {redo}.")
    stored = payload.get("variant", config.get("name"))  # older files: the config's name
    if variant is not None and stored != variant:
        raise CheckpointError(
            f"checkpoint {path} holds the network of variant {stored!r}, not {variant!r}: "
            f"pass a checkpoint of {variant} (progal train --variant {variant}) or "
            f"--variant {stored}"
        )
    if "sha256" not in payload:
        print(
            f"[progal] warning: checkpoint {path} predates content hashes: its bytes "
            f"cannot be verified (retrain it to add one)",
            file=sys.stderr,
        )
    elif content_hash(stored, config, payload["state_dict"]) != payload["sha256"] or (
        "record_sha256" in payload and record_hash(payload) != payload["record_sha256"]
    ):
        raise CheckpointError(
            f"checkpoint {path} does not match its content hash: its bytes changed after it "
            f"was written (a damaged or edited copy, its weights or its labels: seed, data, "
            f"training record): {redo}."
        )
    try:
        policy = make_policy(config_from_dict(config))
        policy.load_state_dict(payload["state_dict"])
    except (TypeError, RuntimeError, ValueError) as err:
        msg = f"checkpoint {path} does not match its config ({err}): {redo}."
        raise CheckpointError(msg) from err
    policy.eval()
    meta = {k: v for k, v in payload.items() if k != "state_dict"}
    return policy, meta
