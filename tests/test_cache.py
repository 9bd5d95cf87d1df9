"""The intermediates' cache outside the checkout (``progal.workflow.cache``, ``$PROGAL_CACHE``)."""

from __future__ import annotations

import shutil

import pytest

import progal.config as config_mod
from progal.config import ConfigError, profile_from_dict
from progal.workflow import cache

SRC = config_mod.REPO_ROOT / "src" / "progal"


def _profile(sweep=None, **demos):
    data = {"name": "t", "seeds": [0], "cores": 1, "device": "cpu", "demos": demos}
    return profile_from_dict(data | ({"sweep": sweep} if sweep else {}))


@pytest.fixture
def results(tmp_path, monkeypatch):
    monkeypatch.setattr(config_mod, "results_root", lambda: tmp_path / "results")
    return tmp_path / "results"


def test_a_second_clone_finds_the_first_ones_intermediates(results, tmp_path) -> None:
    """Each intermediate becomes a link into the cache; linking again keeps it; another
    checkout (another results folder) with the same code and profile links the same folders,
    so what the first built, the second reads."""
    root = tmp_path / "cache"
    p = _profile()
    rows = cache.link_intermediates(p, root)
    assert [r["path"] for r in rows] == list(cache.INTERMEDIATES)
    assert {r["done"] for r in rows} == {"linked"}
    for rel in cache.INTERMEDIATES:
        here = p.results_dir / rel
        assert here.is_symlink() and here.resolve().parent == root.resolve()
    (p.results_dir / "demos" / "index.json").write_text("{}")
    assert {r["done"] for r in cache.link_intermediates(p, root)} == {"kept"}
    shutil.rmtree(results)  # a fresh clone
    cache.link_intermediates(p, root)
    assert (p.results_dir / "demos" / "index.json").read_text() == "{}"


def test_the_cache_is_keyed_by_what_each_intermediate_is_made_from(tmp_path) -> None:
    """Demo settings key the demos and the arrays; perception code keys the arrays only;
    recording code keys both; the sweep's tuning axes key nothing."""
    src = tmp_path / "src"
    shutil.copytree(SRC, src, ignore=shutil.ignore_patterns("__pycache__"))
    p = _profile()

    def keys(profile):
        return {rel: cache.cache_key(profile, rel, src) for rel in cache.INTERMEDIATES}

    base = keys(p)
    assert base == keys(_profile()) and len(set(base.values())) == 3
    noisier = keys(_profile(noise_std=0.09))
    assert noisier["demos"] != base["demos"] and noisier["cache"] != base["cache"]
    assert noisier["sweep/validation_demos"] == base["sweep/validation_demos"]
    assert keys(_profile(sweep={"lr": [0.01]})) == base
    (src / "perception" / "lifting.py").write_text("# changed\n")
    moved = keys(p)
    assert moved["demos"] == base["demos"] and moved["cache"] != base["cache"]
    (src / "envs" / "episode.py").write_text("# changed\n")
    assert all(a != b for a, b in zip(keys(p).values(), moved.values(), strict=True))


def test_a_checkouts_own_folder_is_moved_in_or_left_never_deleted(results, tmp_path) -> None:
    """A folder the checkout built before the cache is moved into an empty cache folder; where
    both hold files the checkout's stays, unlinked, and the row says so; a file in its place
    is an error that names it."""
    root, p = tmp_path / "cache", _profile()
    own = p.results_dir / "demos"
    own.mkdir(parents=True)
    (own / "a.json").write_text("1")
    rows = {r["path"]: r["done"] for r in cache.link_intermediates(p, root)}
    assert rows["demos"] == "moved" and (own / "a.json").read_text() == "1" and own.is_symlink()
    own.unlink()
    own.mkdir()
    (own / "b.json").write_text("2")
    rows = {r["path"]: r["done"] for r in cache.link_intermediates(p, root)}
    assert rows["demos"] == "left" and not own.is_symlink() and (own / "b.json").exists()
    assert (cache.cache_path(p, "demos", root) / "a.json").exists()
    shutil.rmtree(own)
    own.write_text("x")
    with pytest.raises(ConfigError, match="is a file"):
        cache.link_intermediates(p, root)


def test_the_cache_root_comes_from_the_environment(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv(cache.CACHE_ENV, "off")
    assert cache.cache_root() is None
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path))
    assert cache.cache_root() == tmp_path
    monkeypatch.setenv(cache.CACHE_ENV, "relative/dir")
    with pytest.raises(ConfigError, match="absolute"):
        cache.cache_root()
    monkeypatch.delenv(cache.CACHE_ENV)
    assert cache.cache_root().parts[-2:] == (".cache", "progal")
