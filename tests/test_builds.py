"""One demo build per table: records name their data key, and every table refuses to pool two."""

from __future__ import annotations

import json

import pytest

from progal.builds import one_build
from progal.config import ConfigError


def test_one_build_returns_the_key_and_refuses_two() -> None:
    assert one_build({"a": "k1", "b": "k1"}, "t") == "k1"
    assert one_build({"a": None, "b": None}, "t") is None  # older records pool with each other
    assert one_build({}, "t") is None
    with pytest.raises(ConfigError, match=r"2 demo builds.*k1: 1 \(e.g. a\).*k2: 1"):
        one_build({"a": "k1", "b": "k2"}, "t")
    with pytest.raises(ConfigError, match="unrecorded"):  # never old with new
        one_build({"a": "k1", "b": None}, "t")


def _rows(folder, seed: int, key: str | None) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    row = {"policy": "progal", "seed": seed, "data_key": key, "success": True}
    (folder / f"seed{seed}.jsonl").write_text(json.dumps(row) + "\n")


def test_the_perturbation_and_cab_tables_refuse_two_builds(tmp_path) -> None:
    from progal.reporting import robustness as rb
    from progal.reporting.results import Expected, cab_per_seed

    folder = rb.row_dir(tmp_path, "progal")
    _rows(folder, 0, "k1")
    _rows(folder, 1, "k1")
    assert len(rb.load_rows(tmp_path, "progal")) == 2
    _rows(folder, 1, "k2")
    with pytest.raises(ConfigError, match="2 demo builds"):
        rb.load_rows(tmp_path, "progal")
    _rows(folder, 1, "k1")
    _rows(rb.row_dir(tmp_path, "no_gac"), 0, "k3")
    with pytest.raises(ConfigError, match="perturbation table"):
        rb.table_build(
            {v: rb.load_rows(tmp_path, v) for v in ("progal", "no_gac")},
            f"the perturbation table of {tmp_path}",
        )

    cab = tmp_path / "eval" / "cab" / "progal"
    cab.mkdir(parents=True)
    table = [{"gate": "entropy", "n": 4, "n_ambiguous": 2, "aupr_chance": 0.5}]
    for seed, key in ((0, "k1"), (1, "k2")):
        doc = {"policy": "progal", "data_key": key, "table": table}
        (cab / f"seed{seed}_metrics.json").write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match="CAB table"):
        cab_per_seed(tmp_path, ["progal"], Expected(None, None, (0, 1)))
