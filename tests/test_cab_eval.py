"""CAB evaluation: rows from the real scenes, gates fitted on val, the labelled gate rows."""

from __future__ import annotations

import numpy as np
import pytest

from progal.config import ConfigError
from progal.evaluation.cab_eval import cab_items, cab_table, gated_scores
from progal.utils.lock import LOCK_NAME


def _rows(entropy, ambiguous, refused=None, correct=None) -> list[dict]:
    n = len(entropy)
    refused = refused or [False] * n
    correct = correct or [int(not a) for a in ambiguous]
    return [
        {
            "entropy": e,
            "margin": 1.0 - e,
            "n_entities": 5,
            "n_matches": 2 if a else 1,
            "ambiguous": a,
            "planner_refused": r,
            "correct": c,
        }
        for e, a, r, c in zip(entropy, ambiguous, refused, correct, strict=True)
    ]


def test_gates_fit_on_val_and_refusals_score_most_ambiguous() -> None:
    val = _rows([0.1, 0.2, 0.9, 1.0], [False, False, True, True])
    test = _rows([0.15, 0.95, 0.0], [False, True, True], refused=[False, False, True])
    score, thr = gated_scores("entropy", val, test)
    assert 0.2 < thr <= 0.9 and score[2] > score[1] > score[0]
    prob, half = gated_scores("calibrated", val, test)
    assert half == 0.5 and prob[2] == 1.0 and prob[0] < 0.5 < prob[1]
    table = cab_table("entropy", val, test)
    assert table["auroc"] == 1.0 and table["clar_at_ambig"] == 1.0 and table["unambig_sr"] == 1.0
    assert table["planner_refusals"] == 1 and table["planner_refusals_ambiguous"] == 1
    with pytest.raises(ConfigError, match="one class"):
        gated_scores("entropy", val[:2], test)


def test_cab_splits_and_the_test_split_needs_final() -> None:
    from progal.evaluation.cab_eval import evaluate_cab

    val = cab_items("val")
    assert len(val) == 8 * 50 and {i["ambiguous"] for _, i in val} == {True, False}
    with pytest.raises(ConfigError, match="read once"):
        evaluate_cab(object(), "test")


@pytest.mark.render
def test_a_real_cab_row(tiny_backbone) -> None:
    """The real scene and agent path (untrained oracle-perception policy, no rollout)."""
    from progal.evaluation.agents import make_agent
    from progal.evaluation.cab_eval import cab_row
    from progal.evaluation.rollout import make_eval_env
    from progal.models.configuration import variant_config
    from progal.models.modeling import make_policy

    agent = make_agent(
        make_policy(variant_config("progal_oracle")), "progal_oracle", backbone=tiny_backbone
    )
    scene, item = next((s, i) for s, i in cab_items("val") if i["ambiguous"])
    env = make_eval_env("object", 64)
    try:
        row = cab_row(env, agent, scene, item, rollout=False, seed=0)
    finally:
        env.close()
    assert row["ambiguous"] and row["correct"] == 0 and row["pick"] is None
    assert (row["n_entities"] >= 3 and np.isfinite(row["entropy"])) or row["planner_refused"]


def test_a_limited_split_keeps_both_classes() -> None:
    """A few CAB instructions (the smoke profile's) still give the gate both classes."""
    from progal.evaluation.cab_eval import cab_items, limited

    items = cab_items("val")
    for n in (2, 3, 7):
        picked = limited(items, n)
        assert len(picked) == n
        assert {bool(i["ambiguous"]) for _, i in picked} == {False, True}
        assert [items.index(p) for p in picked] == sorted(items.index(p) for p in picked)
    assert len(limited(items, 10_000)) == len(items)


class ScoredExpert:
    """A reader's policy for CAB through the protocol: the scripted expert (privileged) with a
    made-up ambiguity score, the number of scene objects of the intended object's category."""

    privileged = True

    def reset(self, instruction: str, camera: dict, env=None) -> None:
        from progal.evaluation.protocol import ExpertPolicy

        self.expert = ExpertPolicy()
        self.expert.reset(instruction, camera, env=env)
        spec = env.unwrapped.episode
        intended = spec.objects[spec.targets[0]].spec.category
        self.count = sum(o.spec.category == intended for o in spec.objects)

    def act(self, obs: dict):
        return self.expert.act(obs)

    def ambiguity(self) -> float:
        return float(self.count)


@pytest.fixture
def uncapped_smoke(tmp_path):
    """The smoke profile without its episode cap (the expert needs the suite's own limit)."""
    import yaml

    from progal.config import REPO_ROOT

    profile = yaml.safe_load((REPO_ROOT / "configs" / "smoke.yaml").read_text())
    profile["eval"]["max_steps"] = 0
    profile["name"] = "smoke-uncapped"
    (tmp_path / "smoke.yaml").write_text(yaml.safe_dump(profile))
    return tmp_path / "smoke.yaml"


