"""The perturbation tables are collected from hand-made row files: rates, intervals, labels."""

from __future__ import annotations

import json

import pytest
from statsmodels.stats.proportion import proportion_confint

from progal.evaluation.evaluator import summarise
from progal.reporting import reported as R
from progal.reporting import robustness as rb


def _rows(root, variant: str, seed: int, cells: list[tuple[str, str, int, list[str]]]) -> list:
    """Write ``seed<k>.jsonl`` of a variant: per (perturbation, suite, level... given as
    ``dimension/sub:level``), one row per outcome label listed."""
    rows = []
    for perturbation, suite, _, outcomes in cells:
        dim, _, rest = perturbation.partition("/")
        sub, _, level = rest.partition(":")
        for i, outcome in enumerate(outcomes):
            rows.append(
                {
                    "key": f"perturbations|{seed}|{perturbation}|{i}",
                    "seed": seed,
                    "perturbation": perturbation,
                    "dimension": dim,
                    "sub": sub,
                    "level": int(level),
                    "episode": i,
                    "suite": suite,
                    "success": outcome == "success",
                    "outcome": outcome,
                }
            )
    folder = rb.row_dir(root, variant)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"seed{seed}.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return rows


def _rollout(root, variant: str, seed: int, suite: str, outcomes: list[str], split="evaluation"):
    path = root / "rollouts" / variant / f"seed{seed}" / f"{suite}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    episodes = [{"success": o == "success", "outcome": o} for o in outcomes]
    path.write_text(
        json.dumps({"variant": variant, "seed": seed, "split": split, "episodes": episodes})
    )


def _by(records, **match) -> list[dict]:
    return [r for r in records if all(r.get(k) == v for k, v in match.items())]


S, F, G = "success", "planning_fail", "grounding_fail"


def test_dimension_rates_are_summarise_of_the_rows_with_wilson_intervals(tmp_path) -> None:
    rows = _rows(
        tmp_path,
        "progal",
        0,
        [
            ("camera/viewpoint:5", "spatial", 5, [S, F, S]),
            ("camera/fov:5", "goal", 5, [S]),
            ("robot/drift:5", "long", 5, [F, G]),
        ],
    )
    records = _by(rb.robustness(tmp_path), variant="progal")
    expected = {e["dimension"]: e for e in summarise(rows)}
    camera = _by(records, column="Camera")[0]
    assert (camera["successes"], camera["n"]) == (3, 4) and camera["status"] == rb.EVALUATED
    low, high = proportion_confint(3, 4, method="wilson")
    assert (camera["wilson_low"], camera["wilson_high"]) == pytest.approx((low, high))
    total = _by(records, column=R.LIBERO_TOTAL)[0]
    assert total["rate"] == pytest.approx(expected["micro"]["rate"]) and total["n"] == 6
    mean = _by(records, column=rb.TOTAL_COLUMNS["mean of dimensions"])[0]
    assert mean["rate"] == pytest.approx((3 / 4 + 0) / 2)
    # two of seven dimensions: the totals say they are partial, the others have no number
    assert total["status"] == mean["status"] == "partial: 2 of 7 dimensions"
    light = _by(records, column="Light")[0]
    assert light["status"] == rb.NOT_EVALUATED and light["rate"] is None and light["n"] == 0
    assert camera["levels"] == "5"


def test_one_dimension_has_no_totals_and_says_so(tmp_path) -> None:
    _rows(tmp_path, "progal", 0, [("camera/fov:5", "goal", 5, [S])])
    records = _by(rb.robustness(tmp_path), variant="progal")
    total = _by(records, column=R.LIBERO_TOTAL)[0]
    assert total["rate"] is None and total["status"] == "not computed: 1 of 7 dimensions"
    assert rb.wilson_text(total) == rb.seed_text(total) == total["status"]
    assert rb.evaluated_variants(records) == ["progal"]


def test_a_variant_without_row_files_is_a_not_evaluated_row_with_no_number(tmp_path) -> None:
    _rows(tmp_path, "progal", 0, [("camera/fov:5", "goal", 5, [S])])
    records = rb.robustness(tmp_path)
    assert [r["variant"] for r in _by(records, column="Camera")] == rb.compared_variants()
    for rec in [r for r in records if r["variant"] != "progal"]:
        # the recalibrated Camera mode: not applicable to a variant that reads no calibration
        assert rec["status"] in (rb.NOT_EVALUATED, rb.NOT_APPLICABLE)
        assert rec["status"] == rb.NOT_EVALUATED or rec["column"] == rb.RECALIBRATED_COLUMN
        assert all(rec[k] is None for k in ("rate", "successes", "wilson_low", "seed_low"))
    table = rb.wide(records, (*rb.COLUMN_OF_DIMENSION.values(), R.LIBERO_TOTAL))
    base_vla = next(r for r in table if r["variant"] == "base_vla")
    assert {base_vla[c] for c in rb.COLUMN_OF_DIMENSION.values()} == {rb.NOT_EVALUATED}


