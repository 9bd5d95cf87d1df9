"""The seed protocol: no training, sweep or selection path can read the evaluation block."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import torch

from progal.models.baselines import from_bins, to_bins
from progal.seeds import (
    BLOCK,
    EVAL_SEED_BASE,
    RETIRED_SEED_BASE,
    VALIDATION_SEED_BASE,
    SeedBlockError,
    block_of,
    check_scene_seeds,
    split_base,
)

SRC = Path(__file__).resolve().parents[1] / "src" / "progal"
#: The only modules that may name the evaluation block: where it is defined, the rollout loop
#: that checks it, and the command that the workflow's final rollouts run.
MAY_NAME_EVAL = {"seeds.py", "evaluation/rollout.py"}


def test_blocks_are_disjoint_and_named() -> None:
    assert block_of(0) == "demos" and block_of(BLOCK - 1) == "demos"
    assert block_of(RETIRED_SEED_BASE) == "retired"
    assert block_of(VALIDATION_SEED_BASE + 5) == "validation"
    assert block_of(EVAL_SEED_BASE + 5) == "evaluation"
    assert split_base("validation") == VALIDATION_SEED_BASE


def test_the_evaluation_block_needs_the_final_flag_and_the_retired_one_is_refused() -> None:
    check_scene_seeds([EVAL_SEED_BASE], "evaluation", final=True)
    with pytest.raises(SeedBlockError, match="only the final evaluation"):
        check_scene_seeds([EVAL_SEED_BASE], "evaluation")
    with pytest.raises(SeedBlockError, match="retired"):
        check_scene_seeds([RETIRED_SEED_BASE + 3], "retired")
    with pytest.raises(SeedBlockError, match="validation block only"):
        check_scene_seeds([VALIDATION_SEED_BASE, EVAL_SEED_BASE], "validation")


def test_demos_refuse_evaluation_seeds(tmp_path) -> None:
    from progal.envs.demos import collect_demos

    with pytest.raises(SeedBlockError):
        collect_demos("object", 1, tmp_path, seed_offset=EVAL_SEED_BASE, progress=False)
    assert not (tmp_path / "object").exists()


def test_rollouts_default_to_validation_and_refuse_evaluation_without_final() -> None:
    from progal.evaluation.rollout import evaluate

    with pytest.raises(SeedBlockError):
        evaluate(None, "object", 1, seed_base=EVAL_SEED_BASE)
    import inspect

    assert inspect.signature(evaluate).parameters["seed_base"].default == VALIDATION_SEED_BASE


def _names_in(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    names |= {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names}
    names |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    return names


def test_no_training_sweep_or_selection_module_names_the_evaluation_block() -> None:
    """Statically: only the seed module and the rollout loop name EVAL_SEED_BASE; a final
    rollout reaches it only through ``split="evaluation"``, which only the ``rollout``
    command's flag sets (the workflow's final rule passes it)."""
    offenders = []
    for path in SRC.rglob("*.py"):
        rel = str(path.relative_to(SRC))
        if rel in MAY_NAME_EVAL:
            continue
        text = path.read_text()
        if "EVAL_SEED_BASE" in _names_in(path) or "3_000_000" in text:
            offenders.append(rel)
        if rel.startswith("training/") and rel != "training/commands.py":
            assert '"evaluation"' not in text, f"{rel} asks for the evaluation split"
    assert not offenders, f"modules naming the evaluation block: {offenders}"


def test_zero_is_an_exact_action_bin() -> None:
    a = torch.tensor([-1.0, -0.5, 0.0, 0.25, 1.0])
    bins = to_bins(a)
    assert bins.min() >= 0 and bins.max() <= 255
    assert from_bins(to_bins(torch.zeros(7))).abs().max() == 0
    assert (from_bins(bins) - a).abs().max() <= 1 / 128 + 1e-6
