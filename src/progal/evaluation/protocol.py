"""The policy protocol: how any policy, ours or a reader's, is evaluated.

``progal eval --policy package.module:Class`` imports ``Class``, builds it with no arguments and
drives it through :class:`ProtocolAgent`, the same closed loop every variant of this artifact
runs in (:func:`progal.evaluation.rollout.run_episode`). A class needs two methods:

- ``reset(instruction: str, camera: dict) -> None`` at the start of an episode: the instruction
  and the *nominal* camera calibration (``intrinsic``, ``extrinsic``; what a deployed robot
  knows, never the perturbed one);
- ``act(obs: dict) -> array (K, 7)`` on every rendered observation (ManiSkill's ``obs`` dict:
  ``sensor_data/base_camera/{rgb,depth}``, ``agent/qpos``, ``extra/tcp_pose``): a chunk of
  ``pd_ee_delta_pose`` actions in [-1, 1], run open-loop until the next observation (the chunk
  stops after a gripper event, for every policy alike), or an
  :class:`~progal.evaluation.rollout.AgentStep` to abstain (``clarify=True``) or to report an
  ambiguity score.

Optional: ``ambiguity() -> float | None``, read after each ``act`` (larger = more ambiguous; the
CAB metrics threshold it, fitted on CAB's val split: ``progal eval --benchmark cab --policy``
needs it); ``observe_step(obs)`` after every control step (cheap state
observation, e.g. for gripper events); a class attribute ``privileged = True`` for policies that
read the simulator's state (``reset`` then also gets ``env=``; their rows are labelled
privileged), such as :class:`ExpertPolicy`.
"""

from __future__ import annotations

import importlib
import inspect
from typing import Any, Protocol

import numpy as np

from progal.config import ConfigError
from progal.evaluation.rollout import AgentStep


class Policy(Protocol):
    def reset(self, instruction: str, camera: dict) -> None: ...

    def act(self, obs: dict[str, Any]) -> np.ndarray | AgentStep: ...


class ProtocolAgent:
    """A :class:`Policy` as a rollout agent (``reset(env)``, ``act(obs) -> AgentStep``)."""

    def __init__(self, policy: Policy, name: str) -> None:
        self.policy = policy
        self.name = name
        self.privileged = bool(getattr(policy, "privileged", False))
        step = getattr(policy, "observe_step", None)
        if step is not None:
            self.observe_step = step

    def reset(self, env: Any) -> None:
        u = env.unwrapped
        camera = u.policy_camera_params()
        extra = {"env": env} if self.privileged else {}
        self.policy.reset(u.instruction, camera, **extra)

    def act(self, obs: dict[str, Any]) -> AgentStep:
        out = self.policy.act(obs)
        if isinstance(out, AgentStep):
            return out
        actions = np.asarray(out, dtype=np.float32)
        if actions.ndim == 1:
            actions = actions[None]
        if actions.ndim != 2 or actions.shape[1] != 7:
            raise ConfigError(f"{self.name}.act returned shape {actions.shape}: need (K, 7)")
        score = getattr(self.policy, "ambiguity", None)
        return AgentStep(actions, entropy=score() if score is not None else None)


def policy_class(spec: str) -> type:
    """``package.module:Class`` -> the class, checked without building it: one clear error for
    each way it fails, raised before a command plans a cell or makes its output folder."""
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise ConfigError(f"--policy {spec!r}: write it as package.module:Class")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise ConfigError(f"--policy {spec!r}: cannot import {module_name} ({err})") from None
    cls = getattr(module, attr, None)
    if not isinstance(cls, type):
        what = "no" if cls is None else "no class"
        raise ConfigError(f"--policy {spec!r}: {module_name} has {what} {attr}")
    missing = [m for m in ("reset", "act") if not callable(getattr(cls, m, None))]
    if missing:
        raise ConfigError(f"--policy {spec!r}: {attr} lacks {', '.join(missing)} (see protocol)")
    try:  # the evaluator builds it as Class(): one that needs arguments is refused here
        inspect.signature(cls).bind()
    except TypeError as err:
        raise ConfigError(
            f"--policy {spec!r}: {attr}() cannot be built without arguments ({err}): give "
            f"its parameters defaults, or wrap it in a class that can"
        ) from None
    except ValueError:  # no signature to read (a builtin): left to the first build
        pass
    return cls


def load_policy(spec: str) -> Any:
    """``package.module:Class`` -> an instance (:func:`policy_class`, then ``Class()``)."""
    return policy_class(spec)()


class ExpertPolicy:
    """The scripted expert through the protocol: privileged (it reads the simulator's poses),
    one action per observation. The evaluation's sanity row: what the tasks allow."""

    privileged = True

    def reset(self, instruction: str, camera: dict, env: Any = None) -> None:
        from progal.envs.expert import ScriptedExpert

        if env is None:
            raise ConfigError("ExpertPolicy reads the simulator's state: it needs env=")
        self.expert = ScriptedExpert(env)

    def act(self, obs: dict[str, Any]) -> np.ndarray:
        return np.asarray(self.expert.act(), np.float32)[None]
