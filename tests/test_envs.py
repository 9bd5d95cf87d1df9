"""Contracts of the simulated world: every registered suite, its episodes,
instructions, observations, expert, outcome labels, perturbation hooks and demonstrations."""

from __future__ import annotations

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest

from progal.envs.episode import (
    GOAL_TASKS_PER_LAYOUT,
    OBJECT_COUNT_RANGE,
    SUITE_NAMES,
    EpisodeSpec,
    matching_objects,
    relation_holds,
    sample_episode,
)
from progal.envs.hooks import IdentityHooks
from progal.envs.instructions import (
    HELD_OUT_LEXICON,
    METADATA_WORDS,
    TRAIN_LEXICON,
    check_instruction,
    realise_instruction,
)
from progal.envs.tasks import OUTCOMES, SUITES, env_id

RES = 64  # small frames keep the file fast; the default 128 is checked by render-bench


def _make(suite: str, obs_mode: str = "state_dict", **kw):
    backend = "none" if obs_mode in ("state", "state_dict") else "cpu"
    kw.setdefault("camera_resolution", RES)
    return gym.make(SUITES[suite], obs_mode=obs_mode, render_backend=backend, **kw)


def _rollout(env, steps: int | None = None) -> dict:
    from progal.envs.expert import ScriptedExpert

    expert = ScriptedExpert(env)
    info = {}
    for _ in range(steps or env.unwrapped.spec.max_episode_steps or 400):
        _, _, term, trunc, info = env.step(expert.act())
        if term or trunc:
            break
    return info


# ------------------------------------------------------------------ episodes (pure)
@pytest.mark.parametrize("suite", SUITE_NAMES)
def test_episodes_are_deterministic_unambiguous_and_clean(suite: str) -> None:
    for seed in range(40):
        spec = sample_episode(suite, seed)
        assert spec == sample_episode(suite, seed)
        assert EpisodeSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
        for k, goal in enumerate(spec.subgoals):
            assert matching_objects(spec, goal) == [spec.targets[k]], (suite, seed, goal)
        check_instruction(spec.instruction)
        words = set(spec.instruction.replace(",", " ").split())
        assert not words & METADATA_WORDS
        assert not any(t in spec.instruction for t in spec.templates)
    assert sample_episode(suite, 0) != sample_episode(suite, 1)


def test_suite_specific_structure() -> None:
    spatial = sample_episode("spatial", 3)
    assert spatial.instruction_type == "spatial" and spatial.subgoals[0].relation
    target = spatial.target(0)
    assert sum(o.spec == target.spec for o in spatial.objects) == 2  # an identical twin
    long = sample_episode("long", 3)
    assert [g.action for g in long.subgoals] == ["grasp", "place_on"] * 2
    same = [sample_episode("goal", s) for s in range(GOAL_TASKS_PER_LAYOUT)]
    assert all(s.objects == same[0].objects for s in same)
    assert len({s.templates for s in same}) > 1  # one layout, different goals


def test_relations_and_held_out_lexicon() -> None:
    assert relation_holds("left_of", np.array([0, 0.1]), np.zeros(2))
    assert not relation_holds("left_of", np.array([0, -0.1]), np.zeros(2))
    assert relation_holds("in_front_of", np.array([-0.1, 0.02]), np.zeros(2))
    spec = sample_episode("spatial", 0)
    text = realise_instruction(spec.subgoals, "spatial", np.random.default_rng(0), HELD_OUT_LEXICON)
    check_instruction(text, HELD_OUT_LEXICON)
    with pytest.raises(ValueError, match="outside the lexicon"):
        check_instruction(text, TRAIN_LEXICON)


def test_bad_arguments_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match="unknown suite 'kitchen'"):
        sample_episode("kitchen", 0)
    with pytest.raises(ValueError, match="unknown suite"):
        env_id("kitchen")
    lo, hi = OBJECT_COUNT_RANGE["object"]
    with pytest.raises(ValueError, match=rf"n_objects=99 .*\[{lo}, {hi}\]"):
        sample_episode("object", 0, n_objects=99)
    with pytest.raises(ValueError, match="n_objects=1 is out of range"):
        gym.make(SUITES["spatial"], obs_mode="state_dict", render_backend="none", n_objects=1)
    with pytest.raises(TypeError):
        gym.make(SUITES["goal"], obs_mode="state_dict", render_backend="none", no_such_kwarg=1)
    with pytest.raises(ValueError, match="camera_resolution"):
        gym.make(SUITES["goal"], obs_mode="state_dict", render_backend="none", camera_resolution=7)
    with pytest.raises(TypeError, match="perturbation="):
        gym.make(SUITES["goal"], obs_mode="state_dict", render_backend="none", perturbation=3)


