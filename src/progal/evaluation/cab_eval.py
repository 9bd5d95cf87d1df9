"""The Custom Ambiguity Benchmark, evaluated: one row per instruction, then every CAB metric.

Per instruction of a CAB split (:mod:`progal.envs.cab`): the scene is built from the benchmark
file, the agent is reset with the instruction and sees the first frame; its grounding signals
on that frame are recorded (:func:`progal.evaluation.agents.frame_scores`: H_t, the attention
margin, n, |Gamma(s_t)|; Base VLA: its action-token entropy). Unambiguous instructions are
then rolled out until the first grasp (CAB scores the pick): ``correct`` when the intended
object is held and nothing else was moved.

Gates (:mod:`progal.evaluation.clarify`), each fitted on the ``val`` split and applied to
``test`` (read once, ``final=True``), each its own labelled row:

- ``calibrated`` (the ProGAL row): calibrated on SACA's signals only (H_t / log n, margin);
- ``entropy`` (the entropy_only row): a threshold on H_t alone, no calibration of probability;
- ``calibrated_gamma`` (labelled, never ProGAL's): also reads |Gamma(s_t)|, which is CAB's own
  ambiguity rule applied to the GSM;
- the baselines: a threshold on Base VLA's action-token entropy (``token_entropy``), and for
  the object-token baselines the ``calibrated`` and ``entropy`` gates on the entropy and
  margin of their action queries' attention over E_t (the analogue of H_t);
- ``policy_score``: a reader's policy through the protocol (:mod:`progal.evaluation.protocol`,
  ``progal cab-eval --policy`` or ``progal eval --benchmark cab --policy``): a threshold on its
  own ``ambiguity()`` on the first frame, fitted on val as Base VLA's is.

pi_slow refusals (a template it cannot form, e.g. "the red one and ..." names no category)
clarify whatever the gate says; they count as clarifications, score 1 (most ambiguous), and
their number is reported beside the metrics so that the share owed to the parser is visible.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from progal.config import ConfigError

CAB_SPLITS = ("val", "test")
#: Significant digits a gate's score (and its threshold) keeps: scores that differ only in
#: their last bits (calibrated probabilities within 1e-16 of 1, as many ambiguous instructions
#: get) are one tie group on every machine. Unrounded, their order was the BLAS kernel's: the
#: same rows gave AURC 0.30171 on one machine and 0.30199 on another. Significant digits, not
#: decimals: an entropy of 1e-14 against 1e-13 is an order, not noise.
SCORE_DIGITS = 12


def significant(x: Any, digits: int = SCORE_DIGITS) -> np.ndarray:
    """``x`` rounded to ``digits`` significant digits (decimal rounding, the same on every
    machine for the same value)."""
    return np.array([float(f"{v:.{digits}g}") for v in np.asarray(x, float).ravel()])


GATE_ROWS = ("calibrated", "entropy", "calibrated_gamma", "token_entropy", "policy_score")


def attends_entities(rows: list[dict] | None) -> bool:
    """Whether CAB rows carry an attention over E_t (a margin): every ProGAL row with SACA, and
    the object-token baselines' rows (their action queries' attention over the entity
    tokens); the pixel stand-ins' rows have none."""
    return bool(rows) and any(r.get("margin") is not None for r in rows)


def gates_for(variant: str, policy: bool = False, rows: list[dict] | None = None) -> list[str]:
    """The gate rows ``cab-eval`` scores for ``variant``: the SACA gates for the ProGAL
    variants; for a baseline (``base_*``) the token-entropy threshold, and where its ``rows``
    carry an attention over E_t (the object-token baselines, :func:`attends_entities`) the
    calibrated gate and the entropy threshold on that attention beside it (the analogue of
    SACA's H_t; ``calibrated_gamma`` reads the planner's |Gamma(s_t)|, which a baseline has
    not); for a reader's ``policy`` (``variant`` is then its name), the threshold on its own
    score."""
    if policy:
        return ["policy_score"]
    if variant.startswith("base_"):
        entity = ["calibrated", "entropy"] if attends_entities(rows) else []
        token = ["token_entropy"] if not rows or _has_token_entropy(rows) else []
        return [*entity, *token]
    return [g for g in GATE_ROWS if g not in ("policy_score", "token_entropy")]


def _has_token_entropy(rows: list[dict]) -> bool:
    """Rows whose policy has action tokens: an OpenVLA-style head (the object-token rows
    record ``token_entropy``; the pixel stand-ins' rows hold it as their only ``entropy``)."""
    return not attends_entities(rows) or any(r.get("token_entropy") is not None for r in rows)


def cab_items(split: str, path: Any = None) -> list[tuple[dict, dict]]:
    """(scene, instruction) pairs of a CAB split, in file order."""
    from progal.envs.cab import CAB_PATH, load_cab

    if split not in ("train", *CAB_SPLITS):
        raise ConfigError(f"CAB split {split!r}: choose one of val, test")
    data = load_cab(path or CAB_PATH)
    return [(s, i) for s in data["scenes"] if s["split"] == split for i in s["instructions"]]


