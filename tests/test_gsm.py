"""GSM contracts: exact lifting on a synthetic depth image; the FIFO entity memory."""

from __future__ import annotations

import numpy as np

from progal.perception.features import ENTITY_FEATURE_DIM, SLICES
from progal.perception.lifting import backproject
from progal.perception.memory import EntityMemory


def _look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """World->camera (OpenCV: x right, y down, z forward) for a camera at eye looking at target."""
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    r = np.stack([x, y, z])
    return np.hstack([r, (-r @ eye)[:, None]])


def test_backprojection_recovers_a_known_point() -> None:
    ext = _look_at(np.array([0.5, -0.4, 0.6]), np.array([0.0, 0.0, 0.1]))
    k = np.array([[80.0, 0, 64], [0, 80.0, 64], [0, 0, 1]])
    point = np.array([0.05, -0.02, 0.12])
    cam = ext[:, :3] @ point + ext[:, 3]
    u, v = k[0, 0] * cam[0] / cam[2] + k[0, 2] - 0.5, k[1, 1] * cam[1] / cam[2] + k[1, 2] - 0.5
    # place the point exactly on a pixel centre: pick depth so that (u, v) are integers
    ui, vi = round(u), round(v)
    z = cam[2]
    depth = np.zeros((128, 128), np.int16)
    depth[vi, ui] = round(z * 1000)
    mask = np.zeros((128, 128), bool)
    mask[vi, ui] = True
    got = backproject(depth, k, ext, mask)[0]
    zq = round(z * 1000) / 1000
    ray = np.array([(ui + 0.5 - 64) / 80 * zq, (vi + 0.5 - 64) / 80 * zq, zq])
    expected = np.linalg.inv(np.vstack([ext, [0, 0, 0, 1]]))[:3] @ np.append(ray, 1)
    np.testing.assert_allclose(got, expected, atol=1e-12)
    assert np.linalg.norm(got - point) < 0.01  # pixel and mm quantisation only


def _node(category: int, xyz: tuple[float, float, float]) -> np.ndarray:
    f = np.zeros(ENTITY_FEATURE_DIM)
    f[SLICES["category"].start + category] = 1
    f[SLICES["centroid"]] = xyz
    return f


def test_fifo_memory_keeps_16_and_drops_the_oldest() -> None:
    mem = EntityMemory()
    for i in range(20):
        mem.update([_node(0, (0.1 * i, 0.0, 0.0))], step=i)
    assert len(mem.nodes) == 16
    assert [n.track for n in mem.nodes] == list(range(4, 20))


def test_memory_tracks_smooths_and_retrieves() -> None:
    mem = EntityMemory(ema=0.5)
    a, b = mem.update([_node(0, (0.0, 0.0, 0.0)), _node(1, (0.2, 0.0, 0.0))], step=0)
    (a2,) = mem.update([_node(0, (0.02, 0.0, 0.0))], step=1)  # b occluded
    assert a2.track == a.track and len(mem.nodes) == 2
    np.testing.assert_allclose(a2.feats[SLICES["centroid"]], [0.01, 0.0, 0.0])
    assert [n.track for n in mem.retrieve([a2])] == [b.track]


# ---------------------------------------------------------------- real rendered frames
import gymnasium as gym  # noqa: E402
import pytest  # noqa: E402

from progal.config import ConfigError  # noqa: E402
from progal.envs.episode import EpisodeSpec, Placed, matching_objects  # noqa: E402
from progal.envs.tasks import SUITES  # noqa: E402
from progal.envs.vocabulary import ObjectSpec, SubGoal, parse_template  # noqa: E402
from progal.perception.detector import (  # noqa: E402
    DetectorNoise,
    Frame,
    SimDetector,
    labels_from_env,
)
from progal.perception.gsm import (  # noqa: E402
    GroundedStateModule,
    entity_colour,
    entity_size,
)
from progal.perception.lifting import camera_position, corrected_centroid  # noqa: E402
from progal.perception.resolution import resolve  # noqa: E402

# A constructed scene: two red mugs (small / large), a green mug, a block left of the green
# mug and a block right of it, two plates.
_SCENE = EpisodeSpec(
    suite="object",
    seed=0,
    objects=(
        Placed(ObjectSpec("mug", "red", "small"), 0.08, -0.15, 0.3),
        Placed(ObjectSpec("mug", "red", "large"), -0.08, -0.15, 1.0),
        Placed(ObjectSpec("mug", "green", "large"), 0.0, 0.02, 0.0),
        Placed(ObjectSpec("block", "yellow", "small"), 0.0, 0.14, 0.2),
        Placed(ObjectSpec("block", "blue", "large"), 0.08, -0.03, 0.0),
        Placed(ObjectSpec("fruit", "blue", "large"), -0.10, 0.12, 0.0),
    ),
    receptacles=(Placed(ObjectSpec("plate", "blue", "large"), -0.08, 0.0, 0.0),),
    instruction="pick up the small red mug and put it on the plate",
    instruction_type="simple",
    subgoals=(parse_template("grasp_small_red_mug"), parse_template("place_on_plate")),
    targets=(0, 0),
)


