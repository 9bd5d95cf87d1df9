"""``progal bench``: the real measurement paths at the smallest settings, and their rows."""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import pytest
import torch

from progal.evaluation.bench import MODELS, TRAINED, synthetic_rows
from progal.models.configuration import variant_config
from progal.models.modeling import make_policy

#: Every (group, metric) a bench document has (the per-model rows: the components of the
#: agent's own timing, then the stack and its amortised overhead).
EXPECTED = {
    *(
        ("env", m)
        for m in (
            "state_step",
            "physics",
            "render",
            "transfer",
            "observe",
            "rendered_step",
            "env_build",
        )
    ),
    *(("progal", m) for m in ("detector", "gsm", "saca", "pi_fast", "n_entities")),
    *((b, m) for b in ("base_vla", "base_oft") for m in ("backbone", "policy")),
    *((m, k) for m in MODELS for k in ("stack", "steps_per_frame", "amortised_overhead")),
    *(("train", m) for m in TRAINED),
    ("eval", "workers_1"),
    ("eval", "workers_2"),
    ("eval", "episode"),
    ("demos", "episode"),
    ("memory", "peak_rss"),
}


@pytest.fixture(scope="module")
def bench(tmp_path_factory) -> tuple[dict, list[dict], Path]:
    """One quick bench of the smoke profile, as the command line runs it (--json)."""
    from progal.cli import main

    out = tmp_path_factory.mktemp("bench") / "bench.json"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(["bench", "--profile", "smoke", "--quick", "--json", "--out", str(out)])
    assert code == 0
    return json.loads(out.read_text()), json.loads(stdout.getvalue()), out


@pytest.mark.render
@pytest.mark.slow
def test_bench_rows_are_complete_typed_and_positive(bench) -> None:
    doc, printed, _ = bench
    assert printed == doc["rows"]  # --json prints the document's rows
    assert {(r["group"], r["metric"]) for r in doc["rows"]} == EXPECTED
    assert len(doc["rows"]) == len(EXPECTED)  # no row twice
    for r in doc["rows"]:
        assert set(r) == {"group", "metric", "value", "unit", "n", "threads", "load_1min", "note"}
        for key in ("value", "n", "threads"):
            assert isinstance(r[key], int | float) and not isinstance(r[key], bool), r
            assert math.isfinite(r[key]) and r[key] > 0, r
        assert math.isfinite(r["load_1min"]) and r["load_1min"] >= 0, r
    value = {(r["group"], r["metric"]): r["value"] for r in doc["rows"]}
    rendered = value["env", "rendered_step"]
    for m in MODELS:
        expected = value[m, "stack"] / value[m, "steps_per_frame"] / rendered
        assert value[m, "amortised_overhead"] == pytest.approx(expected)
    assert value["progal", "steps_per_frame"] == variant_config("progal").chunk
    assert value["base_vla", "steps_per_frame"] == 1


@pytest.mark.render
@pytest.mark.slow
def test_bench_document_records_machine_load_weights_and_commit(bench) -> None:
    doc, _, out = bench
    assert doc["profile"] == "smoke" and doc["quick"] is True
    assert len(doc["commit"]) == 40 and isinstance(doc["dirty"], bool)
    assert doc["config"]["name"] == "smoke" and doc["resolution"] == 64
    assert doc["cpus"] >= 1 and doc["threads"]["torch_at_start"] >= 1
    assert len(doc["load_average"]["start"]) == 3 and len(doc["load_average"]["end"]) == 3
    assert isinstance(doc["loaded"], bool) and (doc["warning"] is None) == (not doc["loaded"])
    assert set(doc["weights"]) == {"backbone", *MODELS}
    for weights in doc["weights"].values():  # untrained, or a checkpoint of the profile
        assert weights == "untrained" or weights.startswith("results/smoke/")
    assert not list(out.parent.glob(".*.part"))  # written atomically


@pytest.mark.parametrize(
    "name",
    # base_oft's one step on image tokens takes about 7 s on the two-core CPU
    [pytest.param(n, marks=pytest.mark.slow) if n == "base_oft" else n for n in TRAINED]
    + ["base_vla"],
)
def test_synthetic_rows_train_the_policies(name: str) -> None:
    """The training rows have the keys and shapes each policy reads: one step runs."""
    cfg = variant_config(name)
    rows = synthetic_rows(cfg, 4, n_entities=3)
    policy = make_policy(cfg)
    if hasattr(policy, "set_instructions"):
        policy.set_instructions(["put the red mug on the blue plate"])
    loss, _ = policy(rows)
    loss.backward()
    assert torch.isfinite(loss)
    if "entity_mask" in rows:
        assert rows["entity_mask"].sum(-1).tolist() == [3] * 4
    if "positive" in rows:
        assert int(rows["positive"].max()) < 3
