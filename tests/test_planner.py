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


# --- The two structural rules of issue 39 (planner module docstring, rules 4 and 5). ---


def test_a_sentence_naming_only_the_plate_is_context() -> None:
    """Rule 4: "Then locate the blue plate." beside a command that places on it is context."""
    p = default_planner()
    text = "Pick up the red cube and put it on the blue plate. Then locate the blue plate."
    result = p.plan(text)
    assert result.templates == ["grasp_red_block", "place_on_blue_plate"], result.to_json()
    assert "Then locate the blue plate" in result.ignored
    # ... but not when it could be the command: no command sentence places, it names an
    # object or "it", or it reads a colour no place target of the command has
    for bad in (
        "Pick up the red cube. Then locate the blue plate.",
        "Pick up the red cube and put it on the blue plate. Then locate the mug near the plate.",
        "Pick up the red cube and put it on the blue plate. Then locate it on the plate.",
        "Pick up the red cube and put it on the blue plate. Then locate the green plate.",
    ):
        assert not p.plan(bad).ok, (bad, p.plan(bad).to_json())


def _scene(*entities):
    from progal.planning.elimination import SceneEntity

    return [SceneEntity(c, col, size, xy) for c, col, size, xy in entities]


SCENE = _scene(
    ("mug", "red", "small", (0.0, 0.0)),
    ("block", "blue", "large", (0.0, 0.10)),  # left of the red mug (+y is left)
    ("mug", "green", "large", (0.10, -0.10)),
    ("plate", "blue", "large", (-0.10, 0.0)),
    ("plate", "red", "large", (-0.10, 0.20)),
)


def test_an_unknown_noun_is_left_to_the_scene_never_guessed() -> None:
    """Rule 5: a physical noun of none of our categories leaves the sub-goal open; the planner
    alone refuses it and names it; a non-physical or unknown token stays plainly unresolved."""
    p = default_planner()
    result = p.plan("pick up the red spoon and put it on the blue plate")
    assert result.needs_scene and not result.ok and result.unresolved == ("spoon",)
    assert result.to_json()["subgoals"] == ["grasp_red_?", "place_on_blue_plate"]
    for text in ("pick up the red zxqv", "pick up the purple block", "pick up the red step"):
        assert not p.plan(text).needs_scene, text


@pytest.mark.parametrize(
    ("text", "templates"),
    [
        (
            "pick up the red spoon and put it on the blue plate",
            ["grasp_red_mug", "place_on_blue_plate"],
        ),
        ("pick up the large blue gadget", ["grasp_large_blue_block"]),
        ("pick up the spoon left of the red mug", ["grasp_block_left_of_red_mug"]),
        ("pick up the block left of the red spoon", ["grasp_block_left_of_red_mug"]),
        ("put the green mug on the red dish", ["grasp_green_mug", "place_on_red_plate"]),
    ],
)
def test_an_unknown_noun_is_closed_when_the_other_words_pick_out_one_object(
    text: str, templates: list[str]
) -> None:
    """Gamma(s_t) without the category (supplement, "Symbolic Template Resolution")."""
    result = default_planner().plan(text).bind(SCENE)
    assert result.ok and result.eliminated, result.to_json()
    assert result.templates == templates


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("pick up the spoon", "3 objects"),  # every graspable entity
        ("pick up the large spoon", "2 objects"),  # the blue block and the green mug
        ("pick up the yellow spoon", "no object"),
        ("pick up the spoon behind the blue block", "no object"),
        ("put the red mug on the large dish", "2 objects"),  # two plates
    ],
)
def test_an_unknown_noun_is_clarified_when_ambiguous_or_absent(text: str, why: str) -> None:
    result = default_planner().plan(text).bind(SCENE)
    assert not result.ok and why in result.reason, result.to_json()


def test_plan_eval_closes_open_plans_over_the_episode_scene() -> None:
    """Nouns of none of our categories in the training generator's sentences: elimination over
    the true scene is never wrong (it acts only where one object fits) and often right."""
    import dataclasses

    import numpy as np

    from progal.envs.episode import sample_episode
    from progal.envs.instructions import TRAIN_LEXICON, realise_instruction
    from progal.evaluation.planner_eval import FORMS, scene_entities

    nouns = {"block": ("gadget",), "mug": ("spoon",), "bottle": ("container",), "fruit": ("toy",)}
    lex = dataclasses.replace(TRAIN_LEXICON, categories=nouns)
    outcomes = []
    for k, suite in enumerate(FORMS):
        for i in range(8):
            spec = sample_episode(suite, i)
            text = realise_instruction(
                spec.subgoals, spec.instruction_type, np.random.default_rng([k, i]), lex
            )
            plan = default_planner().plan(text)
            assert plan.needs_scene, (text, plan.to_json())
            bound = plan.bind(scene_entities(spec))
            outcomes.append(bound.ok and tuple(bound.templates) == spec.templates)
            assert not bound.ok or outcomes[-1], (text, bound.to_json(), spec.templates)
    assert sum(outcomes) >= 8


def test_the_agent_closes_an_open_plan_over_its_gsm_entities() -> None:
    from progal.envs.vocabulary import COLOURS
    from progal.evaluation.agents import ProgalAgent
    from progal.perception.features import ENTITY_CATEGORIES, ENTITY_FEATURE_DIM, SLICES

    def node(category: str, colour: str, xy: tuple[float, float]):
        import numpy as np

        f = np.zeros(ENTITY_FEATURE_DIM, np.float32)
        f[SLICES["category"].start + ENTITY_CATEGORIES.index(category)] = 1
        f[SLICES["colour"].start + COLOURS.index(colour)] = 1
        f[SLICES["centroid"]] = (*xy, 0.03)
        return f

    import numpy as np

    feats = np.stack(
        [
            node("mug", "red", (0, 0)),
            node("block", "blue", (0, 0.1)),
            node("plate", "blue", (-0.1, 0)),
        ]
    )
    agent = ProgalAgent.__new__(ProgalAgent)
    agent.plan = default_planner().plan("pick up the red spoon and put it on the blue plate")
    assert agent._bind(feats, np.ones(3, bool))
    assert agent.plan.templates == ["grasp_red_mug", "place_on_blue_plate"]
    assert len(agent.tokens) == 2 and agent.scheduler.actions == ("grasp", "place_on")
    agent.plan = default_planner().plan("pick up the spoon and put it on the blue plate")
    assert not agent._bind(feats, np.ones(3, bool)) and not agent.plan.ok
