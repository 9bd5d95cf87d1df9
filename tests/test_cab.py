"""The Custom Ambiguity Benchmark file: the paper's counts and the ambiguity rule, on all of it.

When the counts test fails after a deliberate change to the generator, bump
``progal.envs.cab.SCHEMA_VERSION`` if the file's format changed, then ``progal cab build``.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from progal.envs import cab
from progal.envs.episode import CLEARANCE, WORKSPACE_X, WORKSPACE_Y
from progal.envs.instructions import TRAIN_LEXICON, check_instruction
from progal.envs.language import meaning
from progal.envs.objects import geometry


@pytest.fixture(scope="module")
def data():
    return cab.load_cab()


def test_the_file_is_regenerated_bit_identically_from_its_seed(data):
    assert data["generator_seed"] == cab.GENERATOR_SEED
    assert cab.dumps(cab.build_cab(data["generator_seed"])) == cab.CAB_PATH.read_text()


def test_counts_match_the_papers_table(data):
    scenes = data["scenes"]
    assert Counter(s["split"] for s in scenes) == {"train": 32, "val": 8, "test": 8}
    counts = [len(s["objects"]) for s in scenes]
    assert min(counts) == 3 and max(counts) == 6 and abs(np.mean(counts) - 4.8) < 0.15
    objects = [o for s in scenes for o in s["objects"]]
    for key, values, share in (("colour", 4, 0.25), ("size", 2, 0.5), ("category", 4, 0.25)):
        c = Counter(o[key] for o in objects)
        assert len(c) == values and all(abs(n / len(objects) - share) < 0.04 for n in c.values())
    instructions = [i for s in scenes for i in s["instructions"]]
    assert len(instructions) == 2400 and sum(i["ambiguous"] for i in instructions) == 1200
    for s in scenes:
        assert sum(i["ambiguous"] for i in s["instructions"]) == 25 == len(s["instructions"]) / 2
    assert len({i["id"] for i in instructions}) == 2400


def _matches(scene, desc):
    return [
        k
        for k, o in enumerate(scene["objects"])
        if all(v is None or o[a] == v for a, v in desc.items())
    ]


def test_the_ambiguity_rule_and_expected_outcomes_hold_everywhere(data):
    for s in data["scenes"]:
        for i in s["instructions"]:
            desc = i["description"]
            hits = _matches(s, desc)
            assert hits == i["matches"]
            if not i["ambiguous"]:
                assert hits == [i["expected"]] == [i["intended"]] and desc["category"]
                check_instruction(i["text"], TRAIN_LEXICON)  # training words only
                continue
            assert i["expected"] == "clarify" and len(hits) >= 2 and i["intended"] in hits
            # dropped one at a time from the intended object's full description, the rule
            # stopped at the first description with >= 2 matches
            full = {a: s["objects"][i["intended"]][a] for a in cab.ATTRIBUTES}
            for k in range(1, len(i["dropped"])):
                partial = {a: (None if a in i["dropped"][:k] else v) for a, v in full.items()}
                assert len(_matches(s, partial)) == 1
            assert desc == {a: (None if a in i["dropped"] else v) for a, v in full.items()}


def test_the_text_says_the_description(data):
    for s in data["scenes"]:
        for i in s["instructions"]:
            d = i["description"]
            entity = (d["size"], d["colour"], d["category"])
            assert meaning(i["text"]).entities == (entity, (None, None, "plate")), i["text"]


def test_scenes_have_collisions_and_are_valid_episodes(data):
    for s in data["scenes"]:
        specs = [(o["category"], o["colour"], o["size"]) for o in s["objects"]]
        assert len(set(specs)) == len(specs)  # every object has a unique full description
        pairs = Counter((c, col) for c, col, _ in specs)
        assert max(pairs.values()) >= 2  # e.g. two red blocks
        placed = s["objects"] + s["receptacles"]
        for a, pa in enumerate(placed):
            ra = geometry(cab._spec_placed(pa).spec).footprint
            assert WORKSPACE_X[0] <= pa["x"] <= WORKSPACE_X[1]
            assert WORKSPACE_Y[0] <= pa["y"] <= WORKSPACE_Y[1]
            for pb in placed[:a]:
                rb = geometry(cab._spec_placed(pb).spec).footprint
                assert np.hypot(pa["x"] - pb["x"], pa["y"] - pb["y"]) >= ra + rb + CLEARANCE - 1e-5
        for i in s["instructions"][::10]:
            spec = cab.episode_spec(s, i)
            assert spec.objects[spec.targets[0]].spec.name == "_".join(
                s["objects"][i["intended"]][a] for a in ("size", "colour", "category")
            )


@pytest.mark.render
def test_a_test_scene_runs_in_the_env(data):
    import gymnasium as gym

    import progal.envs.tasks  # noqa: F401
    from progal.envs.tasks import SUITES

    scene = next(s for s in data["scenes"] if s["split"] == "test")
    item = next(i for i in scene["instructions"] if i["ambiguous"])
    env = gym.make(SUITES["object"], obs_mode="state_dict", render_backend="none")
    try:
        env.reset(seed=0, options={"episode": cab.episode_spec(scene, item)})
        assert env.unwrapped.instruction == item["text"]
        names = [e.spec.name for e in env.unwrapped.entities() if e.role == "object"]
        assert len(names) == len(scene["objects"])
        xyz = env.unwrapped.privileged_state()["object_poses"][:, :2]
        want = np.array([[o["x"], o["y"]] for o in scene["objects"]])
        np.testing.assert_allclose(xyz, want, atol=2e-3)
    finally:
        env.close()