def held_or_wrong(env: Any) -> bool:
    """Stop rule of a CAB rollout: the intended object is held, or another one moved."""
    u = env.unwrapped
    return u.subgoal_index >= 1 or bool(getattr(u, "_wrong_moved", False))


def cab_row(env: Any, agent: Any, scene: dict, item: dict, rollout: bool, seed: int) -> dict:
    """One instruction: first-frame signals, and the pick for an unambiguous one."""
    from progal.envs.cab import episode_spec
    from progal.evaluation.rollout import run_episode

    spec = episode_spec(scene, item)
    options = {"episode": spec}
    env.reset(seed=seed, options=options)
    agent.reset(env)
    step = agent.act(env.unwrapped.observe())
    scores = dict(getattr(agent, "last_scores", {}) or {})
    plan = getattr(agent, "plan", None)
    row = {
        "id": item["id"],
        "scene": scene["id"],
        "split": scene["split"],
        "text": item["text"],
        "ambiguous": bool(item["ambiguous"]),
        "dropped": list(item["dropped"]),
        "n_true_matches": len(item["matches"]),
        "planner_refused": bool(plan is not None and not plan.ok),
        "clarified_first_frame": bool(step.clarify),
        "score": step.entropy,
        "entropy": scores.get("entropy", step.entropy),
        "token_entropy": scores.get("token_entropy"),
        "margin": scores.get("margin"),
        "n_entities": scores.get("n_entities"),
        "n_matches": scores.get("n_matches"),
        "pick": None,
        "correct": 0,
    }
    if rollout and not item["ambiguous"] and not step.clarify:
        run_episode(env, agent, seed, options=options, until=held_or_wrong)
        u = env.unwrapped
        wrong = bool(getattr(u, "_wrong_moved", False))
        row["pick"] = "wrong" if wrong else ("correct" if u.subgoal_index >= 1 else "none")
        row["correct"] = int(row["pick"] == "correct")
    return row


def evaluate_cab(
    agent: Any,
    split: str,
    *,
    rollout: bool = True,
    final: bool = False,
    resolution: int = 128,
    limit: int | None = None,
    max_steps: int = 0,
    log: Any = None,
    identity: dict | None = None,
) -> tuple[list[dict], list[str]]:
    """The rows of every instruction of ``split`` (``test`` only with ``final=True``), and the
    ids of those that ran in a fresh env after rows recorded by an interrupted run (below;
    empty for an unbroken run). ``limit``: N instructions, evenly spaced within each class
    (unambiguous, ambiguous), half from each, so that a gate fitted on them sees both classes
    (tests, quick looks, the smoke profile); ``max_steps``: the profile's episode cap
    (:func:`progal.evaluation.rollout.make_eval_env`).

    ``log``: a row log (a path) that makes the split resumable: each instruction's row is
    appended to it as it finishes, with ``identity`` (checkpoint, config and run settings), by
    :class:`progal.evaluation.evaluator.RowFile` (whole lines, a torn last line cut off, rows of
    other settings refused), and a rerun runs only the instructions it lacks, in a fresh env.
    One env serves the whole split, and its history moves what it renders: run from the middle
    of a val split in a fresh env, 1 of 20 instructions had its first-frame H_t differ (0.00821
    against 0.00806; every pick the same; ``scripts/diagnostics/cab_env_history.py``).
    Replaying the recorded instructions to rebuild that history would cost what the
    interruption saved, so a resumed split is not byte for byte an unbroken one; it says so:
    the returned ids, which the caller writes beside the rows."""
    from progal.evaluation.evaluator import RowFile
    from progal.evaluation.rollout import make_eval_env

    if split == "test" and not final:
        raise ConfigError(
            "the CAB test split is read once, by the final evaluation: "
            "fit and develop on val, or pass final=True"
        )
    identity = identity or {}
    items = cab_items(split)
    if limit is not None:
        items = limited(items, limit)
    done = RowFile(Path(log), identity, key="id") if log is not None else None
    env, rows, resumed = None, [], []
    try:
        for s, i in items:
            if done is not None and i["id"] in done.rows:
                rows.append({k: v for k, v in done.rows[i["id"]].items() if k not in identity})
                continue
            if env is None:
                env = make_eval_env("object", resolution, max_steps=max_steps)
                if rows:
                    resumed.append(i["id"])
            start = time.perf_counter()
            rows.append(cab_row(env, agent, s, i, rollout, seed=int(s["index"])))
            if done is not None:
                done.append(rows[-1], {"wall_s": time.perf_counter() - start})
    finally:
        if env is not None:
            env.close()
    return rows, resumed


