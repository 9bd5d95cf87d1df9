"""Shared fixtures (the render environment, the repository root) and the test tiers.

Two markers split the suite (declared in ``pyproject.toml``):

* ``render``: the test builds a SAPIEN scene (any ManiSkill environment, state-only ones
  included: ManiSkill builds render materials for every actor, so every scene needs a Vulkan
  device) or renders.
* ``slow``: the test takes more than a few seconds (:data:`SLOW_SECONDS`).

``pytest -m "not render and not slow"`` is then the fast tier: no render device, no Snakemake
dry runs, and about four fifths of the tests in a fraction of the suite's time.

The ``render`` marker is declared, not guessed: a test that builds an environment itself
carries ``@pytest.mark.render``, and a module whose fixtures build scenes names them in
``RENDER_FIXTURES`` (a tuple of fixture names), so that every test using one of them, directly
or through another fixture, is marked at collection (:func:`pytest_collection_modifyitems`).
Guessing from names (a fixture called ``env``, a file that imports ``gymnasium``) would miss
environments built inside helpers and mark tests that build none.

The declarations are *checked*: every ``sapien.Scene`` is created through one constructor
(ManiSkill's ``BaseEnv`` creates its scenes with it, and so does anything else that renders),
and this conftest wraps it so that a test without the marker fails at its first scene, naming
the marker. A marker cannot be added once the test runs (deselection happens at collection),
so failing is what keeps the fast tier honest. The check sees only this process: a test whose
subprocess builds a scene (a ``progal`` command) is marked by hand.

``slow`` is not enforced (timings vary with the machine's load), but the terminal summary lists
the unmarked tests whose call took longer than :data:`SLOW_SECONDS`, and ``--durations=15``
(the default ``addopts``) the slowest of all.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from progal.utils.render import setup_render_env

REPO = Path(__file__).resolve().parents[1]
#: A test whose call phase takes longer than this (seconds) belongs in the ``slow`` tier.
SLOW_SECONDS = 3.0

setup_render_env()
os.environ.setdefault("HF_HUB_OFFLINE", "1")

_current: pytest.Item | None = None
_unmarked_slow: list[tuple[str, float]] = []


def _guard_scenes() -> None:
    """Wrap ``sapien.Scene.__init__``: a scene built by a test without ``render`` fails it.

    ``pytest.fail`` raises a ``BaseException``, so no ``except Exception`` on the way out of
    the environment code swallows it. It fails after the scene is built, since an unbuilt
    scene crashes the interpreter when it is collected. Importing sapien alone is cheap (no
    torch, no device).
    """
    from sapien.wrapper.scene import Scene

    original = Scene.__init__

    def guarded(self: Scene, *args: Any, **kwargs: Any) -> None:
        original(self, *args, **kwargs)  # first: a scene left unbuilt crashes in its __del__
        item = _current
        if item is not None and item.get_closest_marker("render") is None:
            pytest.fail(
                f"{item.nodeid} builds a SAPIEN scene (a ManiSkill environment or a render) "
                "but is not marked render: add @pytest.mark.render (or the module's "
                "pytestmark) so that `-m 'not render'` deselects it",
                pytrace=False,
            )

    Scene.__init__ = guarded


_guard_scenes()


@pytest.hookimpl(tryfirst=True)  # before the mark plugin's own hook deselects by -m
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark ``render`` every test that uses one of its module's ``RENDER_FIXTURES``."""
    for item in items:
        render_fixtures = set(getattr(getattr(item, "module", None), "RENDER_FIXTURES", ()))
        if render_fixtures & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.render)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    """Remember the running test (its fixtures' setup included) for the scene guard."""
    global _current
    _current = item
    try:
        return (yield)
    finally:
        _current = None


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if report.when == "call" and report.duration > SLOW_SECONDS and "slow" not in report.keywords:
        _unmarked_slow.append((report.nodeid, report.duration))


def pytest_terminal_summary(terminalreporter: Any) -> None:
    if _unmarked_slow:
        terminalreporter.section(f"not marked slow, over {SLOW_SECONDS:g} s")
        for nodeid, seconds in sorted(_unmarked_slow, key=lambda t: -t[1]):
            terminalreporter.write_line(f"{seconds:7.1f} s  {nodeid}")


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


@pytest.fixture
def token_arrays():
    """Made-up training arrays for the baselines (what ``progal.training.data.training_arrays``
    returns): E_t (three entities a frame) and the frame's backbone tokens, 12 rows:
    ``episodes`` demo episodes of equal length. A factory, so a test picks the episode split."""
    import torch

    from progal.models.configuration import variant_config
    from progal.perception.backbone import TOKEN_GRID
    from progal.perception.dataset import MAX_ENTITIES
    from progal.perception.features import ENTITY_FEATURE_DIM

    def make(episodes: int = 1) -> dict:
        g = torch.Generator().manual_seed(0)
        n, cfg = 12, variant_config("base_oft_pixels")
        return {
            "entity_feats": torch.rand(n, MAX_ENTITIES, ENTITY_FEATURE_DIM, generator=g),
            "entity_mask": (torch.arange(MAX_ENTITIES) < 3).expand(n, -1).clone(),
            "tokens": torch.randn(n, TOKEN_GRID**2, cfg.token_dim, generator=g).half(),
            "q": torch.randn(n, 9, generator=g) * 0.1 + 0.5,
            "instr_id": torch.zeros(n, dtype=torch.long),
            "actions": torch.rand(n, 8, 7, generator=g) * 2 - 1,
            "episode": torch.arange(n) // (n // episodes),
            "instructions": ["pick up the red mug"],
            "source": "{}",
        }

    return make
