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
