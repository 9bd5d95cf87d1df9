"""The execution rule every policy shares, and the sub-goal-cut action chunks it matches."""

from __future__ import annotations

import numpy as np
import pytest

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


@pytest.mark.render
@pytest.mark.parametrize(("suite", "cap"), [("spatial", 0), ("long", 0), ("long", 30)])
def test_rollouts_run_to_the_suite_step_limit(suite: str, cap: int) -> None:
    """A policy that never finishes runs until the suite's own limit (Long: 400), which the
    env's TimeLimitWrapper also enforces (its ``spec`` is None, so it cannot be read there),
    or until a profile's ``eval.max_steps`` cap when it sets one."""
    from progal.envs.tasks import MAX_EPISODE_STEPS
    from progal.evaluation.rollout import AgentStep, make_eval_env, run_episode

    class Idle:
        name = "idle"

        def reset(self, env) -> None: ...

        def act(self, obs) -> AgentStep:
            return AgentStep(np.zeros((8, 7), np.float32))

    env = make_eval_env(suite, 64, max_steps=cap)
    try:
        result = run_episode(env, Idle(), seed=3)
    finally:
        env.close()
    assert result.steps == (cap or MAX_EPISODE_STEPS[suite]) and not result.success