#: Fixtures that build SAPIEN scenes: the tests using them are marked render (conftest).
RENDER_FIXTURES = ("scenes",)


@pytest.fixture(scope="module")
def scenes() -> list[tuple]:
    """(env entities, frame, nominal calib, privileged state) for 3 object-suite seeds and the
    constructed scene, rendered once."""
    env = gym.make(SUITES["object"], obs_mode="rgb+depth+segmentation", render_backend="cpu")
    out = []
    for seed, spec in ((0, None), (1, None), (2, None), (3, _SCENE)):
        obs, _ = env.reset(seed=seed, options={"episode": spec} if spec else {})
        u = env.unwrapped
        out.append(
            (
                u.entities(),
                labels_from_env(env),
                Frame.from_obs(obs),
                u.policy_camera_params(),
                u.privileged_state(),
                u.episode,
            )
        )
    env.close()
    return out


def _true_id(frame: Frame, mask: np.ndarray) -> int:
    ids, counts = np.unique(frame.segmentation[mask], return_counts=True)
    return int(ids[np.argmax(counts)])


def test_detector_finds_every_object_with_its_category(scenes) -> None:
    for entities, labels, frame, *_ in scenes:
        dets = SimDetector(labels).detect(frame)
        found = {_true_id(frame, d.mask): d.category for d in dets}
        assert found == {e.segmentation_id: e.spec.category for e in entities}
        robot_or_table = set(np.unique(frame.segmentation)) - set(found)
        assert robot_or_table, "the frame also shows robot, table or ground"


def test_noise_knobs_do_what_they_say(scenes) -> None:
    _entities, labels, frame, *_ = scenes[0]
    clean = SimDetector(labels).detect(frame)
    assert SimDetector(labels, DetectorNoise(miss_prob=1.0)).detect(frame) == []
    eroded = SimDetector(labels, DetectorNoise(erosion_px=1)).detect(frame)
    assert len(eroded) == len(clean)
    for a, b in zip(clean, eroded, strict=True):
        assert (b.mask <= a.mask).all() and b.mask.sum() < a.mask.sum()
    flipped = SimDetector(labels, DetectorNoise(label_flip_prob=1.0)).detect(frame)
    assert all(a.category != b.category for a, b in zip(clean, flipped, strict=True))
    for kind in ("blob", "relabel"):
        noisy = SimDetector(labels, DetectorNoise(false_positive_rate=5.0, fp_kind=kind), seed=1)
        out = noisy.detect(frame)
        assert len(out) > len(clean)
        extra = out[len(clean) :]
        assert all(d.confidence < 0.8 for d in extra)
        if kind == "relabel":
            assert all(
                any((d.mask == c.mask).all() and d.category != c.category for c in clean)
                for d in extra
            )
    conf = [
        d.confidence for d in SimDetector(labels, DetectorNoise(confidence_std=0.2)).detect(frame)
    ]
    assert len(set(conf)) > 1 and all(0.05 <= c <= 1.0 for c in conf)
    halves = [
        len(SimDetector(labels, DetectorNoise(miss_prob=0.5), seed=s).detect(frame))
        for s in range(20)
    ]
    assert 0 < np.mean(halves) < len(clean)
    a = SimDetector(labels, DetectorNoise(miss_prob=0.5, confidence_std=0.1), seed=7)
    b = SimDetector(labels, DetectorNoise(miss_prob=0.5, confidence_std=0.1), seed=7)
    assert [(d.category, d.confidence) for d in a.detect(frame)] == [
        (d.category, d.confidence) for d in b.detect(frame)
    ]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"miss_prob": 1.5},
        {"fp_kind": "cloud"},
        {"erosion_px": -1},
        {"false_positive_rate": -0.1},
        {"confidence_std": 2.0},
    ],
)
def test_noise_config_rejects_bad_values(kwargs) -> None:
    with pytest.raises(ConfigError, match=repr(next(iter(kwargs.values())))):
        DetectorNoise(**kwargs)


def _gsm_state(scene):
    _entities, labels, frame, calib, _priv, _spec = scene
    gsm = GroundedStateModule(SimDetector(labels))
    return gsm.update(frame, calib)