# ------------------------------------------------------------------------ envs
@pytest.mark.render
@pytest.mark.parametrize("suite", list(SUITES))
def test_expert_solves_and_labels_success(suite: str) -> None:
    env = _make(suite)
    try:
        for seed in (0, 1):
            env.reset(seed=seed)
            info = _rollout(env)
            assert bool(info["success"]), (suite, seed, env.unwrapped.outcome())
            assert env.unwrapped.outcome() == "success"
            assert int(info["subgoal_index"]) == len(env.unwrapped.episode.subgoals)
    finally:
        env.close()


@pytest.mark.render
@pytest.mark.parametrize("suite", list(SUITES))
def test_seeded_reset_reproduces_image_observations(suite: str) -> None:
    env = _make(suite, "rgb+depth+segmentation")
    try:
        obs_a, _ = env.reset(seed=5)
        env.step(np.zeros(7, np.float32))
        env.reset(seed=6)
        obs_b, _ = env.reset(seed=5)
        cam_a, cam_b = obs_a["sensor_data"]["base_camera"], obs_b["sensor_data"]["base_camera"]
        for key in ("rgb", "depth", "segmentation"):
            assert np.array_equal(cam_a[key].numpy(), cam_b[key].numpy()), key
        assert np.allclose(obs_a["agent"]["qpos"].numpy(), obs_b["agent"]["qpos"].numpy())
        assert (
            cam_a["rgb"].shape == (1, RES, RES, 3) and cam_a["rgb"].dtype.is_floating_point is False
        )
        assert (
            cam_a["depth"].shape == (1, RES, RES, 1) and str(cam_a["depth"].dtype) == "torch.int16"
        )
        assert cam_a["segmentation"].shape == (1, RES, RES, 1)
        # every object's instance mask is in the frame, and maps back to its ObjectSpec
        u = env.unwrapped
        seg = cam_a["segmentation"][0, ..., 0].numpy()
        for e in u.entities():
            assert u.spec_of_segmentation_id(e.segmentation_id) == e.spec
        visible = [int((seg == e.segmentation_id).sum()) > 0 for e in u.entities()]
        assert sum(visible) >= len(visible) - 1  # at most one hidden behind the hand
        assert len(u.target_segmentation_ids()) == len(u.episode.subgoals)
    finally:
        env.close()


@pytest.mark.render
@pytest.mark.parametrize("obs_mode", ["state", "state_dict"])
def test_state_observation_shapes(obs_mode: str) -> None:
    env = _make("long", obs_mode)
    try:
        obs, _ = env.reset(seed=0)
        obs2, *_ = env.step(np.zeros(7, np.float32))
        if obs_mode == "state":
            assert obs.ndim == 2 and obs.shape == obs2.shape
        else:
            assert obs["agent"]["qpos"].shape == (1, 9)
            assert obs["extra"]["tcp_pose"].shape == (1, 7)
            assert obs["extra"]["object_poses"].shape == (1, 12 * 7)
        assert env.action_space.shape == (7,)
    finally:
        env.close()


@pytest.mark.render
def test_unseeded_resets_give_new_episodes_that_replay() -> None:
    env = _make("long")
    try:
        _, info_a = env.reset()
        spec_a = env.unwrapped.episode
        env.reset()
        assert env.unwrapped.episode != spec_a
        env.reset(seed=info_a["episode_seed"])
        assert env.unwrapped.episode == spec_a
    finally:
        env.close()


@pytest.mark.render
def test_reset_with_episode_option_realises_the_spec() -> None:
    base = sample_episode("object", 11)
    moved = dataclasses.replace(base.objects[0], x=base.objects[0].x + 0.01)
    spec = base.replace(objects=(moved, *base.objects[1:]))
    env = _make("goal")  # any env realises any spec
    try:
        env.reset(seed=2, options={"episode": spec})
        u = env.unwrapped
        assert u.episode == spec and u.instruction == spec.instruction
        poses = u.privileged_state()["object_poses"]
        want = np.array([[p.x, p.y] for p in spec.objects])
        assert np.allclose(poses[:, :2], want, atol=1e-4)
        env.reset(seed=2, options={"episode": spec.to_dict()})
        assert u.episode == spec
    finally:
        env.close()


