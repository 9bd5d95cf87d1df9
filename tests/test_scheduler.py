"""The sub-goal scheduler on synthetic finger traces and on a real expert rollout."""

from __future__ import annotations

import numpy as np
import pytest

from progal.config import ConfigError
from progal.planning.scheduler import SchedulerConfig, SubgoalScheduler, finger_opening

PICK_PLACE = ["grasp", "place_on"]


def trace(*segments: tuple[float, int]) -> list[float]:
    """Finger openings: (target width, steps) segments approached in two steps each."""
    out, w = [], 0.08
    for target, steps in segments:
        for k in range(steps):
            w = target if k >= 1 else (w + target) / 2
            out.append(w)
    return out


def run(actions: list[str], widths: list[float]) -> tuple[list[int], list[int]]:
    s = SubgoalScheduler(actions)
    idx = [s.step([w / 2, w / 2]) for w in widths]
    return idx, s.boundaries


def test_pick_and_place_advances_on_close_then_open() -> None:
    widths = trace((0.08, 10), (0.034, 20), (0.08, 10))
    idx, bounds = run(PICK_PLACE, widths)
    assert bounds == [10, 30]
    assert idx[:10] == [0] * 10 and idx[10:30] == [1] * 20 and idx[30:] == [2] * 10


def test_long_task_four_subgoals() -> None:
    widths = trace((0.08, 5), (0.04, 8), (0.08, 6), (0.045, 8), (0.08, 4))
    idx, bounds = run(PICK_PLACE * 2, widths)
    assert bounds == [5, 13, 19, 27] and idx[-1] == 4


def test_missed_grasp_falls_back_and_retries() -> None:
    # closes on nothing (to 0), opens again, then grasps for real
    widths = trace((0.08, 5), (0.0, 6), (0.08, 6), (0.035, 6), (0.08, 3))
    idx, bounds = run(PICK_PLACE, widths)
    assert idx[5] == 1 and idx[6] == 0  # onset advanced, full closure sent it back
    assert idx[11:17] == [0] * 6  # reopening during a grasp sub-goal is no event
    assert idx[17] == 1 and idx[-1] == 2
    assert bounds == [5, 6, 17, 23]


def test_steady_or_noisy_hold_is_no_event() -> None:
    rng = np.random.default_rng(0)
    widths = list(0.034 + rng.normal(0, 0.0003, 50))
    idx, bounds = run(PICK_PLACE, widths)
    assert bounds == [] and set(idx) == {0}


def test_reset_replans_and_validates() -> None:
    s = SubgoalScheduler(PICK_PLACE)
    for w in trace((0.08, 3), (0.03, 3)):
        s.step([w / 2, w / 2])
    assert s.index == 1
    s.reset(["grasp", "place_on", "grasp", "place_on"], index=2)
    assert s.index == 2 and s.boundaries == [] and not s.done
    with pytest.raises(ValueError, match="out of range"):
        s.reset(index=5)
    with pytest.raises(ValueError, match="non-empty"):
        s.reset(["lift"])
    with pytest.raises(ConfigError, match="motion_eps"):
        SchedulerConfig(motion_eps=0.0)
    assert finger_opening([0.0] * 7 + [0.02, 0.02]) == pytest.approx(0.04)


@pytest.mark.render
@pytest.mark.slow
def test_boundaries_match_a_recorded_expert_demo() -> None:
    """On a real DART-noise expert episode, scheduler boundary = demo boundary + 1 (module doc)."""
    from progal.envs.demos import DemoSettings, make_demo_env, run_expert_episode

    settings = DemoSettings(resolution=64, noise_fraction=1.0)
    env = make_demo_env("long", settings, obs_mode="rgb")
    try:
        demo = run_expert_episode(env, 0, settings, record=True)
    finally:
        env.close()
    assert demo is not None, "the expert failed this episode"
    qpos = demo["arrays"]["obs"]["agent"]["qpos"]
    s = SubgoalScheduler(
        ["grasp" if t.startswith("grasp") else "place_on" for t in demo["meta"]["templates"]]
    )
    indices = [s.step(q) for q in qpos]
    expected = [b + 1 for b in demo["meta"]["subgoal_boundaries"]]
    assert len(expected) == 4 and s.boundaries == expected
    assert indices[-1] == 4