@pytest.mark.render
@pytest.mark.slow  # four CAB scenes, two expert picks (2 s here)
def test_a_readers_policy_through_progal_eval_benchmark_cab(tmp_path, capsys, uncapped_smoke):
    """``progal eval --benchmark cab --policy``: the rows of CAB's val split through the
    protocol, the unambiguous ones picked by the expert, and the ``policy_score`` gate row;
    a policy without ``ambiguity()`` is refused with one line."""
    import json

    from progal.cli import main

    base = ["eval", "--benchmark", "cab", "--profile", str(uncapped_smoke)]
    out = tmp_path / "cab"
    args = [*base, "--instructions", "4", "--out", str(out), "--json"]
    assert main([*args, "--policy", "test_cab_eval:ScoredExpert"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert [t["gate"] for t in table] == ["policy_score"] and table[0]["n"] == 4
    doc = json.loads((out / "seed0_val.json").read_text())
    assert doc["privileged"] is True and len(doc["rows"]) == 4
    unambiguous = [r for r in doc["rows"] if not r["ambiguous"]]
    assert len(unambiguous) == 2 and all(r["pick"] == "correct" for r in unambiguous)
    assert not (out / "seed0_test.json").exists()  # the test split needs --split evaluation
    written = sorted(p.name for p in out.iterdir() if p.name != LOCK_NAME)  # the folder's lock
    assert written == ["seed0_metrics.json", "seed0_val.json"]
    expert = "progal.evaluation.protocol:ExpertPolicy"
    assert main([*base, "--policy", expert, "--out", str(tmp_path / "x")]) == 2
    assert "ambiguity()" in capsys.readouterr().err and not (tmp_path / "x").exists()


@pytest.mark.render
@pytest.mark.slow  # eight CAB instructions, four expert picks (7 s here)
def test_an_interrupted_cab_run_resumes_and_says_where(
    tmp_path, monkeypatch, capsys, uncapped_smoke
) -> None:
    """A run killed after two of four instructions keeps their rows in its log; the rerun runs
    only the other two, in a fresh env, names the first of them in ``resumed_at`` (a fresh env
    is not the history of an unbroken run) and removes the log once the run is whole."""
    import json

    from progal.cli import main
    from progal.evaluation import cab_eval

    def run(out):
        args = ["eval", "--benchmark", "cab", "--profile", str(uncapped_smoke)]
        policy = ["--policy", "test_cab_eval:ScoredExpert", "--instructions", "4"]
        return main([*args, *policy, "--out", str(out)])

    assert run(tmp_path / "whole") == 0
    whole = json.loads((tmp_path / "whole" / "seed0_val.json").read_text())
    assert "resumed_at" not in whole
    real, calls = cab_eval.cab_row, []

    def killed_after_two(*args, **kwargs):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(args[3]["id"])
        return real(*args, **kwargs)

    monkeypatch.setattr(cab_eval, "cab_row", killed_after_two)
    out = tmp_path / "resumed"
    assert run(out) == 130  # Ctrl-C: one line, exit 130, the finished rows kept
    log = out / "seed0_val.rows.jsonl"
    logged = [json.loads(line) for line in log.read_text().splitlines()]
    assert [r["id"] for r in logged] == calls and not (out / "seed0_val.json").exists()
    assert logged[0]["policy"] == "test_cab_eval.ScoredExpert" and logged[0]["rollout"] is True

    rerun = []

    def counted(*args, **kwargs):
        rerun.append(args[3]["id"])
        return real(*args, **kwargs)

    monkeypatch.setattr(cab_eval, "cab_row", counted)
    capsys.readouterr()
    assert run(out) == 0
    ids = [r["id"] for r in whole["rows"]]
    assert calls + rerun == ids
    doc = json.loads((out / "seed0_val.json").read_text())
    assert doc["resumed_at"] == rerun[:1] and f"fresh env at {rerun[0]}" in capsys.readouterr().err
    assert [r["id"] for r in doc["rows"]] == ids and doc["rows"][:2] == whole["rows"][:2]
    assert (out / "seed0_metrics.json").exists()
    assert not log.exists() and not log.with_suffix(".timing.jsonl").exists()

    other = tmp_path / "other"  # a log of other settings is refused, never pooled
    other.mkdir()
    (other / "seed0_val.rows.jsonl").write_text(log_line(logged[0], rollout=False))
    capsys.readouterr()
    assert run(other) == 2 and "rollout=False, not True" in capsys.readouterr().err


def log_line(row: dict, **changed) -> str:
    import json

    return json.dumps({**row, **changed}) + "\n"


def test_gate_scores_keep_twelve_significant_digits_so_ties_do_not_hang_on_the_machine() -> None:
    """Probabilities one ulp apart near 1 (what BLAS kernels of two machines give for the same
    rows) are one tie group; small entropies an order of magnitude apart stay ordered."""
    from progal.evaluation.cab_eval import significant

    near_one = np.array([1 - 2**-52, 1 - 2**-53, 1.0])
    assert len(set(significant(near_one))) == 1
    assert list(significant([1e-14, 1e-13, 0.0])) == [1e-14, 1e-13, 0.0]
    val = _rows([0.1, 0.2, 0.9, 1.0], [False, False, True, True])
    test = _rows([0.3, 0.3 + 1e-16, 0.3 - 1e-16], [False, True, True])
    score, _ = gated_scores("entropy", val, test)
    assert score[0] == score[1] == score[2]


def test_rescore_recomputes_the_metrics_file_from_the_rows(tmp_path) -> None:
    import json

    from progal.evaluation.cab_eval import rescore

    val = _rows([0.1, 0.2, 0.9, 1.0], [False, False, True, True])
    test = _rows([0.15, 0.95, 0.0], [False, True, True], refused=[False, False, True])
    ident = {"policy": "progal", "checkpoint_sha256": "ab", "config_hash": "cd"}
    (tmp_path / "seed0_val.json").write_text(json.dumps({**ident, "rows": val}))
    (tmp_path / "seed0_test.json").write_text(json.dumps({**ident, "rows": test}))
    doc = rescore(tmp_path, 0, "progal")
    assert {k: v for k, v in doc.items() if k != "table"} == ident
    assert [t["gate"] for t in doc["table"]] == ["calibrated", "entropy", "calibrated_gamma"]
    want = cab_table("entropy", val, test)
    assert doc["table"][1] == {**want, "scored_on": "test"}
    with pytest.raises(ConfigError, match="run progal cab-eval"):
        rescore(tmp_path, 1, "progal")
