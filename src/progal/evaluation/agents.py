"""Agents: a trained policy plus what it needs at test time, for :mod:`progal.evaluation.rollout`.

- :class:`ProgalAgent` is the paper's pipeline (section 3): pi_slow is called once per episode
  on the instruction (supplement: "once per episode, or when grounding fails"); at every new
  frame the GSM updates E_t from the rendered RGB-D-segmentation with the NOMINAL calibration;
  the active sub-goal s_t comes from :class:`progal.planning.scheduler.SubgoalScheduler`, fed
  q_t at every control step (proprioception is cheap; only images wait for a new chunk): it
  advances at gripper events, the rule that segments the demonstrations into sub-goals, and
  falls back to the grasp sub-goal when the fingers close on nothing. SACA binds s_t to E_t;
  pi_fast acts on (g_t, q_t) only. An instruction pi_slow cannot map is not guessed: the agent
  abstains with [CLARIFY]. One whose noun is none of our categories is closed at the first
  frame the GSM perceives entities, by elimination over them (Gamma(s_t) without the category,
  :mod:`progal.planning.elimination`; eq. 1's O_t): exactly one entity must match the other
  words, else [CLARIFY]. Without the GSM (``no_gsm``) there is no M_t to eliminate in: [CLARIFY].
- :class:`MonolithicAgent` feeds the Base VLA / Base OFT the scene (E_t from the same GSM, or
  the frame's patch tokens for the pixel stand-ins), the instruction tokens and q_t, and
  nothing else.

q_t has one layout for every model: TCP position (3), TCP quaternion wxyz (4), the two finger
joints (2), from ``obs["extra"]["tcp_pose"]`` and ``obs["agent"]["qpos"]`` (the perturbation
hooks have already acted on them: joint drift and jitter move both).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from progal.evaluation.rollout import AgentStep
from progal.models.configuration import PHASES


def proprio(obs: dict[str, Any]) -> np.ndarray:
    """q_t in the training layout (module docstring), from one (batched, size 1) observation."""
    tcp = np.asarray(obs["extra"]["tcp_pose"]).reshape(-1)[:7]
    qpos = np.asarray(obs["agent"]["qpos"]).reshape(-1)
    return np.concatenate([tcp, qpos[-2:]]).astype(np.float32)


def camera_frame(obs: dict[str, Any], size: int) -> torch.Tensor:
    """The policy camera's RGB frame (H, W, 3) uint8, resized as the training arrays were."""
    from progal.models.vision import resize_frames

    rgb = torch.as_tensor(np.asarray(obs["sensor_data"]["base_camera"]["rgb"])[:1])
    return resize_frames(rgb, size)[0]


def hold_action(obs: dict[str, Any]) -> np.ndarray:
    """One zero-motion action that keeps the gripper as it is (closed when the fingers are
    nearer closed than open): what an agent does on a frame in which it perceives no entity,
    so that the rollout re-observes at the next step."""
    fingers = np.asarray(obs["agent"]["qpos"]).reshape(-1)[-2:]
    action = np.zeros((1, 7), np.float32)
    action[0, 6] = -1.0 if float(fingers.mean()) < 0.02 else 1.0  # Panda fingers: 0 .. 0.04 m
    return action


def frame_inputs(obs: dict[str, Any], cfg: Any, backbone: str | Path | None) -> dict:
    """The image inputs a config reads from one observation, as the training arrays hold them:
    the frozen backbone's ``tokens`` (``encoder="backbone"``) or the resized ``rgb``."""
    if cfg.encoder != "backbone":
        return {"rgb": camera_frame(obs, cfg.image_size)}
    from progal.models.checkpoint import CheckpointError
    from progal.perception.backbone import frame_tokens, load_backbone

    if backbone is None:
        raise CheckpointError(f"{cfg.name} reads the pretrained backbone's tokens: pass its path")
    cam = obs["sensor_data"]["base_camera"]
    rgb = np.asarray(cam["rgb"])[:1]
    depth = np.asarray(cam["depth"])[:1, ..., 0]
    tokens = frame_tokens(load_backbone(backbone), rgb, depth)[0]
    if tokens.shape[-1] != cfg.token_dim:
        raise CheckpointError(
            f"{cfg.name} was trained on patch tokens {cfg.token_dim} wide, but the backbone now "
            f"gives {tokens.shape[-1]} (the token definition changed: "
            "progal.perception.backbone.DenseBackbone.tokens): retrain it, e.g. delete its "
            "checkpoint and rerun ./reproduce.sh"
        )
    return {"tokens": tokens}


