"""Shared fixtures: the render environment and the repository root."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from progal.utils.render import setup_render_env

REPO = Path(__file__).resolve().parents[1]

setup_render_env()
os.environ.setdefault("HF_HUB_OFFLINE", "1")


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture(scope="session")
def tiny_backbone(tmp_path_factory) -> Path:
    """An untrained, narrow backbone saved as the pretraining command saves one: for tests
    of the code paths that read a backbone (its detections are arbitrary)."""
    import torch

    from progal.config import BackboneConfig
    from progal.perception.backbone import DenseBackbone, save_backbone

    cfg = BackboneConfig(channels=(8, 8, 64))  # token_dim 81, as the registered variants
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("backbone") / "backbone.pt"
    return save_backbone(path, DenseBackbone(cfg.channels), cfg, {"data": "untrained (test)"})
