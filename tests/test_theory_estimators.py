"""The theory package: MI estimators against known truths, and Thm. 1 on synthetic data."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from progal.theory import estimators as est
from progal.theory.infonce import check_bound
from progal.theory.validation import (
    binary_gaussian_mixture_mi,
    estimators,
    gaussian_mi,
    interval_coverage,
    symmetric_channel_mi,
    validate,
)

NON_PERM = [s.name for s in estimators() if s.name != "permutation"]


@pytest.fixture(scope="module")
def rows():
    return validate(ns=(500, 2000), replicates=12, seed=0, only=NON_PERM)


def test_closed_forms():
    assert gaussian_mi(0.0) == 0.0
    assert gaussian_mi(0.6) == pytest.approx(-0.5 * math.log(0.64))
    assert symmetric_channel_mi(2, 0.0) == pytest.approx(math.log(2))
    assert symmetric_channel_mi(4, 0.75) == pytest.approx(0.0, abs=1e-12)  # uniform output
    assert binary_gaussian_mixture_mi(0.0) == pytest.approx(0.0, abs=1e-9)
    assert binary_gaussian_mixture_mi(6.0) == pytest.approx(math.log(2), abs=1e-6)
    # Monte Carlo check of the quadrature: E[log p(y|x) / p(y)]
    rng = np.random.default_rng(1)
    x = rng.integers(0, 2, 200_000)
    y = (2 * x - 1) + rng.standard_normal(len(x))

    def logp(m: float) -> np.ndarray:
        return -0.5 * (y - m) ** 2

    mc = np.mean(np.where(x == 1, logp(1), logp(-1)) - np.logaddexp(logp(1), logp(-1)))
    assert binary_gaussian_mixture_mi(1.0) == pytest.approx(mc + math.log(2), abs=0.01)


def test_plugin_matches_sklearn_and_g_statistic():
    from sklearn.metrics import mutual_info_score

    rng = np.random.default_rng(0)
    x = rng.integers(0, 4, 500)
    y = np.where(rng.random(500) < 0.7, x, rng.integers(0, 4, 500))
    raw = est.plugin_mi(x, y, miller_madow=False)
    assert raw == pytest.approx(mutual_info_score(x, y))
    assert est.g_test(x, y).statistic == pytest.approx(2 * 500 * raw)
    z = rng.integers(0, 3, 500)
    g = est.g_test(x, y, z)
    assert g.statistic == pytest.approx(2 * 500 * est.plugin_cmi(x, y, z, miller_madow=False))
    assert g.dof == 3 * 9


def test_miller_madow_removes_first_order_bias():
    rng = np.random.default_rng(0)
    raw, mm = [], []
    for _ in range(40):
        x, y = rng.integers(0, 4, 500), rng.integers(0, 4, 500)
        raw.append(est.plugin_mi(x, y, miller_madow=False))
        mm.append(est.plugin_mi(x, y))
    assert np.mean(raw) == pytest.approx(9 / 1000, abs=0.002)  # (K-1)^2 / 2n
    assert abs(np.mean(mm)) < 0.002


def test_every_estimator_within_tolerance(rows):
    names = {r.estimator for r in rows}
    assert names == set(NON_PERM)
    misses = [(r.estimator, r.dataset, r.n, r.bias, r.tolerance) for r in rows if not r.passes]
    assert not misses
    for r in rows:
        assert r.passes == (
            abs(r.bias) <= r.tolerance
            if not r.quantity.startswith("rejection")
            else (
                r.estimate - r.truth <= r.tolerance
                if r.truth < 1
                else 1 - r.estimate <= r.tolerance
            )
        )
        assert (r.rho is None) == (not r.dataset.startswith("gaussian"))


def test_negative_controls(rows):
    zero = [r for r in rows if r.truth == 0.0]
    assert {r.dataset for r in zero} >= {
        "gaussian rho=0",
        "independent-discrete K=4",
        "mixed mu=0",
        "mixed-cond-null mu=1",
    }
    assert all(abs(r.estimate) <= r.tolerance for r in zero)
    null = [r for r in rows if r.dataset == "ci-discrete-null"]
    assert null and all(r.passes for r in null)


@pytest.mark.slow
def test_permutation_test_size_and_power():
    perm = validate(ns=(500,), seed=0, only=["permutation"], perm_replicates=10, n_perm=49)
    by = {r.dataset: r for r in perm}
    assert by["ci-mixed-null"].passes and by["ci-mixed-null"].estimate <= 0.2
    assert by["ci-mixed-alt"].passes and by["ci-mixed-alt"].estimate >= 0.8


@pytest.mark.slow
def test_single_sample_intervals_cover_the_truth():
    cov = interval_coverage(ns=(500,), replicates=10, seed=0)
    assert len(cov) == 3
    assert all(r.passes and r.estimate >= 0.8 for r in cov)


def test_knn_intervals():
    rng = np.random.default_rng(3)
    x = rng.standard_normal(500)
    y = 0.6 * x + 0.8 * rng.standard_normal(500)
    truth = gaussian_mi(0.6)
    lo, hi = est.subsample_interval(est.ksg_mi, [x, y], n_sub=30)
    assert lo <= truth <= hi
    # the trap the half-sampling avoids: duplicated rows inflate a bootstrapped kNN estimate
    blo, _ = est.bootstrap_interval(est.ksg_mi, [x, y], n_boot=20)
    assert blo > truth + 0.2


@pytest.fixture(scope="module")
def bound_rows():
    return check_bound(ns=(2, 4, 8, 32), trials=5000, seed=0)


def test_infonce_bound_holds_with_marginal_negatives(bound_rows):
    marginal = [r for r in bound_rows if r.sampler == "marginal"]
    assert marginal and all(r.verdict == "holds" for r in marginal)
    assert all(r.bound <= r.log_n + 1e-9 for r in bound_rows)
    # saturation at log N when I(S;E) > log N
    big = [r for r in marginal if r.dataset == "gaussian I=5"]
    assert all(r.saturated and r.log_n - r.bound < 0.2 for r in big)
    # the optimal-critic bound tightens with N
    half = sorted((r for r in marginal if r.dataset == "gaussian I=0.5"), key=lambda r: r.N)
    assert [r.bound for r in half] == sorted(r.bound for r in half)


def test_infonce_bound_breaks_with_hard_negatives(bound_rows):
    def rows_for(dataset, sampler, critic):
        return {
            r.N: r
            for r in bound_rows
            if (r.dataset, r.sampler, r.critic) == (dataset, sampler, critic)
        }

    for dataset in ("gaussian I=0", "gaussian I=0.5"):
        hard = rows_for(dataset, "hard", "sampler-optimal")
        assert all(hard[n].verdict == "fails" for n in (4, 8, 32))
    scene = rows_for("ksc K=8 eps=0.2", "in-scene", "sampler-optimal")
    assert all(scene[n].verdict == "fails" for n in (8, 32))
    assert scene[32].bound == pytest.approx(0.8 * math.log(32), abs=0.05)  # (1 - eps) log N
    # with the marginal-optimal critic hard negatives only loosen the bound
    assert all(r.bound < 0 for r in rows_for("gaussian I=2", "hard", "optimal").values())


def test_determinism():
    a = validate(ns=(300,), replicates=3, seed=5, only=["ksg", "plugin-mm"])
    b = validate(ns=(300,), replicates=3, seed=5, only=["ksg", "plugin-mm"])
    c = validate(ns=(300,), replicates=3, seed=6, only=["ksg", "plugin-mm"])
    assert a == b
    assert [r.estimate for r in a] != [r.estimate for r in c]
    assert check_bound(ns=(4,), trials=500, seed=1) == check_bound(ns=(4,), trials=500, seed=1)
    rng = np.random.default_rng(0)
    lang, a_, g = rng.integers(0, 2, 200), rng.standard_normal(200), rng.integers(0, 2, 200)
    p1 = est.permutation_test(lang, a_, g, n_perm=19, seed=2)
    assert p1 == est.permutation_test(lang, a_, g, n_perm=19, seed=2)


def test_cli_prints_json(capsys):
    from progal.cli import main

    assert main(["theory", "infonce", "--json", "--n", "2", "4", "--trials", "500"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {r["N"] for r in out} == {2, 4}
    assert {"dataset", "sampler", "critic", "truth", "bound", "lo", "hi", "verdict"} <= set(out[0])
    argv = ["theory", "validate", "--json", "--n", "300", "--replicates", "2", "--seed", "1"]
    code = main([*argv, "--estimator", "plugin-mm", "ksg", "mixed-ennemi"])
    out = json.loads(capsys.readouterr().out)
    assert code in (0, 1) and out
    assert {"estimator", "dataset", "truth", "estimate", "lo", "hi", "n", "rho", "bias"} <= set(
        out[0]
    )
    assert all(r["rho"] is None for r in out if not r["dataset"].startswith("gaussian"))
