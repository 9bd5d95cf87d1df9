"""pi_slow contracts: fixed instructions -> fixed templates; unknown words are named."""

from __future__ import annotations

import pytest

from progal.planning.heldout import heldout_accuracy, heldout_instructions
from progal.planning.planner import default_planner, instruction_embedding

CASES = {
    "pick up the red block": ["grasp_red_block"],
    "grasp the small green cube": ["grasp_small_green_block"],
    "pick up the crimson cup": ["grasp_red_mug"],
    "pick up the block left of the green mug": ["grasp_block_left_of_green_mug"],
    "grasp the large ball behind the blue bottle": ["grasp_large_fruit_behind_blue_bottle"],
    "put the red block on the blue plate": ["grasp_red_block", "place_on_blue_plate"],
    "place the yellow fruit on the green plate and then put the blue mug on the red plate": [
        "grasp_yellow_fruit",
        "place_on_green_plate",
        "grasp_blue_mug",
        "place_on_red_plate",
    ],
    "pick up the green bottle and put it on the yellow plate": [
        "grasp_green_bottle",
        "place_on_yellow_plate",
    ],
    "grab the tiny water bottle": ["grasp_small_bottle"],
}


@pytest.mark.parametrize("text", sorted(CASES))
def test_fixed_instructions(text: str) -> None:
    result = default_planner().plan(text)
    assert result.ok, result.to_json()
    assert result.templates == CASES[text]


@pytest.mark.parametrize(
    ("text", "word"),
    [("pick up the red zxqv", "zxqv"), ("pick up the purple block", "purple")],
)
def test_unknown_word_is_unresolved_and_named(text: str, word: str) -> None:
    result = default_planner().plan(text)
    assert not result.ok
    assert result.to_json() == {"status": "unresolved", "words": [word], "reason": ""}


def test_structural_errors_are_reported() -> None:
    assert "receptacle" in default_planner().plan("put the red block on the blue mug").reason
    assert not default_planner().plan("").ok


def test_heldout_set_is_seeded_and_scored() -> None:
    a, b = heldout_instructions(3, seed=1), heldout_instructions(3, seed=1)
    assert a == b and len(a) == 12
    rows = heldout_accuracy(default_planner().plan, n_per_form=3, seed=1)
    assert rows[-1]["form"] == "all" and rows[-1]["n"] == 12
    for r in rows:
        assert r["accuracy"] + r["unresolved"] + r["wrong"] == pytest.approx(1.0)


def test_instruction_embedding_for_no_slow() -> None:
    e = instruction_embedding("pick up the red block")
    assert e.shape == (384,)