def make_gsm(
    env: Any,
    detector: str,
    backbone: str | Path | None,
    recalibrated: bool,
    self_calibrate: bool = False,
):
    """(GSM, calibration) for one episode: the Grounded State Module over ``detector``
    (``learned``: the profile's backbone; ``oracle``: the env's id table), reset with the
    episode's seed, and the policy camera's calibration it lifts with (nominal unless
    ``recalibrated``). Every agent that reads E_t perceives through this.

    ``self_calibrate`` (default off; :attr:`GSMConfig.self_calibrate`): the GSM fits the camera
    to the robot each episode (:mod:`progal.perception.self_calibration`) and lifts with the
    fit, or with the nominal calibration where the fit falls back. The robot's pixels come from
    the segmentation's link ids (the oracle's, :class:`OracleRobotPixels`) for the oracle
    detector, and for the learned one over a backbone without a ``robot`` class; over a
    backbone with one (``BackboneConfig.robot_class``) from its robot pixels
    (:class:`~progal.perception.learned_detector.LearnedRobotPixels`)."""
    from progal.perception.detector import labels_from_env
    from progal.perception.detector_factory import make_detector
    from progal.perception.gsm import GroundedStateModule, GSMConfig

    u = env.unwrapped
    oracle = detector == "oracle"  # the id table is the oracle's only
    gsm = GroundedStateModule(
        make_detector(detector, backbone=backbone, labels=labels_from_env(env) if oracle else None),
        GSMConfig(self_calibrate=self_calibrate),
    )
    seed = int(u._episode_seed[0]) if hasattr(u, "_episode_seed") else 0
    calib = u.policy_camera_params(recalibrated=recalibrated)
    calibrator = None
    if self_calibrate and not recalibrated:
        from progal.perception.self_calibration import (
            OracleRobotPixels,
            SelfCalibrator,
            panda_lite_model,
            robot_base_from_env,
            robot_links_from_env,
        )

        pixels: Any = OracleRobotPixels(robot_links_from_env(env))
        if not oracle and getattr(gsm.detector, "finds_robot", False):
            from progal.perception.learned_detector import LearnedRobotPixels

            pixels = LearnedRobotPixels(gsm.detector)
        calibrator = SelfCalibrator(
            _robot_model(robot_base_from_env(env), panda_lite_model), pixels, calib, seed=seed
        )
    gsm.reset(seed, calibrator)
    return gsm, calib


_MODELS: dict[bytes, Any] = {}


def _robot_model(base: np.ndarray, make: Any) -> Any:
    """The robot's link model, built once per mounting pose (sampling its meshes takes ~1 s)."""
    key = np.asarray(base, np.float64).round(6).tobytes()
    if key not in _MODELS:
        _MODELS[key] = make(base)
    return _MODELS[key]


