"""The execution rule every policy shares, and the sub-goal-cut action chunks it matches."""

from __future__ import annotations

import numpy as np

from progal.evaluation.rollout import executable
from progal.perception.dataset import subgoal_chunk


def _chunk(grip: list[float]) -> np.ndarray:
    a = np.zeros((len(grip), 7), np.float32)
    a[:, 0] = np.arange(len(grip))  # tag each step
    a[:, 6] = grip
    return a


def test_gripper_is_binarised_and_the_chunk_stops_after_an_event() -> None:
    out = executable(_chunk([0.9, 0.4, -0.2, -0.9, 0.5]), closed=False, execute=None)
    np.testing.assert_array_equal(out[:, 6], [1, 1, -1])  # stops right after the close
    np.testing.assert_array_equal(out[:, 0], [0, 1, 2])


def test_no_event_runs_the_whole_chunk_or_the_execute_prefix() -> None:
    acts = _chunk([-0.3, -0.8, -1.0, -0.1])
    assert len(executable(acts, closed=True, execute=None)) == 4
    assert len(executable(acts, closed=True, execute=2)) == 2


def test_subgoal_chunk_is_cut_at_the_end_and_holds_the_gripper() -> None:
    acts = _chunk([1, 1, 1, -1, -1, -1])
    acts[:, 1] = 0.5  # motion
    out = subgoal_chunk(acts, t=1, end=3, chunk=5)
    np.testing.assert_array_equal(out[:3, 0], [1, 2, 3])  # steps 1..3 of the sub-goal
    np.testing.assert_array_equal(out[3:, :6], 0)  # then zero motion ...
    np.testing.assert_array_equal(out[3:, 6], -1)  # ... keeping the end's gripper command
    assert out.shape == (5, 7)
    np.testing.assert_array_equal(subgoal_chunk(acts, 0, 5, 3), acts[:3])
