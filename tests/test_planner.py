"""pi_slow contracts: fixed instructions -> fixed templates; unknown words are named."""

from __future__ import annotations

import pytest

from progal.evaluation.planner_eval import SETS, eval_instructions, planner_accuracy
from progal.planning.colours import colour_of
from progal.planning.planner import Planner, default_planner, instruction_embedding

CASES = {
    "pick up the red block": ["grasp_red_block"],
    "grasp the small green cube": ["grasp_small_green_block"],
    "pick up the vermilion stein": ["grasp_red_mug"],
    "lift the teal carafe": ["grasp_green_bottle"],
    "set down the minuscule toby jug on the dinner plate": ["grasp_small_mug", "place_on_plate"],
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


def test_eval_sets_are_seeded_and_scored() -> None:
    a, b = eval_instructions(2, seed=1), eval_instructions(2, seed=1)
    assert a == b and len(a) == 2 * 4 * len(SETS)
    rows = planner_accuracy(default_planner().plan, n_per_form=2, seed=1)
    assert {(r["set"], r["form"]) for r in rows} >= {(s, "all") for s in SETS}
    for r in rows:
        assert r["accuracy"] + r["unresolved"] + r["wrong"] == pytest.approx(1.0)


def test_accuracy_on_generated_wordings() -> None:
    """Training wording must be exact; on the held-out words a refusal is allowed (WordNet does
    not file every one of them under our categories), a silent error almost never."""
    rows = {(r["set"], r["form"]): r for r in planner_accuracy(default_planner().plan, 5)}
    assert rows[("train", "all")]["accuracy"] == 1.0
    for s in SETS:
        assert rows[(s, "all")]["wrong"] <= 0.05, rows[(s, "all")]


@pytest.mark.parametrize(
    ("word", "colour"),
    [
        ("crimson", "red"),
        ("scarlet", "red"),
        ("navy", "blue"),
        ("azure", "blue"),
        ("emerald", "green"),
        ("lime", "green"),
        ("golden", "yellow"),
        ("amber", "yellow"),
        ("navy blue", "blue"),
        ("reddish", "red"),
        ("orange", None),
        ("purple", None),
        ("cyan", None),
        ("white", None),
        ("grey", None),
        ("black", None),
        ("spoon", None),
    ],
)
def test_colour_knowledge(word: str, colour: str | None) -> None:
    reading = colour_of(word)
    assert reading.colour == colour, reading
    if colour is None and word != "spoon":
        assert reading.entry is not None and reading.reason


@pytest.mark.parametrize(
    ("text", "template"),
    [
        ("pick up the block on the right side of the mug", "grasp_block_right_of_mug"),
        ("pick up the block at the left of the mug", "grasp_block_left_of_mug"),
        ("pick up the mug nearer to the camera than the bottle", "grasp_mug_in_front_of_bottle"),
        ("pick up the mug farther from the camera than the bottle", "grasp_mug_behind_bottle"),
        ("pick up the ball at the rear of the cube", "grasp_fruit_behind_block"),
        ("pick up the ball on the forepart of the cube", "grasp_fruit_in_front_of_block"),
        ("pick up the ball to the right of the cobalt blue mug", "grasp_fruit_right_of_blue_mug"),
    ],
)
def test_relation_keywords(text: str, template: str) -> None:
    result = default_planner().plan(text)
    assert result.templates == [template], result.to_json()


def test_framing_and_context_sentences_are_ignored_not_read() -> None:
    text = "It might rain later. Find the red cube. Finally, put the red cube on the blue plate."
    result = default_planner().plan(text)
    assert result.templates == ["grasp_red_block", "place_on_blue_plate"]
    assert "Find the red cube" in result.ignored
    # a failed sentence with a training verb is a failed command, never dropped
    bad = default_planner().plan("Pick up the red cube. Put it on the purple plate.")
    assert not bad.ok and bad.unresolved == ("purple",)


@pytest.mark.parametrize(
    ("text", "word"),
    [
        ("pick up the spoon", "spoon"),  # MiniLM put it at 0.673 from mug; WordNet: cutlery
        ("pick up the tumbler", "tumbler"),  # a glass, no mug
        ("pick up the step", "step"),  # only a rare sense is filed under block
    ],
)
def test_nouns_outside_our_categories_are_refused(text: str, word: str) -> None:
    result = default_planner().plan(text)
    assert not result.ok and word in result.unresolved, result.to_json()


def test_wordnet_knowledge_per_slot() -> None:
    from progal.planning.lexical import category_of, direction_of, size_of, verb_of

    assert category_of("carafe").value == "bottle" and category_of("beer mug").value == "mug"
    assert category_of("dinner plate").value == "plate"
    assert size_of("minuscule").value == "small" and size_of("bigger").value == "large"
    assert verb_of("lay").value == "place" and verb_of("clasp").value == "act"
    assert verb_of("zxqv").value is None
    assert direction_of("rear") == "behind" and direction_of("nearer") == "in_front_of"
    p = default_planner()
    assert p.colour("teal") == "green"  # the hue tables refuse it, WordNet files it
    assert p.colour("purple") is None


def test_no_sentence_placing_and_a_failed_command_refuses() -> None:
    """A failed sentence that names the plate is a failed command (rule 4), and a conjunction
    is never skipped, so an unparsed first clause cannot vanish."""
    p = default_planner()
    assert not p.plan("Finally, zxqv the block and put it on the plate.").ok
    assert not p.plan(
        "Find the block. Then locate the plate. Finally, put the zxqv on the plate."
    ).ok
    assert not p.plan("pick up the plate").ok


def test_planner_config_is_validated() -> None:
    from progal.config import ConfigError
    from progal.planning.planner import PlannerConfig

    with pytest.raises(ConfigError, match="absorb"):
        Planner(PlannerConfig(absorb=1.5))


def test_instruction_embedding_for_no_slow() -> None:
    e = instruction_embedding("pick up the red block")
    assert e.shape == (384,)
