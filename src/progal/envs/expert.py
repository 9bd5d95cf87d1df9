"""The scripted expert on privileged state, made for behaviour cloning.

:class:`ScriptedExpert` maps the current privileged state (object, plate and TCP poses; the
gripper opening; the state-derived sub-goal index of :mod:`progal.envs.tasks`) to one
``pd_ee_delta_pose`` action. It is memoryless by construction: no phase variable, no timers,
no thresholds on time. A behaviour-cloning trial found that a clone of an expert with
hard phase switches and hold timers hovers above the object; so here every motion is one
proportional, capped step towards a waypoint that is itself a continuous function of the state:

- grasp sub-goal: the waypoint is the grasp point raised by a *funnel*,
  ``z = grasp_z + min(H, 3 * max(0, d_xy - 1 cm) + 0.15 * |yaw error|)``: the TCP descends
  as it centres and aligns, and rises again if it drifts away. The gripper closes when the
  TCP is within 1.2 cm of the grasp point and aligned to 0.12 rad, which stays true while the
  fingers close (no hold timer is needed: once the object is held the sub-goal index moves on).
- place_on sub-goal: the same funnel over the plate centre, measured on the held object's xy,
  down to the height that puts the object's bottom 1 cm above the plate; it opens there.
- The funnel's top is :meth:`ScriptedExpert._clear_z`, above the tallest object, so that
  after a release the hand first rises clear of what it just placed.
- Horizontal motion is scaled down while the TCP is more than a few cm below its waypoint
  (lift first, then carry), so no object is dragged through others.

The grasp yaw (:func:`progal.envs.objects.grasp_yaw`, block faces and the mug's handle) is
part of the privileged input and must be an input of any policy learned from these demos.
``pd_ee_delta_pose`` rotation has an inverted sign (ManiSkill issue #1469, unfixed in 3.0.1): the
yaw command is ``-error``.

DART-style noise (Laskey et al. 2017; sigma 0.05-0.08 on position, as 0.15 wasted half the noisy
episodes): with ``noise_std > 0`` :meth:`ScriptedExpert.step_action` returns ``(executed, clean)``,
the executed action perturbed by Gaussian noise on the position dims and the clean action as the
demonstration label.
"""

from __future__ import annotations

import math

import numpy as np

from progal.envs.objects import PLATE_THICKNESS, geometry, grasp_yaw, quat_yaw

POS_SCALE = 0.1  # metres per unit of position action (pd_ee_delta_pose)
ROT_SCALE = 0.1  # radians per unit of rotation action
GAIN = 1.0
POS_CAP = 0.35
ROT_CAP = 0.6
FUNNEL_SLOPE = 3.0
FUNNEL_YAW = 0.15
GRASP_TOL = 0.012
YAW_TOL = 0.12
PLACE_TOL_XY = 0.015
CARRY_CLEARANCE = 0.16  # object bottom above the table while carrying
RETREAT_Z = 0.22
CLEAR_MARGIN = 0.05  # fingertips above the tallest object when moving between objects


def _wrap(angle: float, period: float) -> float:
    return (angle + period / 2) % period - period / 2