def test_no_result_files_at_all_give_only_not_evaluated_records(tmp_path) -> None:
    for collect in (rb.robustness, rb.breakdown, rb.breakdown_levels, rb.failure_modes, rb.suites):
        records = [r for r in collect(tmp_path) if r["column"] != rb.RECALIBRATED_COLUMN]
        assert records and {r["status"] for r in records} == {rb.NOT_EVALUATED}


def test_oracle_controls_are_labelled_oracle_perception(tmp_path) -> None:
    records = _by(rb.robustness(tmp_path), column="Camera")
    labels = {r["variant"]: r["label"] for r in records}
    assert labels["progal_oracle"] == labels["base_oft_oracle"] == rb.ORACLE
    assert labels["progal"] == labels["base_oft"] == labels["base_vla"] == rb.OURS


def test_timing_files_and_other_splits_are_not_read(tmp_path) -> None:
    _rows(tmp_path, "progal", 0, [("camera/fov:5", "goal", 5, [S])])
    timing = rb.row_dir(tmp_path, "progal") / "seed0.timing.jsonl"
    timing.write_text(json.dumps({"key": "x", "wall_s": 1.0}) + "\n")
    assert len(rb.load_rows(tmp_path, "progal")) == 1
    _rollout(tmp_path, "progal", 0, "goal", [S, S])
    _rollout(tmp_path, "progal", 1, "goal", [F], split="validation")  # a development rollout
    assert [r["seed"] for r in rb.nominal_rows(tmp_path, "progal")] == [0, 0]


def test_seed_bootstrap_resamples_seeds_and_needs_two(tmp_path) -> None:
    assert rb.seed_bootstrap({0: {"a": (1, 2)}}) is None  # one seed: no interval over seeds
    assert rb.seed_bootstrap({0: {"a": (1, 2)}, 1: {"b": (1, 2)}}) is None  # partial
    low, high = rb.seed_bootstrap({0: {"a": (0, 4)}, 1: {"a": (4, 4)}})
    assert (low, high) == (0.0, 1.0)  # two seeds at 0 and 1: resamples give 0, 1/2 or 1
    same = {s: {"a": (1, 1), "b": (0, 3)} for s in (0, 1, 2)}  # every resample alike
    assert rb.seed_bootstrap(same) == pytest.approx((0.25, 0.25))  # episode-weighted
    assert rb.seed_bootstrap(same, weighted=False) == pytest.approx((0.5, 0.5))  # per task


def test_seed_bootstrap_is_the_same_whatever_numpys_global_state() -> None:
    """rliable draws its resamples from NumPy's global generator, not from ``random_state``:
    the interval must not depend on what ran before it (it did: two calls on the same counts
    gave different intervals), and the caller's global state is left as it was."""
    import numpy as np

    counts = {s: {t: ((s * 7 + i * 3) % 9, 10) for i, t in enumerate("abcdefg")} for s in (0, 1, 2)}
    first = rb.seed_bootstrap(counts, reps=200)
    np.random.seed(12345)
    before = np.random.get_state()[1].copy()
    assert rb.seed_bootstrap(counts, reps=200) == first
    assert (np.random.get_state()[1] == before).all()
    np.random.rand(1000)
    assert rb.seed_bootstrap(counts, reps=200) == first
    assert rb.seed_bootstrap(counts, reps=200, seed=1) != first


def test_cells_over_several_seeds_carry_the_seed_bootstrap(tmp_path) -> None:
    _rows(tmp_path, "progal", 0, [("camera/fov:5", "goal", 5, [S, S])])
    _rows(tmp_path, "progal", 1, [("camera/fov:5", "goal", 5, [F, F])])
    camera = _by(rb.robustness(tmp_path), variant="progal", column="Camera")[0]
    assert camera["seeds"] == 2 and (camera["seed_low"], camera["seed_high"]) == (0.0, 1.0)
    assert (camera["successes"], camera["n"]) == (2, 4)  # Wilson over the pooled episodes
    assert "over 2 seeds" in rb.seed_text(camera)
    one = _by(rb.robustness(tmp_path), variant="progal", column="Nominal")[0]
    assert rb.seed_text(one) == rb.NOT_EVALUATED


