"""The learning-curve collector reads the sweep's and ablations' point files and the loss logs."""

from __future__ import annotations

import json

import pytest
from statsmodels.stats.proportion import proportion_confint

from progal.reporting.curves import loss_curves, superseded_files, validation_curves


def _point(root, where: str, variant: str, counts: list[tuple[int, int, int]]) -> None:
    """A point.json with one snapshot per (steps, successes, episodes)."""
    path = root / where / "point.json"
    path.parent.mkdir(parents=True)
    curve = [
        {
            "steps": s,
            "validation_successes": k,
            "validation_episodes": n,
            "validation_rate": k / n,
            "per_suite": {"spatial": k, "goal": 0},
        }
        for s, k, n in counts
    ]
    point = where.rsplit("/", 1)[-1]
    path.write_text(
        json.dumps(
            {
                "variant": variant,
                "point": point,
                "lr": 1e-3,
                "width": 128,
                "chunk": 8,
                "seed": 0,
                "curve": curve,
            }
        )
    )


def test_validation_curves_read_every_point_with_wilson_intervals(tmp_path) -> None:
    _point(tmp_path, "sweep/progal/lr0.001_w128_c8", "progal", [(10, 3, 8), (20, 8, 8)])
    _point(tmp_path, "ablations/no_gac/lr0.001_w128_c8", "no_gac", [(10, 0, 8)])
    _point(tmp_path, "ablations/history/old/lr0.001_w128_c8", "old", [(10, 1, 8)])  # superseded
    rows = validation_curves(tmp_path)
    assert [(r["source"], r["variant"], r["steps"], r["successes"]) for r in rows] == [
        ("sweep", "progal", 10, 3),
        ("sweep", "progal", 20, 8),
        ("ablation", "no_gac", 10, 0),
    ]
    for r in rows:
        low, high = proportion_confint(r["successes"], r["episodes"], method="wilson")
        assert (r["wilson_low"], r["wilson_high"]) == pytest.approx((low, high))
        assert r["wilson_low"] <= r["rate"] <= r["wilson_high"]
    assert rows[0]["spatial successes"] == 3 and rows[0]["goal successes"] == 0
    assert rows[2]["file"] == "ablations/no_gac/lr0.001_w128_c8/point.json"


def test_no_result_files_give_no_rows(tmp_path) -> None:
    assert validation_curves(tmp_path) == [] and loss_curves(tmp_path) == []


def test_loss_curves_read_every_log_in_step_order(tmp_path) -> None:
    log = tmp_path / "checkpoints" / "progal" / "seed0" / "losses.jsonl"
    log.parent.mkdir(parents=True)
    rows = [
        {
            "step": s,
            "window": 5,
            "lr": 0.1,
            "seconds": s / 10,
            "losses": {"l_action": 1 / s, "l_gac": 2 / s},
        }
        for s in (10, 5)
    ]
    log.write_text("".join(json.dumps(r) + "\n" for r in rows) + '{"step": 1')  # a torn line
    out = loss_curves(tmp_path)
    assert [(r["run"], r["step"], r["term"]) for r in out] == [
        ("checkpoints/progal/seed0", 5, "l_action"),
        ("checkpoints/progal/seed0", 5, "l_gac"),
        ("checkpoints/progal/seed0", 10, "l_action"),
        ("checkpoints/progal/seed0", 10, "l_gac"),
    ]
    assert out[-1]["value"] == pytest.approx(0.2) and out[0]["window"] == 5


def test_superseded_points_are_listed_not_drawn(tmp_path) -> None:
    _point(tmp_path, "sweep/history/first/lr0.001_w64_c8", "base_oft", [(10, 1, 8)])
    assert validation_curves(tmp_path) == []
    assert superseded_files(tmp_path) == ["sweep/history/first/lr0.001_w64_c8/point.json"]