@pytest.mark.render
def test_outcome_labels() -> None:
    import torch
    from mani_skill.utils.structs.pose import Pose

    env = _make("object")
    try:
        env.reset(seed=4)
        u = env.unwrapped
        assert u.outcome() == "planning_fail"  # nothing done yet
        info = _rollout(env, steps=200)
        assert u.outcome() == "success" and OUTCOMES[int(info["outcome"])] == "success"
        env.reset(seed=4)
        other = next(i for i in range(len(u.episode.objects)) if i != u.episode.targets[0])
        p = u.object_actors[other].pose.p.clone()
        p[0, 0] += 0.06
        u.object_actors[other].set_pose(Pose.create_from_pq(p=p))
        env.step(np.zeros(7, np.float32))
        assert u.outcome() == "grounding_fail"
        env.reset(seed=4)
        from progal.envs.expert import ScriptedExpert

        expert = ScriptedExpert(env)
        for _ in range(200):  # approach with the expert, then never close the gripper
            a = expert.act()
            a[6] = 1.0
            env.step(a)
            if u._reached[0]:
                break
        for _ in range(3):
            env.step(np.zeros(7, np.float32) + np.array([0, 0, 0, 0, 0, 0, 1], np.float32))
        assert u.outcome() == "grasp_fail"
        assert torch.is_tensor(info["subgoal_index"])
    finally:
        env.close()


class _RecordingHooks(IdentityHooks):
    """A test perturbation: changes the words, the camera and q_t; records its calls."""

    name = "test/recording:1"

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.draws: list[float] = []

    def on_episode_spec(self, spec, rng):
        self.calls.append("spec")
        self.draws.append(float(rng.random()))
        return spec

    def on_instruction(self, text, rng):
        self.calls.append("instruction")
        return text.replace("put", "place")

    def on_episode(self, env, rng):
        import sapien

        self.calls.append("episode")
        if env.can_render:
            cam = env._sensors["base_camera"].camera
            cam.set_local_pose(sapien.Pose(p=[0.3, 0.2, 0.5], q=[0.92, 0.0, 0.39, 0.0]))

    def on_obs(self, env, obs, rng):
        self.calls.append("obs")
        obs["agent"]["qpos"] = obs["agent"]["qpos"] + 0.001
        return obs


@pytest.mark.render
def test_perturbation_hooks_are_called_in_order_and_replay() -> None:
    hooks = _RecordingHooks()
    env = _make("object", "rgb+depth+segmentation", perturbation=hooks)
    plain = _make("object", "rgb+depth+segmentation")
    try:
        obs, _ = env.reset(seed=3)
        assert hooks.calls[-4:] == ["spec", "instruction", "episode", "obs"]
        first = hooks.draws[-1]
        env.reset(seed=3)
        assert hooks.draws[-1] == first  # the rng derives from the episode seed
        pobs, _ = plain.reset(seed=3)
        u, p = env.unwrapped, plain.unwrapped
        assert np.allclose(obs["agent"]["qpos"].numpy() - 0.001, pobs["agent"]["qpos"].numpy())
        nominal, true = u.policy_camera_params(), u.policy_camera_params(recalibrated=True)
        for k in ("intrinsic_cv", "extrinsic_cv", "cam2world_gl"):
            assert np.allclose(nominal[k], p.policy_camera_params()[k])
        assert not np.allclose(nominal["extrinsic_cv"], true["extrinsic_cv"])
        assert "place" in u.instruction or u.instruction == p.instruction
        rgb, prgb = (o["sensor_data"]["base_camera"]["rgb"].numpy() for o in (obs, pobs))
        assert not np.array_equal(rgb, prgb)  # the moved camera sees another image
    finally:
        env.close()
        plain.close()


@pytest.mark.render
def test_observe_on_a_state_env_matches_an_image_env() -> None:
    lazy, image = _make("spatial"), None
    lazy.close()
    lazy = gym.make(
        SUITES["spatial"], obs_mode="state_dict", render_backend="cpu", camera_resolution=RES
    )
    image = _make("spatial", "rgb+depth+segmentation")
    try:
        lazy.reset(seed=1)
        obs_i, _ = image.reset(seed=1)
        for _ in range(3):
            a = np.full(7, 0.2, np.float32)
            lazy.step(a)
            obs_i, *_ = image.step(a)
        obs_l = lazy.unwrapped.observe()
        for key in ("rgb", "depth", "segmentation"):
            a_, b_ = (o["sensor_data"]["base_camera"][key].numpy() for o in (obs_l, obs_i))
            assert np.array_equal(a_, b_), key
    finally:
        lazy.close()
        image.close()