def test_the_totals_seed_bootstrap_weighs_episodes_or_dimensions_as_the_totals_do(
    tmp_path,
) -> None:
    for seed in (0, 1):  # identical seeds: every resample gives the point estimate
        _rows(
            tmp_path,
            "progal",
            seed,
            [("camera/fov:5", "goal", 5, [S]), ("robot/drift:5", "goal", 5, [F, F, F])],
        )
    records = _by(rb.robustness(tmp_path), variant="progal")
    total = _by(records, column=R.LIBERO_TOTAL)[0]
    mean = _by(records, column=rb.TOTAL_COLUMNS["mean of dimensions"])[0]
    assert (total["rate"], total["seed_low"], total["seed_high"]) == pytest.approx((0.25,) * 3)
    assert (mean["rate"], mean["seed_low"], mean["seed_high"]) == pytest.approx((0.5,) * 3)


def test_breakdown_reads_exactly_its_four_sub_dimensions(tmp_path) -> None:
    _rows(
        tmp_path,
        "base_oft",
        0,
        [
            ("robot/drift:1", "goal", 1, [S, F]),
            ("robot/drift:5", "goal", 5, [F]),
            ("robot/init:5", "goal", 5, [S, S, S]),  # not in the table
            ("camera/fov:5", "long", 5, [S]),
        ],
    )
    records = _by(rb.breakdown(tmp_path), variant="base_oft")
    assert [r["column"] for r in records] == list(R.BREAKDOWN_COLUMNS)
    drift = _by(records, column="Joint Drift")[0]
    assert (drift["successes"], drift["n"], drift["levels"]) == (1, 3, "1,5")
    assert _by(records, column="Joint Jitter")[0]["status"] == rb.NOT_EVALUATED
    assert _by(records, column="FOV Change")[0]["successes"] == 1
    assert drift["paper_row"] == "OpenVLA-OFT+"
    levels = _by(rb.breakdown_levels(tmp_path), variant="base_oft", column="Joint Drift")
    assert [(r["level"], r["successes"], r["n"]) for r in levels] == [(1, 1, 2), (5, 0, 1)]


def test_failure_shares_count_each_outcome_and_sum_to_one(tmp_path) -> None:
    _rows(
        tmp_path,
        "progal",
        0,
        [
            ("camera/fov:5", "goal", 5, [S, G, G, "clarify"]),
            ("light/intensity:5", "goal", 5, ["grasp_fail"]),
        ],
    )
    _rollout(tmp_path, "progal", 0, "spatial", [S, S, F])
    records = _by(rb.failure_modes(tmp_path), variant="progal")
    perturbed = {r["column"]: r for r in _by(records, episodes="perturbations")}
    assert perturbed["Grounding Fail"]["successes"] == 2 and perturbed["Clarify"]["successes"] == 1
    assert sum(r["rate"] for r in perturbed.values()) == pytest.approx(1.0)
    nominal = {r["column"]: r for r in _by(records, episodes="nominal")}
    assert (
        nominal["Success Rate"]["rate"] == pytest.approx(2 / 3)
        and nominal["Planning Fail"]["n"] == 3
    )
    by_dim = _by(
        rb.failure_modes(tmp_path, by_dimension=True), variant="progal", column="Grasp Fail"
    )
    assert {r["dimension"]: r["successes"] for r in by_dim if r["n"]} == {"camera": 0, "light": 1}
    # the paper's w/o L_GAC row is compared although the perturbation plan does not run it
    no_gac = _by(rb.failure_modes(tmp_path), variant="no_gac")
    assert no_gac and {r["status"] for r in no_gac} == {rb.NOT_EVALUATED}
    assert no_gac[0]["paper_row"] == "ProGAL (w/o L_GAC)"


def test_suites_split_the_rows_by_suite_with_nominal_beside(tmp_path) -> None:
    _rows(
        tmp_path,
        "progal",
        0,
        [("camera/fov:5", "goal", 5, [S, F]), ("camera/viewpoint:5", "long", 5, [F])],
    )
    _rollout(tmp_path, "progal", 0, "goal", [S])
    records = _by(rb.suites(tmp_path), variant="progal", column="Camera")
    assert {r["suite"]: r["n"] for r in records} == {
        "spatial": 0,
        "object": 0,
        "goal": 2,
        "long": 1,
    }
    nominal = _by(rb.suites(tmp_path), variant="progal", column=rb.NOMINAL_COLUMN, suite="goal")
    assert nominal[0]["rate"] == 1.0


