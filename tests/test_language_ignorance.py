"""Lambda: the probe instructions, the action classes, the estimator on hand-made cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from progal.config import ConfigError
from progal.evaluation.language_ignorance import (
    SceneProbe,
    action_class,
    lambda_index,
    probe_specs,
)


def test_action_classes() -> None:
    assert action_class(np.zeros((8, 7))) == "still"
    assert action_class(np.tile([0.1, 0, 0, 0, 0, 0, 1], (8, 1))) == "sector0"
    assert action_class(np.tile([0, 0.1, 0, 0, 0, 0, 1], (8, 1))) == "sector2"
    assert action_class(np.zeros((0, 7))) == "clarify"


def test_lambda_on_hand_made_probes() -> None:
    follows = SceneProbe("simple", 0, ("a", "b", "c", "d"), ("s0", "s1", "s2", "s3"))
    ignores = SceneProbe("simple", 1, ("a", "b", "c", "d"), ("s0",) * 4)
    half = SceneProbe("simple", 2, ("a", "b", "c", "d"), ("s0", "s0", "s1", "s1"))
    assert lambda_index([follows], 4)["lambda"] == pytest.approx(0.0)
    assert lambda_index([ignores], 4)["lambda"] == pytest.approx(1.0)
    assert lambda_index([half], 4)["lambda"] == pytest.approx(1 - math.log(2) / math.log(4))
    both = lambda_index([follows, ignores], 4)
    assert both["lambda"] == pytest.approx(0.5) and both["low"] <= 0.5 <= both["high"]
    with pytest.raises(ConfigError):
        lambda_index([], 4)


@pytest.mark.parametrize("kind", ["simple", "spatial", "relational"])
def test_probe_instructions_name_different_objects_unambiguously(kind: str) -> None:
    from progal.envs.episode import matching_objects, sample_episode
    from progal.evaluation.language_ignorance import TYPES

    for seed in range(2_500_000, 2_500_030):
        spec = sample_episode(TYPES[kind], seed)
        specs = probe_specs(spec, kind, 3, np.random.default_rng(seed))
        if len(specs) == 3:
            break
    assert len(specs) == 3 and len({s.targets[0] for s in specs}) == 3
    for s in specs:
        assert s.instruction_type == kind and matching_objects(s, s.subgoals[0]) == [s.targets[0]]


def test_probe_episodes_blank_and_replaced_goal() -> None:
    from progal.envs.episode import matching_objects, sample_episode
    from progal.evaluation.probes import probe_episodes, probe_table

    spec = sample_episode("goal", 2_600_000)
    versions = probe_episodes(spec, np.random.default_rng(0))
    assert versions["blank"].instruction == "" and versions["blank"].subgoals == spec.subgoals
    new = versions["replaced"]
    assert new.targets[0] != spec.targets[0] and new.objects == spec.objects
    assert matching_objects(new, new.subgoals[0]) == [new.targets[0]]
    rows = [
        {"probe": "original", "success": True, "clarified": False},
        {"probe": "blank", "success": False, "clarified": True},
    ]
    table = {r["probe"]: r for r in probe_table(rows)}
    assert table["original"]["rate"] == 1.0 and table["blank"]["clarified"] == 1