@pytest.mark.render
def test_demos_are_written_atomically_and_resume(tmp_path) -> None:
    import h5py

    from progal.envs.demos import DemoSettings, collect_demos, iter_demos

    settings = DemoSettings(resolution=RES, episodes_per_shard=1, noise_fraction=1.0)
    index = collect_demos("object", 2, tmp_path, settings=settings, progress=False)
    assert index["episodes"] + index["skipped"] == 2
    assert not list(tmp_path.rglob("*.part"))
    mtime = (tmp_path / "object" / "shard_0000.h5").stat().st_mtime_ns
    collect_demos("object", 2, tmp_path, settings=settings, progress=False)  # resumes: no rework
    assert (tmp_path / "object" / "shard_0000.h5").stat().st_mtime_ns == mtime
    meta, group = next(iter_demos(tmp_path / "object"))  # group: nested dicts of arrays
    T = meta["elapsed_steps"]
    assert group["actions"].shape == (T, 7) and group["expert_actions"].shape == (T, 7)
    assert group["obs"]["sensor_data"]["base_camera"]["rgb"].shape == (T + 1, RES, RES, 3)
    assert group["obs"]["agent"]["qpos"].shape == (T + 1, 9)
    assert group["subgoal_index"][-1] == 2 and meta["subgoal_boundaries"]
    assert meta["noise_std"] > 0 and not np.array_equal(group["actions"], group["expert_actions"])
    check_instruction(meta["instruction"])
    assert set(meta["nominal_camera"]) == {"intrinsic_cv", "extrinsic_cv", "cam2world_gl"}
    with h5py.File(tmp_path / "object" / "shard_0000.h5") as f:
        assert "traj_0" in f
    # same seeds and settings -> the same bytes (another process would give the same too)
    collect_demos("object", 1, tmp_path / "again", settings=settings, progress=False)
    shard = "object/shard_0000.h5"
    assert (tmp_path / shard).read_bytes() == (tmp_path / "again" / shard).read_bytes()


@pytest.mark.render
def test_a_shard_is_the_same_bytes_whatever_its_worker_recorded_before(tmp_path) -> None:
    """A shard recorded after another in the same process is the shard recorded first, byte for
    byte. (Before every reset built a new PhysX scene, a worker that kept its env between
    shards recorded other trajectories for the same seeds, depending on the pool's scheduling:
    the default profile's demos then differed between two runs; every shard has an env of its
    own since, and every episode a new scene.)"""
    from progal.envs.demos import DemoSettings, collect_demos

    settings = DemoSettings(resolution=RES, episodes_per_shard=1, noise_fraction=1.0)
    collect_demos("long", 3, tmp_path / "after", settings=settings, progress=False)
    collect_demos("long", 1, tmp_path / "first", 2, settings=settings, progress=False)
    after = (tmp_path / "after" / "long" / "shard_0002.h5").read_bytes()
    assert after == (tmp_path / "first" / "long" / "shard_0000.h5").read_bytes()


def _episode_digests(env, seeds: list[int]) -> list[dict[str, str]]:
    """The sha256 of every array of each seed's recorded expert episode (noisy actions)."""
    import hashlib

    from progal.envs.demos import DemoSettings, run_expert_episode

    settings = DemoSettings(resolution=RES, noise_fraction=1.0)

    def flat(tree, prefix=""):
        for k, v in sorted(tree.items()):
            yield from flat(v, f"{prefix}{k}/") if isinstance(v, dict) else [(prefix + k, v)]

    rows = []
    for seed in seeds:
        ep = run_expert_episode(env, seed, settings, record=True)
        assert ep is not None, f"the expert failed seed {seed}"
        arrays = dict(flat(ep["arrays"]))
        digest = {
            k: hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest()
            for k, v in arrays.items()
        }
        rows.append(digest | {"meta": json.dumps(ep["meta"], sort_keys=True)})
    return rows