def limited(items: list, limit: int) -> list:
    """``limit`` items, evenly spaced within each class, the ambiguous ones getting the odd
    one out; the split's order is kept."""
    picked = []
    for ambiguous, share in ((False, limit // 2), (True, limit - limit // 2)):
        group = [k for k, (_, i) in enumerate(items) if bool(i["ambiguous"]) == ambiguous]
        if group and share:
            picked += group[:: max(1, len(group) // share)][:share]
    return [items[k] for k in sorted(picked)]


def gate_scores(rows: list[dict], entropy: str = "entropy"):
    """:class:`~progal.evaluation.clarify.GateScores` of rows with SACA signals; ``entropy``:
    the column the entropy slot reads (``token_entropy`` for that gate on rows recording both)."""
    from progal.evaluation.clarify import GateScores

    def col(name: str, fill: float) -> np.ndarray:
        return np.array([fill if r.get(name) is None else r[name] for r in rows], float)

    return GateScores(
        col(entropy, 0.0), col("n_entities", 2.0), col("n_matches", 0.0), col("margin", 1.0)
    )


def refused(rows: list[dict]) -> np.ndarray:
    """Per row: a pi_slow refusal, or a row without a SACA signal. It clarifies whatever the
    gate says, so every score built from the rows puts it above all the others."""
    return np.array([bool(r["planner_refused"]) or r["entropy"] is None for r in rows], bool)


def gated_scores(gate: str, val: list[dict], test: list[dict]) -> tuple[np.ndarray, float]:
    """Per test row: the gate's ambiguity score (a probability where the gate calibrates) and
    the threshold it clarifies at, both chosen on ``val``; pi_slow refusals score 1. Both
    keep :data:`SCORE_DIGITS` significant digits, so that ties do not depend on the machine."""
    from progal.evaluation.clarify import EntropyGate, make_gate

    fit_rows = [r for r, out in zip(val, refused(val), strict=True) if not out]
    y = np.array([r["ambiguous"] for r in fit_rows], int)
    if len(set(y)) < 2:
        raise ConfigError("the CAB val split gives the gate only one class: cannot fit it")
    calibrated = gate in ("calibrated", "calibrated_gamma")
    if calibrated:
        model = make_gate(gate).fit(gate_scores(fit_rows), y)
        raw, threshold = model.probability(gate_scores(test)), 0.5
    elif gate in ("entropy", "token_entropy", "policy_score"):
        key = "token_entropy" if gate == "token_entropy" and attends_entities(val) else "entropy"
        model = EntropyGate().fit(gate_scores(fit_rows, key), y)
        raw, threshold = gate_scores(test, key).entropy, float(model.threshold)
    else:
        raise ConfigError(f"unknown CAB gate {gate!r}: choose one of {GATE_ROWS}")
    top = 1.0 if calibrated else max(float(np.max(raw)), threshold) + 1.0
    score = significant(np.where(refused(test), top, raw))
    return score, float(significant([threshold])[0])


def cab_table(gate: str, val: list[dict], test: list[dict]) -> dict[str, Any]:
    """Every CAB metric of one gate row (:func:`progal.evaluation.metrics.cab_metrics`)."""
    from progal.evaluation.metrics import cab_metrics

    score, threshold = gated_scores(gate, val, test)
    y = np.array([r["ambiguous"] for r in test], int)
    correct = np.array([r["correct"] for r in test], int)
    out = cab_metrics(score, y, correct, threshold=threshold)
    out["gate"] = gate
    out["planner_refusals"] = int(sum(r["planner_refused"] for r in test))
    out["planner_refusals_ambiguous"] = int(
        sum(r["planner_refused"] and r["ambiguous"] for r in test)
    )
    return out


def rescore(folder: Any, seed: int, variant: str, policy: bool = False) -> dict[str, Any]:
    """The metrics file of one CAB evaluation recomputed from its rows on disk
    (``seed<k>_val.json`` and, when it was read, ``seed<k>_test.json``): every gate row of
    :func:`cab_table`, with the rows' identity. No scene is built and no policy runs, so a
    change in how the rows are scored (such as :data:`SCORE_DIGITS`) reaches the committed
    files without another evaluation."""
    from pathlib import Path

    from progal.utils.io import read_json

    folder = Path(folder)
    val_path, test_path = folder / f"seed{seed}_val.json", folder / f"seed{seed}_test.json"
    if not val_path.exists():
        raise ConfigError(f"{val_path} does not exist: run progal cab-eval for this seed first")
    val_doc = read_json(val_path)
    test = read_json(test_path)["rows"] if test_path.exists() else None
    identity = {k: v for k, v in val_doc.items() if k != "rows"}
    gates = gates_for(variant, policy, val_doc["rows"])
    return {**identity, "table": metrics_table(gates, val_doc["rows"], test)}


def metrics_table(gates: list[str], val: list[dict], test: list[dict] | None) -> list[dict]:
    """One :func:`cab_table` row per gate, fitted on ``val`` and scored on ``test`` (on
    ``val`` itself when the test split was not read), each saying which split it scored."""
    scored_on = "test" if test is not None else "val (the gates' own fitting split)"
    target = test if test is not None else val
    return [{**cab_table(g, val, target), "scored_on": scored_on} for g in gates]
