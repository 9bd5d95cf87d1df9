"""The sub-goal scheduler: which of pi_slow's sub-goals s_t is active during a rollout.

pi_slow is called once per episode and returns s_1..s_K (paper section 3, eq. 1); the grounding
and the fast policy act on one s_t at a time. The paper segments each demonstration into
sub-goals at gripper events ("Offline Generation of Alignment Pairs"); the scheduler applies
the same events online, from the proprioceptive state q_t alone (no privileged state):

- the gripper's opening is the sum of the two Panda finger joints, the last two entries of
  ``qpos`` (0.08 m fully open, 0 fully closed; the env resets them to 0.04 each);
- a ``grasp`` sub-goal ends at a *close event*: the opening shrinks by more than
  :attr:`SchedulerConfig.motion_eps` from one step to the next while still above
  :attr:`SchedulerConfig.empty_width`;
- a ``place_on`` sub-goal ends at an *open event*: the opening grows by more than ``motion_eps``.
- A missed grasp (the fingers go on to close below ``empty_width``, nothing between them) and a
  lost object (the same during a ``place_on``) send the scheduler back to that ``grasp``
  sub-goal: the sub-goal that the fingers show was not achieved.

Relation to the demos: :mod:`progal.envs.demos` records ``subgoal_boundaries`` as the steps t
whose expert *command* (``a_t[6] < 0``) differs from ``a_{t-1}``. The command at step t is
chosen from q_t, and its effect first shows in q_{t+1}, so a causal scheduler's boundary is
exactly one step later: boundary ``b`` of a demo is observation ``b + 1`` here
(``tests/test_scheduler.py`` checks this on a real expert rollout with DART noise). A departure
from "the fingers stop short of fully closed" as the grasp criterion: the stall comes one to
two steps after the close begins, so we advance at the onset and fall back if the fingers
close fully (which the stall criterion would have refused).

Re-planning ("pi_slow is called again when grounding fails"): :meth:`SubgoalScheduler.reset`
takes a new sub-goal list (or the same one) and the index to resume from.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from progal.config import ConfigError
from progal.envs.vocabulary import ACTIONS


@dataclass(frozen=True)
class SchedulerConfig:
    """Thresholds on the finger opening (metres, sum of the two finger joints)."""

    motion_eps: float = 0.002
    empty_width: float = 0.01

    def __post_init__(self) -> None:
        if not 0.0 < self.motion_eps < 0.08:
            raise ConfigError(f"SchedulerConfig.motion_eps={self.motion_eps!r} is not in (0, 0.08)")
        if not 0.0 <= self.empty_width < 0.08:
            raise ConfigError(
                f"SchedulerConfig.empty_width={self.empty_width!r} is not in [0, 0.08)"
            )


def finger_opening(qpos: Sequence[float] | np.ndarray) -> float:
    """The gripper opening from a Panda ``qpos`` (9 values) or the two finger joints."""
    q = np.asarray(qpos, dtype=float).reshape(-1)
    if q.size < 2:
        raise ValueError(f"need at least the two finger joints, got {q.size} values")
    return float(q[-2:].sum())


class SubgoalScheduler:
    """Tracks the active sub-goal index over a rollout (module docstring).

    ``actions``: the sub-goals' actions in order (``"grasp"``/``"place_on"``), e.g.
    ``[g.action for g in plan.subgoals]``. :meth:`step` returns the index for the current q_t;
    ``len(actions)`` means every sub-goal is done. :attr:`boundaries` lists the steps (0-based
    calls of :meth:`step`) at which the index changed.
    """

    def __init__(self, actions: Sequence[str], config: SchedulerConfig | None = None) -> None:
        self.config = config or SchedulerConfig()
        self.reset(actions)

    def reset(self, actions: Sequence[str] | None = None, index: int = 0) -> None:
        """Start over (re-planning): optionally a new sub-goal list, resuming at ``index``."""
        if actions is not None:
            bad = [a for a in actions if a not in ACTIONS]
            if bad or not actions:
                raise ValueError(f"actions {list(actions)!r}: need a non-empty list of {ACTIONS}")
            self.actions = tuple(actions)
        if not 0 <= index <= len(self.actions):
            raise ValueError(f"index {index!r} is out of range for {len(self.actions)} sub-goals")
        self.index = index
        self.boundaries: list[int] = []
        self._t = 0
        self._prev: float | None = None

    @property
    def done(self) -> bool:
        return self.index >= len(self.actions)

    def step(self, qpos: Sequence[float] | np.ndarray) -> int:
        """Feed q_t (or its finger joints); return the active sub-goal index for step t."""
        width = finger_opening(qpos)
        before = self.index
        if self._prev is not None and not self.done:
            delta = width - self._prev
            action = self.actions[self.index]
            eps, empty = self.config.motion_eps, self.config.empty_width
            closing = action == "grasp" and delta < -eps and width > empty
            opening = action == "place_on" and delta > eps
            if closing or opening:
                self.index += 1
            elif action == "place_on" and width <= empty and self._follows_grasp():
                self.index -= 1  # closed on nothing, or the object slipped out: grasp again
        if self.index != before:
            self.boundaries.append(self._t)
        self._prev = width
        self._t += 1
        return self.index

    def _follows_grasp(self) -> bool:
        return self.index > 0 and self.actions[self.index - 1] == "grasp"
