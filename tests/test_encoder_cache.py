"""The sentence encoder's disk cache: a function of (model, text), not of the job that wrote it."""

from __future__ import annotations

import numpy as np
import pytest

from progal.planning import encoder


@pytest.fixture
def disk(tmp_path, monkeypatch):
    monkeypatch.setenv("PROGAL_ENCODER_CACHE", str(tmp_path))
    monkeypatch.setattr(encoder, "_CACHE", {})
    return tmp_path / encoder.model_key()


def test_a_cached_embedding_is_what_a_fresh_job_computes(disk, monkeypatch) -> None:
    texts = ["pick up the red cube", "put the small bowl on the plate", "pick"]
    first = encoder.encode(texts)
    assert len(list((disk / "sentence").rglob("*.npy"))) == 3
    # a later job: nothing in memory, everything on disk, and the model is never needed
    encoder._CACHE.clear()

    def no_model(text: str) -> np.ndarray:
        raise AssertionError(f"{text!r} was encoded again")

    monkeypatch.setattr(encoder, "_sentence", no_model)
    alone = encoder.encode(texts[2:])  # another batch composition, the same numbers
    np.testing.assert_array_equal(alone[0], first[2])
    np.testing.assert_allclose(np.linalg.norm(first, axis=1), 1.0, rtol=1e-5)


def test_an_unreadable_entry_is_computed_again(disk, monkeypatch) -> None:
    calls = []

    def compute(text: str) -> np.ndarray:
        calls.append(text)
        return np.full(3, len(text), dtype=np.float32)

    a = encoder.cached("probe", "some text", compute)
    (entry,) = (disk / "probe").rglob("*.npy")
    entry.write_bytes(b"torn")
    b = encoder.cached("probe", "some text", compute)
    np.testing.assert_array_equal(a, b)
    assert calls == ["some text", "some text"]
    c = encoder.cached("probe", "some text", compute)  # rewritten: read, not computed
    np.testing.assert_array_equal(a, c)
    assert len(calls) == 2


def test_the_cache_can_be_turned_off(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("PROGAL_ENCODER_CACHE", "off")
    assert encoder.cache_dir() is None
    out = encoder.cached("probe", "x", lambda t: np.ones(2))
    assert out.dtype == np.float32
    assert not any(tmp_path.iterdir())
