"""``progal metrics cab|retrieval`` against hand-computed values, and its input errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from progal.cli import main

EXAMPLE = Path(__file__).parent / "data" / "cab_scores_example.csv"

# tests/data/cab_scores_example.csv, six instructions with a tie across the classes (0.65):
#   score        0.95  0.65  0.65  0.35  0.25  0.05
#   is_ambiguous    1     1     0     1     0     0
#   correct         0     0     1     0     0     1
# - prevalence 3/6; AUROC: of the 9 (ambiguous, unambiguous) pairs 0.95 wins 3, 0.65 wins 2
#   and ties 1, 0.35 wins 2: 7.5 / 9.
# - AUPR (average precision): at 0.95 P = 1, R = 1/3; at 0.65 P = 2/3, R = 2/3; at 0.35
#   P = 3/4, R = 1: (1 + 2/3 + 3/4) / 3 = 29/36.
# - FPR@95: TPR first reaches >= 0.95 at 0.35, where 1 of 3 unambiguous (0.65) is above: 1/3.
# - ECE: predicted ambiguous when p >= 0.5 (the first three), right 1 1 0 0 1 1, confidence
#   max(p, 1 - p) = .95 .65 .65 .65 .75 .95; bins {.95, .95}: |1 - .95|, {.65 x 3}: |1/3 - .65|,
#   {.75}: |1 - .75|; (2 x .05 + 3 x .31667 + .25) / 6 = 1.3 / 6 = 21.667%.
# - Risk-coverage, least ambiguous first, loss = 1 - correct: 0.05 (0), 0.25 (1), 0.35 (1),
#   the 0.65 pair together (1, 0), 0.95 (1): coverage 1/6 2/6 3/6 5/6 1, risk 0 1/2 2/3 3/5
#   2/3; Cov@95 = 1/6; AURC = (0 + 1/2 + 2/3 + 2 x 3/5 + 2/3) / 6 = 91/180.
# - Clarify at the default 0.5 (scores are probabilities): the first three. Clar@Ambig 2/3
#   (0.95, 0.65 of 0.95, 0.65, 0.35); Unambig SR 1/3 (0.65 clarified, 0.25 acts wrongly,
#   0.05 acts rightly).
# - Total: mean(5/6, 29/36, 1 - 13/60, 1/6, 1 - 1/3, 2/3, 1/3) = 383/630.
EXPECTED = {
    "n": 6,
    "n_ambiguous": 3,
    "prevalence": 0.5,
    "auroc": 7.5 / 9,
    "aupr": 29 / 36,
    "aupr_chance": 0.5,
    "ece_percent": 130 / 6,
    "cov_at_95": 1 / 6,
    "fpr_at_95": 1 / 3,
    "aurc": 91 / 180,
    "threshold": 0.5,
    "clar_at_ambig": 2 / 3,
    "unambig_sr": 1 / 3,
    "total": 383 / 630,
}
CAB_HEADER = "score,is_ambiguous,correct\n"


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main(["metrics", *argv]) == 0
    return json.loads(capsys.readouterr().out)


def test_cab_by_hand(capsys: pytest.CaptureFixture[str]) -> None:
    out = _run(capsys, "cab", "--scores", str(EXAMPLE))
    assert list(out) == list(EXPECTED)
    assert out == pytest.approx(EXPECTED)
    assert all(type(v) in (int, float) for v in out.values())  # numbers, not strings


def test_cab_threshold_and_curve(capsys: pytest.CaptureFixture[str]) -> None:
    out = _run(capsys, "cab", "--scores", str(EXAMPLE), "--threshold", "0.3", "--curve")
    # clarify on 0.95, 0.65, 0.65, 0.35: every ambiguous one; Unambig SR unchanged (1/3)
    assert (out["threshold"], out["clar_at_ambig"], out["unambig_sr"]) == pytest.approx(
        (0.3, 1.0, 1 / 3)
    )
    assert out["total"] == pytest.approx(
        (5 / 6 + 29 / 36 + 47 / 60 + 1 / 6 + 2 / 3 + 1 + 1 / 3) / 7
    )
    curve = out["risk_coverage"]
    assert curve["coverage"] == pytest.approx([1 / 6, 2 / 6, 3 / 6, 5 / 6, 1])
    assert curve["risk"] == pytest.approx([0, 1 / 2, 2 / 3, 3 / 5, 2 / 3])


def test_cab_raw_scores_leave_ece_clarify_and_total_null(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "entropy.csv"  # the example's scores x 2 (nats, say): 1.9 > 1
    path.write_text(CAB_HEADER + "1.9,1,0\n1.3,1,0\n1.3,0,1\n0.7,1,0\n0.5,0,0\n0.1,0,1\n")
    out = _run(capsys, "cab", "--scores", str(path))
    assert out["auroc"] == pytest.approx(7.5 / 9) and out["aurc"] == pytest.approx(91 / 180)
    for key in ("ece_percent", "threshold", "clar_at_ambig", "unambig_sr", "total"):
        assert out[key] is None


def test_retrieval_npz_by_hand(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    # 16 candidates. Query 0: the target (column 0) beats all. Query 1: one negative is better;
    # a set of 8 leaves it out with probability C(14,7)/C(15,7) = 8/15, a set of 16 never.
    logits = np.zeros((2, 16))
    logits[0, 0] = 1.0
    logits[1, [0, 5]] = [1.0, 2.0]
    path = tmp_path / "logits.npz"
    np.savez(path, logits=logits, target=np.array([0, 0]))
    out = _run(capsys, "retrieval", "--logits", str(path))
    assert out == pytest.approx(
        {
            "n_queries": 2,
            "n_candidates": 16,
            "recall_at_1_n8": (1 + 8 / 15) / 2,
            "recall_at_5_n8": 1.0,
            "recall_at_1_n16": 0.5,
            "recall_at_1_n32": None,
        }
    )


def test_retrieval_csv_by_hand(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    # 8 candidates (N = 8 is every candidate). Ranks of the target: 0; 2 above it; tied with
    # one other at the top (rank 0 or 1, 1/2 each); 5 above it.
    # Recall@1 = (1 + 0 + 1/2 + 0) / 4, Recall@5 = (1 + 1 + 1 + 0) / 4.
    path = tmp_path / "logits.csv"
    path.write_text(
        "target,c0,c1,c2,c3,c4,c5,c6,c7\n"
        "0,9,1,1,1,1,1,1,1\n"
        "3,9,8,1,5,1,1,1,1\n"
        "7,1,1,1,1,1,1,4,4\n"
        "2,9,9,3,9,9,9,1,1\n"
    )
    out = _run(capsys, "retrieval", "--logits", str(path))
    assert out == {
        "n_queries": 4,
        "n_candidates": 8,
        "recall_at_1_n8": 0.375,
        "recall_at_5_n8": 0.75,
        "recall_at_1_n16": None,
        "recall_at_1_n32": None,
    }


CAB_ERRORS = {
    "missing file": (None, "no such file"),
    "empty file": ("", "empty file"),
    "header only": (CAB_HEADER, "no data rows"),
    "missing column": ("score,is_ambiguous\n0.5,1\n", "no column 'correct'"),
    "non-binary label": (CAB_HEADER + "0.9,1,0\n0.2,2,1\n", "is_ambiguous is '2', not 0 or 1"),
    "NaN score": (CAB_HEADER + "0.9,1,0\nnan,0,1\n", "line 3: score is 'nan'"),
    "text score": (CAB_HEADER + "0.9,1,0\nhigh,0,1\n", "score is 'high', not a finite"),
    "short row": (CAB_HEADER + "0.9,1,0\n0.1,0\n", "line 3 has 2 values for 3 columns"),
    "correct ambiguous": (CAB_HEADER + "0.9,1,1\n0.1,0,1\n", "correct is 1 on an ambiguous"),
    "one class": (CAB_HEADER + "0.9,1,0\n0.1,1,0\n", "all 2 instructions are ambiguous"),
}


@pytest.mark.parametrize("case", list(CAB_ERRORS))
def test_cab_errors_exit_2_with_one_line(
    case: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    text, message = CAB_ERRORS[case]
    path = tmp_path / "scores.csv"
    if text is not None:
        path.write_text(text)
    assert main(["metrics", "cab", "--scores", str(path)]) == 2
    _assert_one_line(capsys, path, message)


def test_cab_nan_threshold_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["metrics", "cab", "--scores", str(EXAMPLE), "--threshold", "nan"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--threshold nan: pass a finite number" in err


RETRIEVAL_ERRORS = {
    "missing file": ("logits.npz", None, "no such file"),
    "unknown format": ("logits.txt", "", "unknown format '.txt'"),
    "not an npz": ("logits.npz", "garbage", "not a readable .npz"),
    "missing array": ("logits.npz", {"logits": np.zeros((1, 8))}, "no array 'target'"),
    "bad shape": ("logits.npz", {"logits": np.zeros(8), "target": [0]}, "need logits of shape"),
    "NaN logit": ("logits.npz", {"logits": np.full((1, 8), np.nan), "target": [0]}, "NaN or inf"),
    "few candidates": ("logits.npz", {"logits": np.zeros((1, 4)), "target": [0]}, "4 candidates"),
    "target out of range": (
        "logits.npz",
        {"logits": np.zeros((2, 8)), "target": [0, 8]},
        "query 1: target 8 is not a candidate index",
    ),
    "csv without target": ("logits.csv", "a,b\n1,2\n", "no column 'target'"),
    "csv empty": ("logits.csv", "", "empty file"),
}


@pytest.mark.parametrize("case", list(RETRIEVAL_ERRORS))
def test_retrieval_errors_exit_2_with_one_line(
    case: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    name, content, message = RETRIEVAL_ERRORS[case]
    path = tmp_path / name
    if isinstance(content, str):
        path.write_text(content)
    elif isinstance(content, dict):
        np.savez(path, **content)
    assert main(["metrics", "retrieval", "--logits", str(path)]) == 2
    _assert_one_line(capsys, path, message)


def _assert_one_line(capsys: pytest.CaptureFixture[str], path: Path, message: str) -> None:
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1, captured.err  # one line, no traceback
    assert captured.err.startswith(f"progal metrics: error: {path}: ")
    assert message in captured.err
    assert ";" in captured.err  # the problem, then the fix
