"""The four ManiSkill3 suites: one base task, one registered env per suite.

``gym.make(SUITES["spatial"], obs_mode=..., render_backend=..., perturbation=None, ...)``
makes a tabletop scene with the Panda (``panda_lite`` by default, :mod:`progal.envs.robot`)
under ``pd_ee_delta_pose`` and one third-person camera ``base_camera``.

Interface used by the other stages (names are a contract):

- ``env.reset(seed=s)`` realises ``sample_episode(suite, s)``; ``env.reset(seed=s,
  options={"episode": spec})`` realises a given :class:`~progal.envs.episode.EpisodeSpec` (or
  its ``to_dict()``), whatever suite the spec names. ``seed`` still drives the robot's initial
  joint noise and the perturbation rng.
- ``env.unwrapped.episode`` (the spec after ``on_episode_spec``), ``.instruction`` (after
  ``on_instruction``), ``.templates`` (the sub-goal templates), ``.subgoal_index``.
- ``env.unwrapped.entities()``: one :class:`Entity` per object and plate of the episode:
  role, index, :class:`~progal.envs.vocabulary.ObjectSpec`, segmentation id
  (``actor.per_scene_id``), whether it is a target. ``spec_of_segmentation_id(i)`` maps an
  instance-mask id back to its ObjectSpec (the detector's "as released" category knowledge;
  colour and size a GSM must perceive itself). ``target_segmentation_ids()``: one per sub-goal.
  ``robot_segmentation_ids()`` (link ids and names), ``surface_segmentation_ids()`` (table and
  floor): pretraining labels only.
- ``env.unwrapped.policy_camera_params(recalibrated=False)``: the NOMINAL ``intrinsic_cv``,
  ``extrinsic_cv``, ``cam2world_gl`` of ``base_camera`` (numpy, unbatched), recorded before any
  perturbation; ``recalibrated=True`` gives the true current ones (the labelled "recalibrated"
  evaluation mode). Never read ``obs["sensor_param"]`` in a policy: it is the true (possibly
  perturbed) calibration.
- ``env.unwrapped.observe(obs_mode)``: render an image observation now, from an env made with
  ``obs_mode="state_dict"``: the same dict an image-mode env returns (pixel-identical), so
  that a policy executing action chunks renders only when it needs a new frame (measured:
  about 3x fewer rendering milliseconds a step for 8-action chunks).
- ``info`` from ``evaluate()``: ``success``, ``outcome`` (an index into :data:`OUTCOMES`),
  ``subgoal_index``; ``env.unwrapped.outcome()`` gives the label as a string.
- ``env.unwrapped.privileged_state()``: object and plate poses, grasp state; for the scripted
  expert and for evaluating the GSM only. No model trains on it.

Outcome labels (those of tab:failure_modes), decided from flags that only ever turn on within an
episode: ``success`` (every object of the instruction rests on its plate, released);
``grounding_fail`` (an object the instruction does not name was moved > 3 cm or lifted: "touched or
grasped a wrong object"); ``grasp_fail`` (the gripper came within :data:`REACH_DIST` of the current
target, and the target is not held now: "reached the right object, did not hold it", including
drops); ``planning_fail`` (anything else: never reached the target, a wrong order, or holding the
right object at time-out). Labels are meaningful at the episode's end; mid-episode they say what the
label would be if it ended now.

The current sub-goal index is a function of the state, not of the history: with pairs
(grasp o_j, place_on p_j), j* = the first pair whose object is not on its plate; the index is
2 j* + 1 while o_j* is grasped, else 2 j*. So a policy cannot be out of step with it.

Scenes from a pool: every scene holds ``pool_copies`` actors of each of the 32 object specs
and one plate of each colour, parked off the table; a reset moves the episode's actors into
place, so segmentation ids are the same in every episode. Every reset also reconfigures
(``reconfiguration_freq=1``: a new PhysX scene, built in the same order), so that an episode
is a function of its seed alone: with one scene kept across resets, the same seed gave other
actions after other episodes had run in the env (contact and solver state carried over;
``scripts/diagnostics/env_history.py``). It costs about 5% of an episode's time. A spec
with more copies of one ObjectSpec than ``pool_copies`` raises a clear error at reset.
Single-env (CPU simulation) only: ``num_envs`` must be 1.

Departures from the paper's LIBERO setup (for the Departures table), each applied to every
model alike: primitive objects instead of LIBERO's meshes (:mod:`progal.envs.objects`); the
Panda drawn with its collision meshes (:mod:`progal.envs.robot`, 8 ms instead of 23 ms a
rendered 128 x 128 step here); fruit with rolling damping; one third-person camera (no wrist
camera) 0.6 m from the workspace with a 45 degree FOV, so that the smallest object covers
>= 100 pixels at 128 x 128 (PickCube's camera makes objects 5-8 px across); all four
suites are pick-and-place (LIBERO-Goal also opens drawers and turns on stoves).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.envs.utils.observations import parse_obs_mode_to_struct
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.registration import register_env
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs.pose import Pose

import progal.envs.robot  # noqa: F401  (registers panda_lite)
from progal.envs.episode import (
    OBJECT_COUNT_RANGE,
    SUITE_NAMES,
    EpisodeSpec,
    sample_episode,
)
from progal.envs.hooks import EpisodeHooks, episode_rng
from progal.envs.objects import (
    ALL_OBJECT_SPECS,
    PLATE_RADIUS,
    PLATE_SPECS,
    PLATE_THICKNESS,
    build_object,
    geometry,
    grasp_offset,
    yaw_quat,
)
from progal.envs.perturbations import resolve_hooks
from progal.envs.vocabulary import ObjectSpec

SUITES: dict[str, str] = {
    "spatial": "ProGAL-Spatial-v1",
    "object": "ProGAL-Object-v1",
    "goal": "ProGAL-Goal-v1",
    "long": "ProGAL-Long-v1",
}
OUTCOMES: tuple[str, ...] = ("success", "grounding_fail", "grasp_fail", "planning_fail")
MAX_EPISODE_STEPS: dict[str, int] = {"spatial": 200, "object": 200, "goal": 200, "long": 400}
# Fixed sizes of the padded privileged arrays in state observations.
MAX_OBJECTS = 12
MAX_RECEPTACLES = len(PLATE_SPECS)
REACH_DIST = 0.03
MOVED_DIST = 0.03
PLACE_TOL = PLATE_RADIUS - 0.02
# The camera (world frame): in front of the table, looking back at the robot and down.
CAMERA_EYE = (0.42, 0.0, 0.50)
CAMERA_TARGET = (-0.03, 0.0, 0.0)
CAMERA_FOV = math.radians(45)
ROBOT_BASE = (-0.615, 0.0, 0.0)
# Unused actors rest on the floor (z = -0.92, under the table) 10 m behind the camera, where
# they sleep instead of falling for ever.
_PARK_Z = -0.80


def env_id(suite: str) -> str:
    """The registered env id of a suite; a clear error for an unknown one."""
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}: valid are {', '.join(SUITES)}")
    return SUITES[suite]


@dataclass(frozen=True)
class Entity:
    """One object or plate of the current episode, as the detector may know it."""

    role: str  # "object" | "receptacle"
    index: int  # into EpisodeSpec.objects / .receptacles
    spec: ObjectSpec
    segmentation_id: int
    is_target: bool


class ProGALTableEnv(BaseEnv):
    """Base task: pick-and-place of primitive objects onto coloured plates (module docstring).

    Subclasses set ``SUITE``; the scene, the instruction and the sub-goals come from
    :func:`progal.envs.episode.sample_episode` or from ``options={"episode": spec}``.
    """

    SUITE: ClassVar[str] = ""
    SUPPORTED_ROBOTS: ClassVar[list[str]] = ["panda_lite", "panda"]
    SUPPORTED_REWARD_MODES: ClassVar[tuple[str, ...]] = ("none", "sparse")

    def __init__(
        self,
        *args: Any,
        robot_uids: str = "panda_lite",
        perturbation: str | EpisodeHooks | None = None,
        n_objects: int | None = None,
        camera_resolution: int = 128,
        robot_init_qpos_noise: float = 0.02,
        pool_copies: int = 2,
        **kwargs: Any,
    ) -> None:
        if self.SUITE not in SUITE_NAMES:
            raise ValueError(f"{type(self).__name__} has no valid SUITE ({self.SUITE!r})")
        lo, hi = OBJECT_COUNT_RANGE[self.SUITE]
        if n_objects is not None and (not isinstance(n_objects, int) or not lo <= n_objects <= hi):
            raise ValueError(
                f"n_objects={n_objects!r} is out of range for suite {self.SUITE!r}: "
                f"choose an integer in [{lo}, {hi}]"
            )
        if not isinstance(camera_resolution, int) or not 32 <= camera_resolution <= 512:
            raise ValueError(f"camera_resolution={camera_resolution!r}: an int in [32, 512]")
        if pool_copies < 1:
            raise ValueError(f"pool_copies={pool_copies!r}: at least 1")
        if kwargs.get("num_envs", 1) != 1:
            raise ValueError(f"num_envs={kwargs['num_envs']!r}: ProGAL tasks are single-env")
        # a new PhysX scene on every reset: an episode is then a function of its seed alone
        # (with the scene kept, one env's episodes depended on the episodes before them:
        # contacts and solver state carried over). 0 keeps the scene (diagnostics only).
        kwargs.setdefault("reconfiguration_freq", 1)
        kwargs.setdefault("control_mode", "pd_ee_delta_pose")
        kwargs.setdefault("reward_mode", "sparse")
        self.hooks = resolve_hooks(perturbation)
        self.n_objects = n_objects
        self.camera_resolution = camera_resolution
        self.robot_init_qpos_noise = robot_init_qpos_noise
        self.pool_copies = pool_copies
        self.episode: EpisodeSpec | None = None
        self.instruction = ""
        self._hook_rng: np.random.Generator | None = None
        self._nominal_params: dict[str, np.ndarray] | None = None
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    # ------------------------------------------------------------------ scene
    @property
    def _default_sensor_configs(self) -> list[CameraConfig]:
        pose = sapien_utils.look_at(eye=CAMERA_EYE, target=CAMERA_TARGET)
        r = self.camera_resolution
        return [CameraConfig("base_camera", pose, r, r, CAMERA_FOV, 0.01, 10)]

    @property
    def _default_human_render_camera_configs(self) -> CameraConfig:
        pose = sapien_utils.look_at(eye=CAMERA_EYE, target=CAMERA_TARGET)
        return CameraConfig("render_camera", pose, 512, 512, CAMERA_FOV, 0.01, 10)

    def _load_agent(self, options: dict) -> None:
        super()._load_agent(options, sapien.Pose(p=list(ROBOT_BASE)))

    def _load_scene(self, options: dict) -> None:
        self.table_scene = TableSceneBuilder(self, robot_init_qpos_noise=0)
        self.table_scene.build()
        self._pool: dict[ObjectSpec, list] = {}
        slot = 0
        for spec in ALL_OBJECT_SPECS + PLATE_SPECS:
            copies = 1 if spec.category == "plate" else self.pool_copies
            self._pool[spec] = []
            for c in range(copies):
                actor = build_object(self.scene, spec, f"{spec.name}_{c}", self._park(slot))
                self._pool[spec].append(actor)
                slot += 1

    @staticmethod
    def _park(slot: int) -> tuple[float, float, float]:
        """Where an unused actor waits: on the floor, out of every camera's view."""
        return (10.0 + 0.3 * (slot % 10), 0.3 * (slot // 10), _PARK_Z)

    # ---------------------------------------------------------------- episode
    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        """ManiSkill's reset; an unseeded reset draws the episode seed from the main rng, so
        that it, too, gives a new episode that replays from ``info["episode_seed"]``
        (ManiSkill keeps the old episode seed otherwise and randomises through torch)."""
        if seed is None and self._main_rng is not None:
            seed = int(self._main_rng.randint(2**31))
        obs, info = super().reset(seed=seed, options=options)
        info["episode_seed"] = int(self._episode_seed[0])
        return obs, info

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict) -> None:
        seed = int(self._episode_seed[0])
        spec = options.get("episode")
        if spec is None:
            spec = sample_episode(self.SUITE, seed, self.n_objects)
        elif isinstance(spec, dict):
            spec = EpisodeSpec.from_dict(spec)
        self._hook_rng = episode_rng(seed, self.hooks.name) if self.hooks else None
        if self.hooks:
            spec = self.hooks.on_episode_spec(spec, self._hook_rng)
        self.episode = spec
        self.instruction = (
            self.hooks.on_instruction(spec.instruction, self._hook_rng)
            if self.hooks
            else spec.instruction
        )
        with torch.device(self.device):
            self.table_scene.initialize(env_idx)
            self._reset_robot(env_idx)
            self._place_actors(spec)
        self._restore_nominal_camera()
        self._reset_flags()
        if self.hooks:
            self.hooks.on_episode(self, self._hook_rng)

    def _reset_robot(self, env_idx: torch.Tensor) -> None:
        qpos = self.agent.keyframes["rest"].qpos
        noise = self._batched_episode_rng[env_idx].normal(0, self.robot_init_qpos_noise, len(qpos))
        qpos = qpos + noise
        qpos[..., -2:] = 0.04
        self.agent.reset(qpos)
        self.agent.robot.set_pose(sapien.Pose(p=list(ROBOT_BASE)))

    def _place_actors(self, spec: EpisodeSpec) -> None:
        used: dict[ObjectSpec, int] = {}
        self.object_actors: list = []
        self.receptacle_actors: list = []
        for placed_list, actors in (
            (spec.objects, self.object_actors),
            (spec.receptacles, self.receptacle_actors),
        ):
            for p in placed_list:
                k = used.get(p.spec, 0)
                if k >= len(self._pool[p.spec]):
                    raise ValueError(
                        f"the episode has {k + 1} copies of {p.spec.name}; this env's pool has "
                        f"{len(self._pool[p.spec])} (raise pool_copies= at gym.make)"
                    )
                used[p.spec] = k + 1
                actor = self._pool[p.spec][k]
                z = geometry(p.spec).rest_z
                actor.set_pose(Pose.create_from_pq(p=[p.x, p.y, z], q=yaw_quat(p.yaw)))
                actors.append(actor)
        slot = 0
        active = {id(a) for a in self.object_actors + self.receptacle_actors}
        for actors in self._pool.values():
            for a in actors:
                if id(a) not in active:
                    a.set_pose(Pose.create_from_pq(p=self._park(slot)))
                slot += 1
        for a in self.object_actors:
            a.set_linear_velocity(torch.zeros(3))
            a.set_angular_velocity(torch.zeros(3))

    def _restore_nominal_camera(self) -> None:
        """Every episode starts from the nominal camera (perturbations set absolute values)."""
        if "base_camera" not in self._sensors:
            self._nominal_params = None
            return
        cam = self._sensors["base_camera"]
        cfg = cam.config
        cam.camera.set_local_pose(cfg.pose.sp)
        cam.camera.set_fovy(cfg.fov, compute_x=True)
        cam.camera._cached_intrinsic_matrix = None
        self._nominal_params = {k: v[0].cpu().numpy().copy() for k, v in cam.get_params().items()}

    def _reset_flags(self) -> None:
        n = len(self.episode.objects)
        self._initial_xyz = np.stack([self._xyz(a) for a in self.object_actors]) if n else None
        named = {
            self.episode.targets[k]
            for k, g in enumerate(self.episode.subgoals)
            if g.action == "grasp"
        }
        self._unnamed = [i for i in range(n) if i not in named]
        pairs = self.episode.placements()
        self._reached = [False] * len(pairs)
        self._wrong_moved = False
        self.subgoal_index = 0

    # ------------------------------------------------------------- evaluation
    @staticmethod
    def _xyz(actor) -> np.ndarray:
        return actor.pose.p[0].cpu().numpy()

    def _on_plate(self, obj: int, plate: int) -> bool:
        o, p = self._xyz(self.object_actors[obj]), self._xyz(self.receptacle_actors[plate])
        geo = geometry(self.episode.objects[obj].spec)
        bottom = o[2] - geo.rest_z
        return bool(
            np.linalg.norm(o[:2] - p[:2]) <= PLACE_TOL and abs(bottom - PLATE_THICKNESS) <= 0.015
        )

    def is_grasping(self, obj: int) -> bool:
        """Whether object ``obj`` is held: ManiSkill's two-finger contact test, or (it
        flickers on round objects) the gripper is closing on the object, which is lifted
        off the surface and sits between the fingertips."""
        actor = self.object_actors[obj]
        if bool(self.agent.is_grasping(actor)[0]):
            return True
        spec = self.episode.objects[obj].spec
        o = self._xyz(actor)
        grasp_pt = o + grasp_offset(spec)
        tcp = self.agent.tcp.pose.p[0].cpu().numpy()
        width = float(self.agent.robot.get_qpos()[0, -2:].sum())
        lifted = o[2] - geometry(spec).rest_z > PLATE_THICKNESS + 0.01
        return bool(lifted and width < 0.075 and np.linalg.norm(tcp - grasp_pt) < 0.025)

    def evaluate(self) -> dict[str, torch.Tensor]:
        if self.episode is None:  # during construction, before the first episode
            return {"success": torch.zeros(1, dtype=torch.bool)}
        pairs = self.episode.placements()
        tcp = self.agent.tcp.pose.p[0].cpu().numpy()
        done = [self._on_plate(o, p) and not self.is_grasping(o) for o, p in pairs]
        j = next((i for i, d in enumerate(done) if not d), len(pairs))
        held = j < len(pairs) and self.is_grasping(pairs[j][0])
        self.subgoal_index = 2 * j + int(held)
        if j < len(pairs):
            obj = pairs[j][0]
            grasp_pt = self._xyz(self.object_actors[obj]) + grasp_offset(
                self.episode.objects[obj].spec
            )
            if held or np.linalg.norm(tcp - grasp_pt) <= REACH_DIST:
                self._reached[j] = True
        for i in self._unnamed:
            d = self._xyz(self.object_actors[i]) - self._initial_xyz[i]
            if np.linalg.norm(d[:2]) > MOVED_DIST or d[2] > 0.02:
                self._wrong_moved = True
        success = j == len(pairs)
        if success:
            label = "success"
        elif self._wrong_moved:
            label = "grounding_fail"
        elif self._reached[j] and not held:
            label = "grasp_fail"
        else:
            label = "planning_fail"
        self._outcome = label
        return {
            "success": torch.tensor([success]),
            "outcome": torch.tensor([OUTCOMES.index(label)]),
            "subgoal_index": torch.tensor([self.subgoal_index]),
        }

    def outcome(self) -> str:
        """The outcome label of the episode so far (module docstring)."""
        return self._outcome

    def compute_sparse_reward(self, obs: Any, action: torch.Tensor, info: dict) -> torch.Tensor:
        return info["success"].float()

    # ------------------------------------------------------------ observation
    def _get_obs_extra(self, info: dict) -> dict[str, torch.Tensor]:
        extra = {"tcp_pose": self.agent.tcp.pose.raw_pose}
        struct = self.obs_mode_struct
        if (struct.state or struct.state_dict) and self.episode is not None:
            priv = self.privileged_state()
            obj = np.zeros((MAX_OBJECTS, 7), np.float32)
            obj[: len(priv["object_poses"])] = priv["object_poses"][:MAX_OBJECTS]
            rec = np.zeros((MAX_RECEPTACLES, 7), np.float32)
            rec[: len(priv["receptacle_poses"])] = priv["receptacle_poses"]
            extra["object_poses"] = torch.from_numpy(obj.reshape(1, -1))
            extra["receptacle_poses"] = torch.from_numpy(rec.reshape(1, -1))
        return extra

    def get_obs(self, info: dict | None = None, unflattened: bool = False) -> Any:
        obs = super().get_obs(info, unflattened)
        if self.hooks and self.episode is not None:
            obs = self.hooks.on_obs(self, obs, self._hook_rng)
        return obs

    def observe(self, obs_mode: str = "rgb+depth+segmentation") -> dict[str, Any]:
        """Render an image observation now (module docstring), through ``on_obs`` too."""
        saved = self._obs_mode, self.obs_mode_struct
        self._obs_mode, self.obs_mode_struct = obs_mode, parse_obs_mode_to_struct(obs_mode)
        try:
            return self.get_obs(self.get_info(), unflattened=True)
        finally:
            self._obs_mode, self.obs_mode_struct = saved

    # --------------------------------------------------------------- queries
    @property
    def can_render(self) -> bool:
        return "base_camera" in self._sensors

    @property
    def templates(self) -> tuple[str, ...]:
        return self.episode.templates

    def policy_camera_params(self, recalibrated: bool = False) -> dict[str, np.ndarray]:
        """The calibration a policy may use: nominal unless ``recalibrated``."""
        if not self.can_render:
            raise RuntimeError("no camera: this env was made with render_backend='none'")
        if recalibrated:
            params = self._sensors["base_camera"].get_params()
            return {k: v[0].cpu().numpy().copy() for k, v in params.items()}
        return {k: v.copy() for k, v in self._nominal_params.items()}

    def entities(self) -> list[Entity]:
        spec = self.episode
        grasp_targets = {
            t for g, t in zip(spec.subgoals, spec.targets, strict=True) if g.action == "grasp"
        }
        place_targets = {
            t for g, t in zip(spec.subgoals, spec.targets, strict=True) if g.action == "place_on"
        }
        out = []
        for role, placed, actors, targets in (
            ("object", spec.objects, self.object_actors, grasp_targets),
            ("receptacle", spec.receptacles, self.receptacle_actors, place_targets),
        ):
            for i, (p, a) in enumerate(zip(placed, actors, strict=True)):
                out.append(Entity(role, i, p.spec, int(a.per_scene_id[0]), i in targets))
        return out

    def spec_of_segmentation_id(self, seg_id: int) -> ObjectSpec | None:
        """The ObjectSpec of an instance-mask id, or None (robot, table, background)."""
        for e in self.entities():
            if e.segmentation_id == seg_id:
                return e.spec
        return None

    def robot_segmentation_ids(self) -> dict[int, str]:
        """``{segmentation id: link name}`` of the robot's links (the backbone's ``robot``
        pixel class and the oracle's robot pixels for self-calibration)."""
        return {int(link.per_scene_id[0]): link.name for link in self.agent.robot.links}

    def surface_segmentation_ids(self) -> list[int]:
        """The segmentation ids of the table and the floor (where the backbone's pretraining
        composites its procedural textures)."""
        ts = self.table_scene
        return [int(a.per_scene_id[0]) for a in (ts.table, ts.ground) if a is not None]

    def target_segmentation_ids(self) -> list[int]:
        """The segmentation id of each sub-goal's target, in sub-goal order."""
        spec = self.episode
        out = []
        for g, t in zip(spec.subgoals, spec.targets, strict=True):
            actors = self.object_actors if g.action == "grasp" else self.receptacle_actors
            out.append(int(actors[t].per_scene_id[0]))
        return out

    def privileged_state(self) -> dict[str, np.ndarray]:
        """Object/plate poses (x, y, z, qw, qx, qy, qz) and the TCP pose: expert and GSM
        evaluation only (module docstring)."""
        return {
            "object_poses": np.stack(
                [a.pose.raw_pose[0].cpu().numpy() for a in self.object_actors]
            ).astype(np.float32),
            "receptacle_poses": np.stack(
                [a.pose.raw_pose[0].cpu().numpy() for a in self.receptacle_actors]
            ).astype(np.float32),
            "tcp_pose": self.agent.tcp.pose.raw_pose[0].cpu().numpy().astype(np.float32),
        }


def _register(suite: str, doc: str) -> type[ProGALTableEnv]:
    cls = type(
        f"ProGAL{suite.capitalize()}Env", (ProGALTableEnv,), {"SUITE": suite, "__doc__": doc}
    )
    return register_env(SUITES[suite], max_episode_steps=MAX_EPISODE_STEPS[suite])(cls)


_COMMON_SUCCESS = f"""
**Success Conditions:**
- every object the instruction names rests on its plate (xy within {PLACE_TOL * 1000:.0f} mm of
  the plate centre, bottom within 15 mm of the plate top) and the gripper has let go of it.
- outcome labels (success / grounding_fail / grasp_fail / planning_fail): module docstring.
"""

ProGALSpatialEnv = _register(
    "spatial",
    """**Task Description:** pick up the object that stands in a spatial relation to a unique
reference object and put it on the plate ("pick up the block left of the mug and put it on the
plate"). Two identical copies of the target's kind are on the table: only the relation tells
them apart (LIBERO-Spatial). Instruction type: spatial.

**Randomizations:**
- target kind (category, colour, size), reference category, relation (left of, right of,
  in front of, behind), 3-4 objects (one distractor of a third category at most), one plate
- positions: the target 10-14 cm from the reference along the relation; everything else
  uniform in the workspace without overlap; yaw uniform; robot joints + N(0, 0.02) rad
"""
    + _COMMON_SUCCESS,
)
ProGALObjectEnv = _register(
    "object",
    """**Task Description:** pick up the object named by its attributes and put it on the plate
("pick up the small red mug and put it on the plate"); about half of the distractors share the
target's category, so colour or size must be read (LIBERO-Object). Instruction type: simple.

**Randomizations:**
- 3-5 objects with distinct (category, colour, size), one plate of a random colour
- the fewest attributes that single the target out, one more with probability 0.25
- positions uniform in the workspace without overlap; yaw uniform; robot joints + N(0, 0.02)
"""
    + _COMMON_SUCCESS,
)
ProGALGoalEnv = _register(
    "goal",
    """**Task Description:** one fixed layout per block of 8 consecutive seeds (4 objects, two
plates), a different goal per seed ("put the green mug on the blue plate"): the scene alone
cannot say what to do, only the instruction can (LIBERO-Goal). Instruction type: relational.

**Randomizations:**
- layout (objects, plates, positions, yaws) from seed // 8; the goal (object, plate) from seed
- robot joints + N(0, 0.02) rad
"""
    + _COMMON_SUCCESS,
)
ProGALLongEnv = _register(
    "long",
    """**Task Description:** two chained pick-and-places onto two plates ("put the red block on the
blue plate, then put the yellow ball on the green plate"), four sub-goals (grasp, place_on,
grasp, place_on) (LIBERO-Long). Instruction type: relational.

**Randomizations:**
- 4 objects with distinct attributes, two plates; which two objects go to which plate
- positions uniform in the workspace without overlap; yaw uniform; robot joints + N(0, 0.02)
"""
    + _COMMON_SUCCESS,
)
