"""Robot: initial joint state, joint drift, joint jitter.

- ``init`` (LIBERO-Plus's robot-initial-state perturbation): the episode's start joints plus
  a random unit 7-D direction times 0.1, 0.2, 0.3, 0.4, 0.5 rad, set with ``agent.reset``
  at ``on_episode`` (directions that would leave the joint limits are redrawn). The robot
  really starts there.
- ``drift`` (ours; the paper's breakdown reports it): a systematic offset on what the policy
  reads as q_t, a calibration drift of the joint encoders: one random unit 7-D direction per
  episode times 0.05, 0.10, 0.15, 0.20, 0.25 rad, added to every observation's arm joints.
- ``jitter`` (ours; same table): fresh Gaussian noise on q_t at every observation, per joint
  standard deviation 0.005, 0.01, 0.02, 0.03, 0.05 rad.

Drift and jitter change the reading, not the robot: the simulator, the controller and the
expert keep the true state. They act on ``obs["agent"]["qpos"]`` (the 7 arm joints; the two
finger joints are left alone) and, for a flat state vector, on its first 7 entries, where
ManiSkill puts ``agent.qpos``. ``obs["extra"]["tcp_pose"]`` is re-derived from the drifted
joints by forward kinematics (Pinocchio, the robot's own model), as a real robot computes its
end-effector pose from its encoders: a policy that reads the TCP pose instead of the joints
sees the drift too, so no model escapes the perturbation by its choice of proprio.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from progal.envs.perturbations.registry import Perturbation, register

ARM_DOF = 7


def unit_vector(rng: np.random.Generator, n: int = ARM_DOF) -> np.ndarray:
    """A direction drawn uniformly on the unit sphere in R^n."""
    v = rng.standard_normal(n)
    return v / np.linalg.norm(v)


def tcp_pose_from_joints(env: Any, qpos: np.ndarray) -> np.ndarray:
    """World-frame TCP pose (x, y, z, qw, qx, qy, qz) that the joint reading ``qpos`` implies."""
    u = env.unwrapped
    art = u.agent.robot._objs[0]
    model = getattr(u, "_progal_pinocchio", None)
    if model is None:
        model = u._progal_pinocchio = art.create_pinocchio_model()
    model.compute_forward_kinematics(np.asarray(qpos, dtype=np.float64))
    pose = art.get_root_pose() * model.get_link_pose(u.agent.tcp._objs[0].get_index())
    return np.concatenate([pose.p, pose.q]).astype(np.float32)


def _offset_reading(obs: Any, offset: np.ndarray, env: Any = None) -> Any:
    """``obs`` with ``offset`` added to the arm joints of q_t and the TCP pose re-derived from
    them (new tensors, never in place: the simulator's own state must not change)."""

    def shifted(q: torch.Tensor) -> torch.Tensor:
        q = q.clone()
        q[..., :ARM_DOF] += torch.as_tensor(offset, dtype=q.dtype, device=q.device)
        return q

    if isinstance(obs, dict) and isinstance(obs.get("agent"), dict) and "qpos" in obs["agent"]:
        qpos = shifted(obs["agent"]["qpos"])
        obs["agent"] = {**obs["agent"], "qpos": qpos}
        extra = obs.get("extra")
        if env is not None and isinstance(extra, dict) and "tcp_pose" in extra:
            tcp = tcp_pose_from_joints(env, qpos.reshape(-1, qpos.shape[-1])[0].cpu().numpy())
            old = extra["tcp_pose"]
            obs["extra"] = {
                **extra,
                "tcp_pose": torch.as_tensor(tcp, dtype=old.dtype).reshape(old.shape),
            }
        return obs
    if isinstance(obs, torch.Tensor):
        return shifted(obs)
    return obs


@register
class InitialState(Perturbation):
    dimension = "robot"
    sub = "init"
    description = "start joints + a random unit 7-D direction x radius (the robot moves)"
    schedule = tuple({"radius_rad": r} for r in (0.1, 0.2, 0.3, 0.4, 0.5))
    magnitude_format = "||dq|| = {radius_rad:g} rad"
    MAX_TRIES = 100

    def on_episode(self, env: Any, rng: np.random.Generator) -> None:
        agent = env.unwrapped.agent
        qpos = agent.robot.get_qpos()[0].cpu().numpy().astype(np.float64)
        limits = agent.robot.get_qlimits()[0].cpu().numpy()[:ARM_DOF]
        for _ in range(self.MAX_TRIES):
            delta = unit_vector(rng) * self.params["radius_rad"]
            arm = qpos[:ARM_DOF] + delta
            if np.all(arm > limits[:, 0]) and np.all(arm < limits[:, 1]):
                break
        else:
            raise RuntimeError(f"{self.name}: no direction within the joint limits")
        new = qpos.copy()
        new[:ARM_DOF] = arm
        agent.reset(torch.as_tensor(new[None], dtype=torch.float32))
        self.applied = {"delta_rad": delta.tolist()}


@register
class JointDrift(Perturbation):
    dimension = "robot"
    sub = "drift"
    description = "systematic offset on the q_t the policy reads (calibration drift)"
    schedule = tuple({"norm_rad": r} for r in (0.05, 0.10, 0.15, 0.20, 0.25))
    magnitude_format = "||offset|| = {norm_rad:g} rad, fixed per episode"

    def on_episode(self, env: Any, rng: np.random.Generator) -> None:
        self.applied = {"offset_rad": (unit_vector(rng) * self.params["norm_rad"]).tolist()}

    def on_obs(self, env: Any, obs: Any, rng: np.random.Generator) -> Any:
        return _offset_reading(obs, np.asarray(self.applied["offset_rad"]), env)


@register
class JointJitter(Perturbation):
    dimension = "robot"
    sub = "jitter"
    description = "per-step Gaussian noise on the q_t the policy reads"
    schedule = tuple({"sigma_rad": s} for s in (0.005, 0.01, 0.02, 0.03, 0.05))
    magnitude_format = "sigma {sigma_rad:g} rad per joint per step"

    def on_obs(self, env: Any, obs: Any, rng: np.random.Generator) -> Any:
        return _offset_reading(obs, rng.normal(0.0, self.params["sigma_rad"], ARM_DOF), env)