def test_table_json_check_says_when_the_summary_is_stale(tmp_path) -> None:
    rows = _rows(tmp_path, "progal", 0, [("camera/fov:5", "goal", 5, [S, F])])
    assert rb.table_json_check(tmp_path, "progal") == "no table.json"
    table = rb.row_dir(tmp_path, "progal") / "table.json"
    table.write_text(json.dumps(summarise(rows)))
    assert rb.table_json_check(tmp_path, "progal") == "table.json matches the rows"
    _rows(tmp_path, "progal", 0, [("camera/fov:5", "goal", 5, [S, S])])  # rows replaced
    assert rb.table_json_check(tmp_path, "progal") == "table.json differs from the rows"
    assert rb.table_json_check(tmp_path, "base_vla") == rb.NOT_EVALUATED


def test_wide_table_puts_the_papers_rows_beside_ours_as_printed(tmp_path) -> None:
    records = rb.robustness(tmp_path)
    table = rb.wide(records, (*R.LIBERO_COLUMNS, R.LIBERO_TOTAL), reported_table=R.LIBERO)
    reported = [r for r in table if r["row"] == rb.REPORTED]
    assert [r["paper row"] for r in reported] == R.rows(R.LIBERO)
    ours = next(r for r in reported if r["paper row"] == R.OURS_LIBERO)
    assert ours["Robot"] == R.cell(R.LIBERO, R.OURS_LIBERO, "Robot").printed


def test_the_column_maps_agree_with_the_registry_and_the_papers_tables() -> None:
    from progal.envs.perturbations.registry import DIMENSIONS, PERTURBATIONS
    from progal.envs.tasks import OUTCOMES

    assert tuple(rb.COLUMN_OF_DIMENSION) == DIMENSIONS
    assert tuple(rb.COLUMN_OF_DIMENSION.values()) == R.LIBERO_COLUMNS
    assert tuple(rb.BREAKDOWN_SUBS) == R.BREAKDOWN_COLUMNS
    for column, sub in rb.BREAKDOWN_SUBS.items():
        assert sub in PERTURBATIONS
        parent = rb.COLUMN_OF_DIMENSION[sub.split("/")[0]]
        assert parent == R.BREAKDOWN_PARENT[column]
    assert set(OUTCOMES) <= set(rb.OUTCOME_COLUMNS)
    assert set(R.FAILURE_COLUMNS) <= set(rb.OUTCOME_COLUMNS.values())
    for table, names in rb.PAPER_ROWS.items():
        assert set(names.values()) <= set(R.rows(table))


def test_the_recalibrated_camera_mode_is_its_own_column_and_in_no_total(tmp_path) -> None:
    """``progal eval --recalibrated`` rows (eval/perturbations_recalibrated) fill the labelled
    Camera (recalibrated) column of the GSM-reading variants; the totals and the Camera column
    stay the nominal-calibration rows'; a baseline, which reads no calibration, is not
    applicable."""
    _rows(
        tmp_path,
        "progal",
        0,
        [("camera/viewpoint:5", "spatial", 5, [F, F]), ("robot/drift:5", "long", 5, [S])],
    )
    folder = rb.row_dir(tmp_path, "progal", benchmark=rb.RECALIBRATED)
    folder.mkdir(parents=True)
    row = {
        "seed": 0,
        "perturbation": "camera/viewpoint:5",
        "dimension": "camera",
        "sub": "viewpoint",
        "level": 5,
        "suite": "spatial",
    }
    recal = [{**row, "key": f"k{i}", "episode": i, "success": True, "outcome": S} for i in range(3)]
    (folder / "seed0.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recal))
    records = rb.robustness(tmp_path)
    mine = _by(records, variant="progal", column=rb.RECALIBRATED_COLUMN)[0]
    assert (mine["successes"], mine["n"], mine["status"]) == (3, 3, rb.EVALUATED)
    assert _by(records, variant="progal", column="Camera")[0]["successes"] == 0
    assert _by(records, variant="progal", column=R.LIBERO_TOTAL)[0]["n"] == 3  # 2 + 1, not 6
    assert (
        _by(records, variant="base_oft", column=rb.RECALIBRATED_COLUMN)[0]["status"]
        == rb.NOT_APPLICABLE
    )
    assert (
        _by(records, variant="progal_oracle", column=rb.RECALIBRATED_COLUMN)[0]["status"]
        == rb.NOT_EVALUATED
    )