class ScriptedExpert:
    """The expert for one env (``env.unwrapped`` of a ProGAL task)."""

    def __init__(self, env, noise_std: float = 0.0, rng: np.random.Generator | None = None):
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        self.noise_std = noise_std
        self.rng = rng or np.random.default_rng(0)

    def step_action(self) -> tuple[np.ndarray, np.ndarray]:
        """``(executed, clean)``: the clean action, and it plus DART noise on position."""
        clean = self.act()
        executed = clean.copy()
        if self.noise_std > 0:
            executed[:3] += self.rng.normal(0, self.noise_std, 3)
            executed = np.clip(executed, -1, 1)
        return executed.astype(np.float32), clean

    def act(self) -> np.ndarray:
        """The clean action for the current state."""
        env = self.env
        spec = env.episode
        priv = env.privileged_state()
        tcp = priv["tcp_pose"][:3].astype(float)
        k = env.subgoal_index
        if k >= len(spec.subgoals):
            return self._action(np.array([tcp[0], tcp[1], max(tcp[2], RETREAT_Z)]), tcp, 0.0, 1.0)
        pairs = spec.placements()
        obj, plate = pairs[k // 2]
        ospec = spec.objects[obj].spec
        geo = geometry(ospec)
        opose = priv["object_poses"][obj].astype(float)
        bottom = opose[2] - geo.rest_z
        tcp_yaw = self._tcp_closing_angle()
        if k % 2 == 0:  # grasp
            grasp = np.array([opose[0], opose[1], bottom + geo.grasp_z])
            yaw = grasp_yaw(ospec, quat_yaw(opose[3:]))
            period = math.pi / 2 if ospec.category == "block" else math.pi
            yaw_err = 0.0 if yaw is None else _wrap(yaw + math.pi / 2 - tcp_yaw, period)
            d_xy = float(np.linalg.norm(grasp[:2] - tcp[:2]))
            rise = FUNNEL_SLOPE * max(0.0, d_xy - 0.01) + FUNNEL_YAW * abs(yaw_err)
            target = grasp.copy()
            target[2] += min(self._clear_z(priv) - grasp[2], rise)
            close = (
                d_xy < GRASP_TOL and abs(tcp[2] - grasp[2]) < GRASP_TOL and abs(yaw_err) < YAW_TOL
            )
            return self._action(target, tcp, yaw_err, -1.0 if close else 1.0)
        # place_on: carry the held object over the plate, lower it, open.
        ppose = priv["receptacle_poses"][plate].astype(float)
        grip = tcp[2] - bottom  # the TCP's height above the object's bottom, as held
        z_place = PLATE_THICKNESS + 0.01 + grip
        z_carry = CARRY_CLEARANCE + grip
        d_xy = float(np.linalg.norm(ppose[:2] - opose[:2]))
        z = z_place + min(z_carry - z_place, 4.0 * max(0.0, d_xy - 0.01))
        target = np.array([tcp[0] + ppose[0] - opose[0], tcp[1] + ppose[1] - opose[1], z])
        release = d_xy < PLACE_TOL_XY and tcp[2] - z_place < 0.012
        return self._action(target, tcp, 0.0, 1.0 if release else -1.0)

    def _clear_z(self, priv: dict) -> float:
        """A TCP height from which the open fingers clear every object's top."""
        tops = [
            p[2] - geometry(o.spec).rest_z + geometry(o.spec).height
            for o, p in zip(self.env.episode.objects, priv["object_poses"], strict=True)
        ]
        return max(0.12, max(tops) + CLEAR_MARGIN)

    def _tcp_closing_angle(self) -> float:
        """The world-xy angle of the TCP's y axis (the fingers' closing direction)."""
        q = self.env.agent.tcp.pose.raw_pose[0, 3:].cpu().numpy().astype(float)
        w, x, y, z = q
        # second column of the rotation matrix
        ry = np.array([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)])
        return math.atan2(ry[1], ry[0])

    @staticmethod
    def _action(target: np.ndarray, tcp: np.ndarray, yaw_err: float, gripper: float) -> np.ndarray:
        delta = target - tcp
        below = delta[2]
        if below > 0.03:  # lift first: slow the horizontal motion while far below the waypoint
            delta[:2] *= max(0.0, 1.0 - (below - 0.03) / 0.04)
        pos = np.clip(GAIN * delta / POS_SCALE, -POS_CAP, POS_CAP)
        rz = float(np.clip(-yaw_err / ROT_SCALE, -ROT_CAP, ROT_CAP))  # inverted sign (#1469)
        return np.array([*pos, 0.0, 0.0, rz, gripper], dtype=np.float32)
