"""The perturbation suite: registry, stated magnitudes, determinism, no leaks.

Pure parts (registry, image/depth corruptions, language grammar, layout on EpisodeSpecs) run
without a renderer; the env tests share one 64 px ProGAL-Object env and parametrize over
every registered sub-dimension, so a new entry is covered without being named here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from progal.envs import language as L
from progal.envs.episode import (
    CLEARANCE,
    WORKSPACE_X,
    WORKSPACE_Y,
    matching_objects,
    sample_episode,
)
from progal.envs.hooks import episode_rng
from progal.envs.instructions import METADATA_WORDS
from progal.envs.objects import geometry
from progal.envs.perturbations import (
    DIMENSIONS,
    LEVELS,
    PERTURBATIONS,
    PerturbationError,
    make_perturbation,
    perturbation_names,
)
from progal.envs.perturbations import image as I
from progal.envs.perturbations.appearance import restore_nominal
from progal.envs.perturbations.camera import look_point
from progal.envs.perturbations.layout import MARGIN, MIN_GAP
from progal.envs.perturbations.sensor import RGBCorruption

KEYS = list(PERTURBATIONS)


# ---- registry --------------------------------------------------------------------------
def test_every_dimension_and_the_named_sub_dimensions_exist():
    assert {cls.dimension for cls in PERTURBATIONS.values()} == set(DIMENSIONS)
    for key in ("camera/viewpoint", "camera/fov", "robot/init", "robot/drift", "robot/jitter"):
        assert key in PERTURBATIONS
    assert len(perturbation_names()) == 5 * len(PERTURBATIONS)


@pytest.mark.parametrize("key", KEYS)
def test_each_level_states_its_magnitude(key):
    cls = PERTURBATIONS[key]
    texts = [cls.magnitude(level) for level in LEVELS]
    assert len(set(texts)) == 5, texts  # five different stated magnitudes
    p = make_perturbation(f"{key}:3")
    assert p.name == f"{key}:3" and p.level == 3 and p.params == cls.schedule[2]


@pytest.mark.parametrize(
    "bad, says",
    [
        ("camera/zoom:3", "camera/viewpoint"),
        ("nonsense", "robot/drift"),
        ("camera/viewpoint:0", "1, 2, 3, 4, 5"),
        ("camera/viewpoint:6", "1, 2, 3, 4, 5"),
        ("camera/viewpoint", "LEVEL"),
        ("camera/viewpoint:x", "LEVEL"),
    ],
)
def test_unknown_name_or_level_lists_the_valid_ones(bad, says):
    with pytest.raises(PerturbationError, match=says):
        make_perturbation(bad)


def test_recalibrated_is_a_camera_mode_only():
    assert make_perturbation("camera/fov:2", recalibrated=True).recalibrated
    with pytest.raises(PerturbationError, match="camera dimension only"):
        make_perturbation("light/colour:2", recalibrated=True)


# ---- image and depth corruptions (pure) ------------------------------------------------
def _scene_image(seed: int = 0) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    img = np.zeros((2, 64, 64, 3), np.uint8)
    img[:, 16:48, 16:48] = rng.integers(60, 200, (2, 1, 1, 3))
    img[:, :, 40:] += 40
    return torch.from_numpy(img)


RGB_KEYS = [k for k, cls in PERTURBATIONS.items() if issubclass(cls, RGBCorruption)]


@pytest.mark.parametrize("key", RGB_KEYS)
def test_rgb_corruptions_change_pixels_and_replay_from_the_seed(key):
    def corrupt(level: int, seed: int) -> torch.Tensor:
        obs = {"sensor_data": {"cam": {"rgb": _scene_image()}}}
        p = make_perturbation(f"{key}:{level}")
        return p.on_obs(None, obs, np.random.default_rng(seed))["sensor_data"]["cam"]["rgb"]

    clean = _scene_image().float()
    d1 = (corrupt(1, 0).float() - clean).abs().mean()
    d5 = (corrupt(5, 0).float() - clean).abs().mean()
    assert d1 > 0.3 and d5 > d1, (d1, d5)
    assert torch.equal(corrupt(3, 7), corrupt(3, 7))
    assert corrupt(3, 7).dtype == torch.uint8 and corrupt(3, 7).shape == clean.shape


def test_gaussian_noise_has_the_stated_sigma():
    x = torch.full((1, 3, 64, 64), 0.5)
    for level, sigma in zip(LEVELS, (0.08, 0.12, 0.18, 0.26, 0.38), strict=True):
        p = make_perturbation(f"sensor/gaussian:{level}")
        noisy = p.corrupt(x, np.random.default_rng(level))
        assert abs(float((noisy - x).std()) - sigma) < 0.01


def test_depth_noise_has_the_stated_sigma_and_dropout():
    depth = torch.full((1, 96, 96, 1), 1000, dtype=torch.int16)  # 1 m
    for level in LEVELS:
        p = make_perturbation(f"sensor/depth:{level}")
        out = p.on_obs(None, {"sensor_data": {"c": {"depth": depth}}}, np.random.default_rng(1))
        z = out["sensor_data"]["c"]["depth"].float()
        kept = z[z > 0]
        assert abs(float((z == 0).float().mean()) - p.params["dropout"]) < 0.01
        assert abs(float((kept - 1000).std()) - p.params["sigma_mm_at_1m"]) < 0.25 + 0.1 * level
    assert out["sensor_data"]["c"]["depth"].dtype == torch.int16


def test_motion_kernel_is_a_normalised_line():
    k = I.motion_kernel(5, 2, 0.0)
    assert abs(float(k.sum()) - 1) < 1e-6
    r = k.shape[0] // 2
    assert float(k[r, r:].sum()) > 0.99  # angle 0: all weight on the centre row, one side


# ---- language (pure) -------------------------------------------------------------------
INSTRUCTIONS = [
    sample_episode(s, seed).instruction
    for s in ("spatial", "object", "goal", "long")
    for seed in range(6)
] + ["pick up the red one and put it on the plate"]


def test_filler_text_has_no_lexicon_or_metadata_word():
    for text in L.FILLER_TEXTS:
        assert L.tokenize(text) == [], text
        assert not set(text.lower().replace(".", "").split()) & METADATA_WORDS, text


@pytest.mark.parametrize("kind", L.REWRITE_KINDS)
def test_rewrites_keep_the_meaning_and_leak_nothing(kind):
    # perturbation names, except words the task's own vocabulary uses ("closer to the robot")
    lexicon_words = {w for phrase in L.LEXICON for w in phrase}
    names = {w for k in PERTURBATIONS for w in k.replace("/", " ").replace("_", " ").split()}
    names -= lexicon_words
    for i, text in enumerate(INSTRUCTIONS):
        for level in LEVELS:
            for j in range(8):
                out = L.rewrite(text, kind, level, np.random.default_rng([i, level, j]))
                assert L.meaning(out) == L.meaning(text), (text, out)
                words = set(out.lower().replace(".", " ").replace(",", " ").split())
                assert not words & (METADATA_WORDS | names), (out, words & METADATA_WORDS)
                assert not any(ch.isdigit() for ch in out), out
                assert any(t.held_out for t in L.tokenize(out)), out  # held-out words used


def test_paraphrase_level_is_the_number_of_edits():
    text = "pick up the small red block and put it on the blue plate"
    n_slots = len([t for t in L.tokenize(text) if t.kind != "receptacle"])
    for level in LEVELS:
        out = L.paraphrase(text, level, np.random.default_rng(level))
        held = sum(t.held_out for t in L.tokenize(out))
        frames = sum(f in out.lower() for _, f in L.FRAMES)
        assert held == min(level, n_slots) and held + frames == level, out


def test_rewrite_levels_grow_with_the_level():
    text = INSTRUCTIONS[3]
    for kind in ("distraction", "reasoning"):
        n = [L.rewrite(text, kind, lv, np.random.default_rng(0)).count(".") for lv in LEVELS]
        assert n == sorted(n) and n[-1] > n[0], (kind, n)


# ---- layout on specs (pure) ------------------------------------------------------------
def _shift_cm(spec, level, seed):
    p = make_perturbation(f"layout/target_shift:{level}")
    new = p.on_episode_spec(spec, episode_rng(seed, p.name))
    return p, new


@pytest.mark.parametrize("level", LEVELS)
def test_target_shift_has_the_stated_mean_and_keeps_the_task(level):
    shifts = []
    for seed in range(24):
        spec = sample_episode("object", seed)
        _, new = _shift_cm(spec, level, seed)
        t = spec.targets[0]
        shifts.append(100 * float(np.linalg.norm(new.objects[t].xy - spec.objects[t].xy)))
        assert all(matching_objects(new, g) == matching_objects(spec, g) for g in spec.subgoals)
    mean = make_perturbation(f"layout/target_shift:{level}").params["mean_cm"]
    assert abs(np.mean(shifts) - mean) < 0.08 * mean, (np.mean(shifts), mean)


@pytest.mark.parametrize("level", LEVELS)
def test_distractors_add_level_objects_without_overlap_or_ambiguity(level):
    for suite in ("spatial", "object", "goal", "long"):
        spec = sample_episode(suite, level)
        p = make_perturbation(f"layout/distractors:{level}")
        new = p.on_episode_spec(spec, episode_rng(level, p.name))
        assert len(new.objects) == len(spec.objects) + level
        assert new.objects[: len(spec.objects)] == spec.objects
        for g in spec.subgoals:
            assert matching_objects(new, g) == matching_objects(spec, g)
        n_orig = len(spec.objects)  # original objects first, then distractors, then plates
        placed = list(new.objects[:n_orig]) + list(new.receptacles) + list(new.objects[n_orig:])
        n_orig += len(new.receptacles)
        for a in range(len(placed)):
            assert WORKSPACE_X[0] - MARGIN <= placed[a].x <= WORKSPACE_X[1] + MARGIN
            assert WORKSPACE_Y[0] - MARGIN <= placed[a].y <= WORKSPACE_Y[1] + MARGIN
            for b in range(a):
                gap = np.linalg.norm(placed[a].xy - placed[b].xy)
                ra, rb = geometry(placed[a].spec).footprint, geometry(placed[b].spec).footprint
                assert gap >= ra + rb + (MIN_GAP if max(a, b) >= n_orig else CLEARANCE) - 1e-9


# ---- in the env ------------------------------------------------------------------------
#: Fixtures that build SAPIEN scenes: the tests using them are marked render (conftest).
RENDER_FIXTURES = ("env",)


@pytest.fixture(scope="module")
def env():
    import gymnasium as gym

    import progal.envs.tasks  # noqa: F401
    from progal.envs.tasks import SUITES

    e = gym.make(
        SUITES["object"],
        obs_mode="rgb+depth+segmentation",
        render_backend="cpu",
        camera_resolution=64,
    )
    yield e
    e.close()


def _reset(env, name, seed=3):
    restore_nominal(env)
    env.unwrapped.hooks = make_perturbation(name) if name else None
    obs, _ = env.reset(seed=seed)
    return obs


def _rgb(obs):
    return obs["sensor_data"]["base_camera"]["rgb"].float()


@pytest.mark.parametrize("key", KEYS)
def test_same_seed_same_perturbed_episode(env, key):
    a = _reset(env, f"{key}:4")
    text_a, applied_a = env.unwrapped.instruction, env.unwrapped.hooks.applied
    b = _reset(env, f"{key}:4")
    cam_a, cam_b = a["sensor_data"]["base_camera"], b["sensor_data"]["base_camera"]
    assert torch.equal(cam_a["rgb"], cam_b["rgb"]) and torch.equal(cam_a["depth"], cam_b["depth"])
    assert torch.equal(a["agent"]["qpos"], b["agent"]["qpos"])
    assert env.unwrapped.instruction == text_a and env.unwrapped.hooks.applied == applied_a


def _camera_key_params(env):
    nominal = env.unwrapped.policy_camera_params()
    true = env.unwrapped.policy_camera_params(recalibrated=True)
    return nominal, true


def _pose(cam2world_gl):
    import sapien

    # OpenGL camera (x right, y up, -z forward) -> SAPIEN camera (x forward, y left, z up)
    m = np.asarray(cam2world_gl, dtype=float)
    gl_to_sapien = np.array([[0, -1, 0, 0], [0, 0, 1, 0], [-1, 0, 0, 0], [0, 0, 0, 1.0]])
    return sapien.Pose(m @ gl_to_sapien)


@pytest.mark.parametrize("level", LEVELS)
def test_camera_moves_by_the_stated_amount_and_the_policy_is_not_told(env, level):
    nominal_params = (_reset(env, None), env.unwrapped.policy_camera_params())[1]
    for sub in ("viewpoint", "distance", "rotation"):
        _reset(env, f"camera/{sub}:{level}")
        nominal, true = _camera_key_params(env)
        for k in nominal:  # the policy's calibration stays the nominal one
            np.testing.assert_allclose(nominal[k], nominal_params[k])
        p0, p1 = _pose(nominal["cam2world_gl"]), _pose(true["cam2world_gl"])
        params = env.unwrapped.hooks.params
        pivot = look_point(p0)
        v0, v1 = p0.p - pivot, p1.p - pivot
        if sub == "viewpoint":
            az = math.degrees(math.atan2(v1[1], v1[0]) - math.atan2(v0[1], v0[0]))
            az = (az + 180) % 360 - 180
            el = math.degrees(
                math.asin(v1[2] / np.linalg.norm(v1)) - math.asin(v0[2] / np.linalg.norm(v0))
            )
            assert (
                abs(abs(az) - params["azimuth_deg"]) < 0.1
                and abs(el - params["elevation_deg"]) < 0.1
            )
            np.testing.assert_allclose(look_point(p1), pivot, atol=1e-4)  # still looks there
        elif sub == "distance":
            ratio = np.linalg.norm(v1) / np.linalg.norm(v0)
            assert abs(ratio - params["factor"]) < 1e-3
        else:
            f0 = p0.to_transformation_matrix()[:3, 0]
            f1 = p1.to_transformation_matrix()[:3, 0]
            angle = math.degrees(math.acos(np.clip(f0 @ f1, -1, 1)))
            assert abs(angle - params["angle_deg"]) < 0.05
            np.testing.assert_allclose(p1.p, p0.p, atol=1e-5)


@pytest.mark.parametrize("level", LEVELS)
def test_fov_changes_the_renderer_intrinsics_not_the_policy_ones(env, level):
    obs = _reset(env, f"camera/fov:{level}")
    nominal, true = _camera_key_params(env)
    ratio = true["intrinsic_cv"][1, 1] / nominal["intrinsic_cv"][1, 1]
    s = env.unwrapped.hooks.params["focal_scale"]
    assert min(abs(ratio - s), abs(ratio - 1 / s)) < 1e-3, (ratio, s)
    np.testing.assert_allclose(
        obs["sensor_param"]["base_camera"]["intrinsic_cv"][0], true["intrinsic_cv"], rtol=1e-5
    )


@pytest.mark.parametrize("level", LEVELS)
def test_robot_joint_perturbations_have_the_stated_norm(env, level):
    _reset(env, None)
    q_nominal = env.unwrapped.agent.robot.get_qpos()[0, :7].numpy().copy()
    _reset(env, f"robot/init:{level}")
    q_init = env.unwrapped.agent.robot.get_qpos()[0, :7].numpy()
    radius = env.unwrapped.hooks.params["radius_rad"]
    assert abs(np.linalg.norm(q_init - q_nominal) - radius) < 1e-3

    obs = _reset(env, f"robot/drift:{level}")
    p = env.unwrapped.hooks
    readings = [obs["agent"]["qpos"][0, :7] - env.unwrapped.agent.robot.get_qpos()[0, :7]]
    obs, *_ = env.step(torch.zeros(1, 7))
    readings.append(obs["agent"]["qpos"][0, :7] - env.unwrapped.agent.robot.get_qpos()[0, :7])
    for r in readings:  # the same offset every step, of the stated norm
        assert abs(float(r.norm()) - p.params["norm_rad"]) < 1e-4
    torch.testing.assert_close(readings[0], readings[1])

    obs = _reset(env, f"robot/jitter:{level}")
    sigma = env.unwrapped.hooks.params["sigma_rad"]
    noise = []
    for _ in range(6):
        noise.append(
            (obs["agent"]["qpos"][0, :7] - env.unwrapped.agent.robot.get_qpos()[0, :7]).numpy()
        )
        obs, *_ = env.step(torch.zeros(1, 7))
    noise = np.stack(noise)
    assert 0.6 * sigma < noise.std() < 1.4 * sigma
    assert np.abs(np.diff(noise, axis=0)).min() > 0  # fresh noise every step


APPEARANCE = [k for k, c in PERTURBATIONS.items() if c.dimension in ("light", "background")]


@pytest.mark.parametrize("key", APPEARANCE)
def test_light_and_background_change_the_image_more_at_higher_levels(env, key):
    nominal = _rgb(_reset(env, None))
    d1 = float((_rgb(_reset(env, f"{key}:1")) - nominal).abs().mean())
    d5 = float((_rgb(_reset(env, f"{key}:5")) - nominal).abs().mean())
    assert d1 > 1.0 and d5 > d1, (d1, d5)
    restore_nominal(env)
    assert torch.equal(_rgb(_reset(env, None)), nominal)  # and nothing carries over


def test_language_and_layout_reach_the_env(env):
    _reset(env, None)
    original = env.unwrapped.instruction
    n = len(env.unwrapped.episode.objects)
    _reset(env, "language/reasoning:3")
    assert env.unwrapped.instruction != original
    assert L.meaning(env.unwrapped.instruction) == L.meaning(original)
    _reset(env, "layout/distractors:2")
    assert len(env.unwrapped.entities()) == n + 2 + len(env.unwrapped.episode.receptacles)


def test_drift_moves_the_tcp_reading_by_forward_kinematics(env):
    """A drifted encoder reading implies a drifted TCP pose; with no drift FK equals the truth."""
    from progal.envs.perturbations.robot import tcp_pose_from_joints

    obs = _reset(env, None)
    q = env.unwrapped.agent.robot.get_qpos()[0].numpy()
    np.testing.assert_allclose(
        tcp_pose_from_joints(env, q)[:3], obs["extra"]["tcp_pose"][0, :3].numpy(), atol=1e-5
    )
    obs = _reset(env, "robot/drift:5")
    true_tcp = env.unwrapped.agent.tcp.pose.raw_pose[0, :3].numpy()
    read_tcp = obs["extra"]["tcp_pose"][0, :3].numpy()
    expected = tcp_pose_from_joints(env, obs["agent"]["qpos"][0].numpy())[:3]
    np.testing.assert_allclose(read_tcp, expected, atol=1e-5)
    assert np.linalg.norm(read_tcp - true_tcp) > 0.005  # 0.25 rad of drift moves it by cm