def perceive(gsm: Any, calib: dict, obs: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """E_t after this frame, padded: (feats (N, F), mask (N,)) with N = ``MAX_ENTITIES``."""
    from progal.perception.dataset import MAX_ENTITIES
    from progal.perception.detector import Frame

    qpos = np.asarray(obs["agent"]["qpos"]).reshape(-1) if "agent" in obs else None
    return gsm.update(Frame.from_obs(obs), calib, qpos).padded(MAX_ENTITIES)


def episode_extra(agent: Any) -> dict[str, Any]:
    """What an agent adds to its episode's record: the self-calibration's (which calibration
    was used and why), when it ran."""
    gsm = getattr(agent, "gsm", None)
    rec = gsm.calibration_record() if hasattr(gsm, "calibration_record") else None
    return {"calibration": rec} if rec is not None else {}


class ProgalAgent:
    """pi_slow -> GSM -> SACA -> pi_fast, the full model and its ablations.

    The planner-free variants (``no_slow``, ``no_slow_phase``: ``query_from`` is not
    ``template``) never call pi_slow: no refusal on an unparsed instruction and no sub-goal
    templates; ``no_slow_phase`` counts its phase with the scheduler's gripper-event rule over
    an open-ended alternation of grasp and place_on (every task here is pick-and-place), which
    reads q_t only.
    """

    def __init__(
        self,
        policy: torch.nn.Module,
        name: str,
        recalibrated: bool = False,
        backbone: str | Path | None = None,
        self_calibrate: bool = False,
    ) -> None:
        from progal.planning.planner import default_planner

        if policy.config.agent != "progal":
            raise TypeError(f"{name}: not a ProGAL policy ({type(policy.config).__name__})")
        self.policy = policy.eval()
        self.name = name
        self.recalibrated = recalibrated
        self.self_calibrate = self_calibrate
        self.backbone = backbone
        self.planner = default_planner()
        self.gsm = None
        self.last_scores: dict[str, Any] = {}

    def reset(self, env: Any) -> None:
        from progal.planning.planner import instruction_embedding
        from progal.planning.scheduler import SubgoalScheduler

        u = env.unwrapped
        self.env = env
        self.gsm, self.calib = make_gsm(
            env, self.policy.config.detector, self.backbone, self.recalibrated, self.self_calibrate
        )
        self.instruction_emb = torch.from_numpy(
            np.asarray(instruction_embedding(u.instruction), np.float32)
        )
        self.planner_free = self.policy.config.query_from != "template"
        if self.planner_free:
            self.plan = None
            self.tokens = []
            self.scheduler = SubgoalScheduler(("grasp", "place_on") * PHASES)
            return
        self.plan = self.planner.plan(u.instruction)
        self._use_plan()

    def _use_plan(self) -> None:
        """The template tokens and the scheduler of an ok plan (nothing for another)."""
        from progal.models.modeling import template_tokens
        from progal.planning.scheduler import SubgoalScheduler

        self.tokens = [template_tokens(g) for g in self.plan.subgoals] if self.plan.ok else []
        if self.plan.ok:
            self.scheduler = SubgoalScheduler([g.action for g in self.plan.subgoals])

    def _bind(self, feats: np.ndarray, mask: np.ndarray) -> bool:
        """Close an open plan by elimination over the perceived entities (module docstring)."""
        from progal.perception.features import SLICES
        from progal.perception.gsm import entity_category, entity_colour, entity_size
        from progal.planning.elimination import SceneEntity

        scene = [
            SceneEntity(
                entity_category(f),
                entity_colour(f),
                entity_size(f),
                tuple(float(v) for v in f[SLICES["centroid"]][:2]),
            )
            for f, m in zip(feats, mask, strict=True)
            if m
        ]
        self.plan = self.plan.bind(scene)
        self._use_plan()
        return self.plan.ok

    def episode_extra(self) -> dict[str, Any]:
        return episode_extra(self)

    def observe_step(self, obs: dict[str, Any]) -> None:
        """q_t after every control step, for the sub-goal scheduler."""
        if self.planner_free or self.plan.ok:
            self.scheduler.step(np.asarray(obs["agent"]["qpos"]).reshape(-1))

    def act(self, obs: dict[str, Any]) -> AgentStep:
        inputs: dict[str, torch.Tensor] = {
            "instruction_emb": self.instruction_emb,
            "q": torch.from_numpy(proprio(obs)),
        }
        clarify = AgentStep(np.zeros((0, 7), np.float32), clarify=True)
        patches = self.policy.config.key_source == "patches"  # no_gsm: SACA reads the frame
        if not self.planner_free and not self.plan.ok and (patches or not self.plan.needs_scene):
            return clarify
        if patches:
            inputs |= frame_inputs(obs, self.policy.config, self.backbone)
        else:
            feats, mask = perceive(self.gsm, self.calib, obs)
            if not mask.any():  # nothing perceived (nor remembered): hold still, look again
                return AgentStep(hold_action(obs))
            if not self.planner_free and self.plan.needs_scene and not self._bind(feats, mask):
                return clarify
            inputs |= {
                "entity_feats": torch.from_numpy(feats),
                "entity_mask": torch.from_numpy(mask),
            }
        if self.planner_free:
            inputs["phase"] = torch.tensor(min(self.scheduler.index, PHASES - 1))
        else:
            k = min(self.scheduler.index, len(self.tokens) - 1)
            inputs["template_tokens"] = self.tokens[k]
        out = self.policy.select_action(inputs)
        entropy = out.get("entropy")  # cond_L / cond_s have no SACA, hence no H_t
        timing = dict(out.get("timing", {}))
        if "entity_feats" in inputs:
            self.last_scores = frame_scores(out, feats, mask, self._subgoal())
            timing |= getattr(self.gsm, "last_timing", {})
        return AgentStep(
            out["action_chunk"].numpy(),
            entropy=float(entropy) if entropy is not None else None,
            timing=timing,
        )

    def _subgoal(self):
        if self.planner_free or not self.plan.ok:
            return None
        return self.plan.subgoals[min(self.scheduler.index, len(self.plan.subgoals) - 1)]


def frame_scores(out: dict, feats: np.ndarray, mask: np.ndarray, goal: Any) -> dict[str, Any]:
    """The grounding signals of one frame that the clarify gates and the CAB rows read:
    H_t, the attention margin (top-1 minus top-2 SACA weight), n = |E_t| and |Gamma(s_t)|
    (the entities matching s_t's attributes; None without a template)."""
    from progal.perception.resolution import resolve

    n = int(mask.sum())
    scores: dict[str, Any] = {"n_entities": n, "entropy": None, "margin": None, "n_matches": None}
    if "attention" in out:
        att = np.sort(np.asarray(out["attention"], float)[: len(mask)][mask])[::-1]
        scores["entropy"] = float(out["entropy"])
        scores["margin"] = float(att[0] - (att[1] if len(att) > 1 else 0.0)) if len(att) else 0.0
    if goal is not None:
        scores["n_matches"] = len(resolve(goal, feats, mask).candidates)
    return scores


class MonolithicAgent:
    """Base VLA / Base OFT: the scene, the instruction tokens and q_t straight into the network.

    The object-token baselines (``scene="entities"``) perceive E_t through the same GSM as
    ProGAL (:func:`make_gsm`: its detector, nominal calibration and memory) and read every
    entity; nothing plans, verifies or schedules. The pixel stand-ins read the frozen
    backbone's tokens of the frame (``base_oft_pixels_oracle`` also the oracle's pooled class
    masks and depth)."""

    def __init__(
        self,
        policy: torch.nn.Module,
        name: str,
        backbone: str | Path | None = None,
        *,
        recalibrated: bool = False,
        self_calibrate: bool = False,
    ) -> None:
        """``recalibrated``: the GSM lifts with the true calibration (entity scenes; the pixel
        stand-ins read no calibration, so it has no effect on them); ``self_calibrate``: the
        GSM fits the camera to the robot (:func:`make_gsm`)."""
        if policy.config.agent != "monolithic":
            raise TypeError(f"{name}: not a monolithic policy")
        self.policy = policy.eval()
        self.name = name
        self.backbone = backbone
        self.recalibrated = recalibrated
        self.self_calibrate = self_calibrate
        self.last_scores: dict[str, Any] = {}

    def reset(self, env: Any) -> None:
        from progal.perception.detector import labels_from_env

        cfg = self.policy.config
        self.policy.set_instructions([env.unwrapped.instruction])
        self.labels = labels_from_env(env) if cfg.oracle_maps else None
        if cfg.scene == "entities":
            self.gsm, self.calib = make_gsm(
                env, cfg.detector, self.backbone, self.recalibrated, self.self_calibrate
            )

    def episode_extra(self) -> dict[str, Any]:
        return episode_extra(self)

    def scene_inputs(self, obs: dict[str, Any]) -> dict[str, torch.Tensor] | None:
        """The scene tokens' inputs of this frame, or None where E_t is empty."""
        cfg = self.policy.config
        if cfg.scene == "entities":
            feats, mask = perceive(self.gsm, self.calib, obs)
            if not mask.any():
                return None
            return {"entity_feats": torch.from_numpy(feats), "entity_mask": torch.from_numpy(mask)}
        inputs = frame_inputs(obs, cfg, self.backbone)
        if cfg.oracle_maps:
            from progal.perception.backbone import oracle_maps

            cam = obs["sensor_data"]["base_camera"]
            seg = np.asarray(cam["segmentation"])[:1, ..., 0]
            inputs["oracle_maps"] = oracle_maps(
                seg, self.labels, np.asarray(cam["depth"])[:1, ..., 0]
            )[0]
        return inputs

    def act(self, obs: dict[str, Any]) -> AgentStep:
        import time

        t0 = time.perf_counter()
        scene = self.scene_inputs(obs)
        if scene is None:  # nothing perceived (nor remembered): hold still, look again
            return AgentStep(hold_action(obs))
        inputs = scene | {"proprio": torch.from_numpy(proprio(obs)), "instr_id": torch.tensor(0)}
        t1 = time.perf_counter()
        out = self.policy.select_action(inputs)
        entropy = out.get("entropy")
        timing = {"backbone_ms": 1e3 * (t1 - t0), "policy_ms": 1e3 * (time.perf_counter() - t1)}
        if "attention" in out:
            self.last_scores = frame_scores(
                out, scene["entity_feats"].numpy(), scene["entity_mask"].numpy(), None
            )
        if "token_entropy" in out:
            self.last_scores["token_entropy"] = float(out["token_entropy"])
        return AgentStep(
            out["action_chunk"].numpy(),
            entropy=float(entropy) if entropy is not None else None,
            timing=timing,
        )


def make_agent(
    policy: torch.nn.Module,
    name: str,
    recalibrated: bool = False,
    backbone: str | Path | None = None,
    self_calibrate: bool = False,
):
    """The agent class a policy's config calls for (its ``agent``, :data:`AGENTS`);
    ``backbone``: the pretrained backbone the learned detector reads through (the profile's);
    ``self_calibrate``: the GSM's self-calibration (default off, :func:`make_gsm`)."""
    return AGENTS[policy.config.agent](
        policy, name, recalibrated=recalibrated, backbone=backbone, self_calibrate=self_calibrate
    )


#: The agent class of each config's ``agent`` (``ProgalConfig.agent``, ``MonolithicConfig.agent``).
AGENTS: dict[str, type[ProgalAgent] | type[MonolithicAgent]] = {
    "progal": ProgalAgent,
    "monolithic": MonolithicAgent,
}