def test_perceived_colour_and_size_and_centroid_error(scenes) -> None:
    """Nominal frames: colour and size always right; centroid error < 20 mm for every entity
    (partly hidden plates are the worst) and < 8 mm on average (gsm-error: 4.5 mm mean)."""
    n, size_ok, errs = 0, 0, []
    for scene in scenes:
        entities, _, frame, _calib, priv, _ = scene
        by_id = {e.segmentation_id: e for e in entities}
        state = _gsm_state(scene)
        assert len(state) == len(entities) and all(state.visible)
        for feats, mask in zip(state.feats, state.masks, strict=True):
            e = by_id[_true_id(frame, mask)]
            assert entity_colour(feats) == e.spec.colour, e.spec
            size_ok += entity_size(feats) == e.spec.size
            n += 1
            poses = priv["object_poses"] if e.role == "object" else priv["receptacle_poses"]
            err = np.linalg.norm(feats[SLICES["centroid"]] - poses[e.index][:3])
            assert err < 0.020, (e.spec, err)
            errs.append(err)
    assert size_ok == n and np.mean(errs) < 0.008


def test_corrected_centroid_removes_most_of_the_surface_bias(scenes) -> None:
    from progal.perception.lifting import backproject

    raw, corrected = [], []
    for entities, _, frame, calib, priv, _ in scenes:
        for e in entities:
            if e.role != "object":
                continue
            pts = backproject(
                frame.depth,
                calib["intrinsic_cv"],
                calib["extrinsic_cv"],
                frame.segmentation == e.segmentation_id,
            )
            true = priv["object_poses"][e.index][:3]
            c, _ = corrected_centroid(pts, camera_position(calib["extrinsic_cv"]))
            raw.append(np.linalg.norm(pts.mean(0) - true))
            corrected.append(np.linalg.norm(c - true))
    assert np.mean(raw) > 0.012  # a visible-surface mean is 12-29 mm off
    assert np.mean(corrected) < 0.5 * np.mean(raw)


@pytest.mark.parametrize(
    "template",
    [
        "grasp_small_red_mug",
        "grasp_large_red_mug",
        "grasp_green_mug",
        "grasp_large_blue_block",
        "grasp_block_left_of_green_mug",
        "grasp_block_right_of_green_mug",
        "grasp_fruit_behind_red_mug",
        "place_on_blue_plate",
    ],
)
def test_gamma_picks_the_true_entity(scenes, template) -> None:
    entities, _, frame, _, _, spec = scenes[3]
    goal = parse_template(template)
    truth = matching_objects(spec, goal)
    state = _gsm_state(scenes[3])
    res = resolve(goal, state.feats)
    role = "object" if goal.action == "grasp" else "receptacle"
    if not truth:
        assert res.index is None
        return
    (t,) = truth
    want = next(e.segmentation_id for e in entities if e.role == role and e.index == t)
    assert res.index is not None and not res.ambiguous
    assert _true_id(frame, state.masks[res.index]) == want


def test_gamma_reports_ambiguity_and_takes_the_most_confident() -> None:
    feats = np.stack([_node(1, (0.0, 0.0, 0.03)), _node(1, (0.1, 0.0, 0.03)), _node(0, (0, 0, 0))])
    feats[:, SLICES["confidence"]] = [[0.6], [0.9], [1.0]]
    feats[:, SLICES["colour"].start] = 1.0  # all red
    res = resolve(SubGoal("grasp", "mug"), feats)
    assert res.candidates == (0, 1) and res.ambiguous and res.index == 1
    assert resolve(SubGoal("grasp", "mug", "green"), feats).index is None
    mask = np.array([True, False, True])
    assert resolve(SubGoal("grasp", "mug"), feats, mask).candidates == (0,)


def test_memory_forgets_an_entity_that_left_and_keeps_an_occluded_one(scenes) -> None:
    """Retrieve by the depth test: a node whose place now shows the table is dropped; a node
    hidden behind something nearer is kept."""
    _entities, labels, frame, calib, *_ = scenes[0]
    gsm = GroundedStateModule(SimDetector(labels))
    first = gsm.update(frame, calib)
    target = first.masks[0]
    gone_id = _true_id(frame, target)
    # frame 2: the first entity is gone (its pixels show the floor far behind) ...
    depth = frame.depth.copy()
    depth[target] = 3000
    seg = frame.segmentation.copy()
    seg[target] = 0
    gone = gsm.update(Frame(frame.rgb, depth, seg), calib)
    assert first.tracks[0] not in gone.tracks and len(gone) == len(first) - 1
    # ... whereas an occluder in front of it keeps it in memory (retrieved, not visible)
    gsm2 = GroundedStateModule(SimDetector(labels))
    gsm2.update(frame, calib)
    depth = frame.depth.copy()
    depth[target] = 100
    occluded = gsm2.update(Frame(frame.rgb, depth, seg), calib)
    row = occluded.tracks.index(first.tracks[0])
    assert not occluded.visible[row] and gone_id not in set(np.unique(seg[target]))