@pytest.mark.render
@pytest.mark.slow
@pytest.mark.parametrize("perturbation", [None, "background/table:3"])
def test_an_episode_is_a_function_of_its_seed_not_of_the_episodes_before(perturbation) -> None:
    """Episodes k, k+1 of a task recorded after episode k-1 in the same env are those
    recorded alone in a new env, byte for byte (every array: frames, states, actions, poses;
    and the metadata). Every reset builds a new PhysX scene (``reconfiguration_freq=1``); with
    the scene kept across resets, contact and solver state carried over and the same seed
    gave other actions (``scripts/diagnostics/env_history.py``). Demos, evaluation, CAB,
    language ignorance and retrieval all run episodes through this env class."""
    first, rest = [0], [1, 2]

    def digests(keep_scene: bool, seeds: list[int], skip: list[int]) -> list[dict[str, str]]:
        env = _make("spatial", "rgb+depth+segmentation", perturbation=perturbation,
                    **({"reconfiguration_freq": 0} if keep_scene else {}))  # fmt: skip
        try:
            _episode_digests(env, skip)
            return _episode_digests(env, seeds)
        finally:
            env.close()

    after, alone = digests(False, rest, first), digests(False, rest, [])
    if perturbation is None:  # the control: the test sees history where there is some
        assert digests(True, rest, first) != alone, "a kept scene no longer carries history"
    for seed, a, b in zip(rest, after, alone, strict=True):
        assert a == b, f"seed {seed}: {[k for k in a if a[k] != b[k]]} differ"


@pytest.mark.render
def test_panda_lite_draws_collision_meshes() -> None:
    from progal.envs.robot import PandaLite, lite_urdf_path

    text = lite_urdf_path().read_text()
    assert ".glb" not in text and "meshes/collision" in text
    assert PandaLite.uid == "panda_lite"
    env = _make("object")
    try:
        assert env.unwrapped.agent.uid == "panda_lite"
    finally:
        env.close()


_THREE_ENVS = """
import gc
from progal.evaluation.rollout import make_eval_env
frozen = []
for k in range(3):
    env = make_eval_env("spatial", resolution=32)
    frozen.append(gc.get_freeze_count())
    env.close()
print(*frozen)
"""


@pytest.mark.render
@pytest.mark.slow
def test_a_process_freezes_its_heap_once_as_it_makes_its_second_env() -> None:
    """``freeze_heap`` (ManiSkill's ``gc.collect`` on every reconfigure and close then skips
    the long-lived objects): nothing frozen with the first env, the heap frozen as the second
    is made, and nothing more with the third (freezing at every env kept each closed env)."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", _THREE_ENVS], capture_output=True, text=True, check=True
    ).stdout
    first, second, third = map(int, out.strip().splitlines()[-1].split())
    assert first == 0 and second > 100_000 and third == second


_TWO_ENVS = """
import sys, time
import numpy as np
from progal.evaluation.rollout import make_eval_env
from progal.utils import render
if sys.argv[1] == "drop":
    render.keep_render_context = lambda backend: None  # SAPIEN's own behaviour
pictures, first = [], []
for k in range(2):
    env = make_eval_env("spatial", resolution=32)
    env.reset(seed=3)
    t = time.perf_counter()
    pictures.append(env.unwrapped.observe()["sensor_data"]["base_camera"]["rgb"].numpy())
    first.append(time.perf_counter() - t)
    env.close()
    del env
np.save(sys.argv[2], np.stack(pictures))
print(first[1])
"""


@pytest.mark.render
@pytest.mark.slow
def test_a_kept_render_context_spares_each_new_env_its_shader_compile(tmp_path) -> None:
    """With the process's render system kept (``keep_render_context``), an env made after the
    previous one closed takes its first picture without recompiling the shaders; the
    pictures are the same bytes as SAPIEN renders without it."""
    import subprocess
    import sys

    seconds = {}
    for mode in ("keep", "drop"):
        out = subprocess.run(
            [sys.executable, "-c", _TWO_ENVS, mode, str(tmp_path / f"{mode}.npy")],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        seconds[mode] = float(out.strip().splitlines()[-1])
    kept, dropped = np.load(tmp_path / "keep.npy"), np.load(tmp_path / "drop.npy")
    assert np.array_equal(kept, dropped) and np.array_equal(kept[0], kept[1])
    assert seconds["keep"] < 1.5, seconds  # 0.01-0.02 s on lavapipe; 6.5 s when recompiled
