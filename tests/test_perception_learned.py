"""The shared backbone, the learned detector and the detector evaluation, on real demo frames.

One Object-suite demo is recorded with the real writer; the backbone pretrains a few steps on
its frames through the real trainer (resume included); the learned detector reads only RGB-D.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from progal.config import BackboneConfig, ConfigError, TrainConfig
from progal.envs.demos import DemoSettings, make_demo_env, write_shard
from progal.perception.alignment import iter_demo_files, track_demo
from progal.perception.backbone import (
    CLASSES,
    DEPTH_OFFSET_M,
    IGNORE,
    ROBOT,
    SUBCELL_DIM,
    BackbonePretraining,
    DenseBackbone,
    Randomisation,
    class_weights,
    dense_targets,
    load_backbone,
    pixel_classes,
    pretraining_frames,
    randomise,
    save_backbone,
    subcell_pool,
    zoom_crop,
)
from progal.perception.detector import Frame
from progal.perception.detector_eval import match, score_frame
from progal.perception.detector_factory import make_detector
from progal.perception.learned_detector import LearnedDetector
from progal.training.trainer import train

CFG = BackboneConfig(channels=(8, 8, 16), steps=4, batch_size=4, crop=32, frame_stride=8)


#: Fixtures that build SAPIEN scenes: the tests using them are marked render (conftest).
RENDER_FIXTURES = ("shard",)


@pytest.fixture(scope="module")
def shard(tmp_path_factory):
    out = tmp_path_factory.mktemp("demos")
    settings = DemoSettings(resolution=64, noise_fraction=0.0)
    env = make_demo_env("object", settings)
    rec = write_shard("object", 0, [0], out, settings, env=env)
    env.close()
    assert len(rec["episodes"]) == 1, rec["skipped_seeds"]
    return out / "shard_0000.h5"


def test_dense_targets_follow_the_segmentation_and_entity_table() -> None:
    seg = np.zeros((8, 8), np.int32)
    seg[1:4, 1:4] = 7  # a red small block
    seg[5:8, 4:8] = 9  # a blue plate
    seg[0, 7] = 3  # a robot link: not in the table
    ents = [
        {"segmentation_id": 7, "category": "block", "colour": "red", "size": "small"},
        {"segmentation_id": 9, "category": "plate", "colour": "blue", "size": None},
    ]
    lab = dense_targets(seg, ents, sigma=1.0, min_pixels=4)
    assert lab["class"][2, 2] == CLASSES.index("block") and lab["class"][6, 5] == CLASSES.index(
        "plate"
    )
    assert lab["class"][0, 7] == 0 and lab["colour"][0, 0] == IGNORE
    assert lab["size"][6, 5] == IGNORE and lab["size"][2, 2] == 0 and lab["colour"][6, 5] == 2
    # exactly one pixel of value 1 per instance: the focal loss's positives (none would make
    # the loss unnormalised)
    assert lab["centre"][2, 2] == 255 and (lab["centre"] == 255).sum() == 2
    assert lab["centre"][6, 5] < 255 or lab["centre"][6, 6] < 255  # the plate's peak is central


def test_pretraining_runs_resumes_exactly_and_round_trips(shard, tmp_path) -> None:
    frames = pretraining_frames([shard], CFG)
    assert frames["rgb"].dtype == torch.uint8 and frames["class"].shape == frames["depth"].shape
    assert (frames["class"] > 0).any(), "no object pixels in the frames"
    tcfg = TrainConfig(
        steps=CFG.steps, batch_size=CFG.batch_size, lr=CFG.lr, warmup_steps=1, checkpoint_every=2
    )
    meta = {"config": CFG.to_dict(), "name": "backbone"}

    def run(path, stop_at=None):
        torch.manual_seed(0)
        model = BackbonePretraining(CFG, class_weights(frames["class"]))
        r = train(model, frames, tcfg, 0, path, meta, progress=False, stop_at=stop_at)
        return model, r

    whole, r = run(tmp_path / "a.pt")
    assert r.steps == CFG.steps and np.isfinite(r.final_losses["loss"])
    run(tmp_path / "b.pt", stop_at=2)
    resumed, r2 = run(tmp_path / "b.pt")
    assert r2.resumed_from == 2
    for k, v in whole.state_dict().items():
        assert torch.equal(v, resumed.state_dict()[k]), k
    path = save_backbone(tmp_path / "backbone.pt", whole.net, CFG, {"data": "test"})
    loaded = load_backbone(path)
    x = torch.rand(1, 4, 32, 32)
    with torch.no_grad():
        assert torch.equal(loaded(x)["class"], whole.net.eval()(x)["class"])
        assert loaded.tokens(x, 4).shape == (1, 16, loaded.token_dim)


def _square_frame(side: int = 64, depth_m: float = 0.8) -> tuple[torch.Tensor, dict]:
    """A frame (4, side, side) with one 12-px square object at ``depth_m`` on a surface, and
    its labels (class, colour, size, centre with one peak, surface)."""
    seg = np.zeros((side, side), np.int32)
    lo = side // 2 - 6
    seg[lo : lo + 12, lo : lo + 12] = 7
    seg[lo + 14 :, :] = 2  # the table
    ents = [{"segmentation_id": 7, "category": "block", "colour": "red", "size": "small"}]
    lab = dense_targets(seg, ents, sigma=1.5, min_pixels=4, robot_ids=[], surface_ids=[2])
    x = torch.rand(4, side, side)
    x[3] = depth_m - DEPTH_OFFSET_M
    x[3, 0, 0] = -DEPTH_OFFSET_M  # a missing depth pixel
    return x, {k: torch.from_numpy(v) for k, v in lab.items()}


def test_zoom_crop_scales_content_and_depth_together_and_keeps_one_peak() -> None:
    """A crop magnified by s shows the object s^2 times larger and its depth divided by s (as
    if the camera were s times closer); the centre target keeps exactly one positive."""
    x, lab = _square_frame()
    for seed in range(12):
        g = torch.Generator().manual_seed(seed)
        img, out = zoom_crop(x, lab, 32, False, g)
        g = torch.Generator().manual_seed(seed)
        s = 0.7 + 0.7 * float(torch.rand((), generator=g))  # the recipe's first draw
        ratio = 32 / min(64, max(16, round(32 / s)))
        assert img.shape == (4, 32, 32) and out["class"].dtype == lab["class"].dtype
        obj = out["class"] == CLASSES.index("block")
        inside = not (obj[0].any() or obj[-1].any() or obj[:, 0].any() or obj[:, -1].any())
        if obj.sum() >= 16 and inside:  # the whole object in the crop
            assert abs(obj.sum().item() - 144 * ratio**2) <= 2 * 12 * ratio + 4  # edge pixels
            assert (out["centre"] == 255).sum() == 1
        d = img[3][obj] + DEPTH_OFFSET_M
        assert torch.allclose(d, torch.full_like(d, 0.8 / ratio), atol=1e-5)
        assert set(out["colour"].unique().tolist()) <= {IGNORE, 0, 1, 2, 3, 4, 5, 6, 7}


def test_randomise_textures_only_the_surface_and_drops_rgb_with_its_colour(monkeypatch) -> None:
    import progal.perception.backbone as bb

    x, lab = _square_frame(32)
    surface = lab["surface"].bool()
    rgb, depth = x[:3].clone(), x[3:].clone()
    only_texture = Randomisation(
        p_texture=1.0, texture_alpha=(1.0, 1.0), p_exposure=0, p_white_balance=0, p_gamma=0,
        p_blur=0, p_noise=0, p_rgb_dropout=0,
    )  # fmt: skip
    monkeypatch.setattr(bb, "RECIPE", only_texture)
    out, d, drop = randomise(rgb, depth, surface, torch.Generator().manual_seed(0))
    assert not drop and torch.equal(d, depth)
    assert torch.equal(out[:, ~surface], rgb[:, ~surface])
    assert not torch.equal(out[:, surface], rgb[:, surface])
    monkeypatch.setattr(bb, "RECIPE", Randomisation(p_rgb_dropout=1.0))
    out, d, drop = randomise(rgb, depth, surface, torch.Generator().manual_seed(0))
    assert drop and torch.all(out == 0.5)
    # a pretraining crop whose RGB was dropped has no colour target
    monkeypatch.setattr(bb, "RECIPE", Randomisation(p_rgb_dropout=1.0))
    cfg = BackboneConfig(channels=(8, 8, 16), crop=32, randomise=1.0)
    frames = {
        "rgb": (x[:3].permute(1, 2, 0)[None] * 255).to(torch.uint8).repeat(2, 1, 1, 1),
        "depth": ((x[3] + DEPTH_OFFSET_M) * 1000).to(torch.int16)[None].repeat(2, 1, 1),
        **{k: v[None].repeat(2, 1, 1) for k, v in lab.items()},
    }
    model = BackbonePretraining(cfg, class_weights(frames["class"]))
    _, labels = model.augment(frames)
    assert torch.all(labels["colour"] == IGNORE)
    assert torch.isfinite(model(frames)[0])


def test_the_mild_recipe_draws_the_same_crops_whatever_the_randomised_fraction() -> None:
    """``randomise`` draws from its own stream: the crops it leaves alone are the crops of the
    mild recipe, so 0 is exactly the recipe the committed backbones were trained with."""
    _, lab = _square_frame(32)
    frames = {
        "rgb": (torch.rand(6, 32, 32, 3) * 255).to(torch.uint8),
        "depth": torch.full((6, 32, 32), 800, dtype=torch.int16),
        **{k: v[None].repeat(6, 1, 1) for k, v in lab.items()},
    }
    mild = BackbonePretraining(BackboneConfig(channels=(8, 8, 16), crop=16), torch.ones(6))
    some = BackbonePretraining(
        BackboneConfig(channels=(8, 8, 16), crop=16, randomise=0.5), torch.ones(6)
    )
    a, la = mild.augment(frames)
    b, lb = some.augment(frames)
    g = torch.Generator().manual_seed(0 * 1_000_003 + 0 + 7_919_000_000)
    left = ~(torch.rand(6, generator=g) < 0.5)
    assert left.any() and (~left).any()
    assert torch.equal(a[left], b[left]) and torch.equal(la["class"][left], lb["class"][left])


def test_a_robot_class_backbone_labels_the_links_and_round_trips(shard, tmp_path) -> None:
    cfg = BackboneConfig(
        channels=(8, 8, 16), steps=2, batch_size=4, crop=32, frame_stride=8, robot_class=True,
        randomise=0.5,
    )  # fmt: skip
    frames = pretraining_frames([shard], cfg)
    assert (frames["class"] == len(CLASSES)).any(), "no robot pixels in the frames"
    assert frames["surface"].any() and not (frames["surface"].bool() & (frames["class"] > 0)).any()
    assert pixel_classes(True)[-1] == ROBOT
    model = BackbonePretraining(cfg, class_weights(frames["class"], len(pixel_classes(True))))
    tcfg = TrainConfig(steps=2, batch_size=4, lr=1e-3, warmup_steps=1, checkpoint_every=2)
    train(model, frames, tcfg, 0, tmp_path / "s.pt", {"name": "b"}, progress=False)
    path = save_backbone(tmp_path / "backbone.pt", model.net, cfg, {"data": "test"})
    net = load_backbone(path)
    assert net.classes == pixel_classes(True)
    assert net(torch.rand(1, 4, 32, 32))["class"].shape[1] == len(CLASSES) + 1


def test_demos_without_the_label_ids_are_refused_with_the_fix(shard, monkeypatch) -> None:
    import progal.envs.demos as demos

    real = demos.iter_demo_files

    def old(paths):
        for meta, traj in real(paths):
            yield {k: v for k, v in meta.items() if k != "robot_segmentation_ids"}, traj

    monkeypatch.setattr(demos, "iter_demo_files", old)
    with pytest.raises(ValueError, match="record the demos again"):
        pretraining_frames([shard], BackboneConfig(robot_class=True))


def _plane_depth(side: int, k: np.ndarray, normal, dist, raised: np.ndarray | None = None):
    """Depth (mm) of a tilted plane n . p = dist seen by intrinsics ``k``; pixels in
    ``raised`` lie 20 mm nearer the camera along the normal (an object on it)."""
    v, u = np.mgrid[0:side, 0:side].astype(float)
    ray = np.stack([(u + 0.5 - k[0, 2]) / k[0, 0], (v + 0.5 - k[1, 2]) / k[1, 1], np.ones_like(u)])
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    d = np.full((side, side), float(dist))
    if raised is not None:
        d[raised] -= 0.02
    return np.round(1000 * d / np.tensordot(n, ray, 1)).astype(np.int16)


def test_lies_flat_tells_a_pattern_on_the_table_from_an_object_on_it() -> None:
    from progal.perception.lifting import lies_flat

    k = np.array([[80.0, 0, 32], [0, 80.0, 32], [0, 0, 1]])
    mask = np.zeros((64, 64), bool)
    mask[28:36, 28:36] = True
    normal = (0.0, -0.6, -0.8)  # a table seen from above and in front
    assert lies_flat(_plane_depth(64, k, normal, -0.7), k, mask)
    assert not lies_flat(_plane_depth(64, k, normal, -0.7, raised=mask), k, mask)
    assert not lies_flat(np.zeros((64, 64), np.int16), k, mask)  # no depth: no evidence


def test_no_real_entity_lies_flat_and_the_bare_table_does(shard) -> None:
    """On real demo frames: every object and plate mask with 30+ pixels rises above the
    surface around it; a patch of bare table does not."""
    from progal.perception.lifting import lies_flat

    checked = {"entities": 0, "table": 0}
    for meta, traj in iter_demo_files([shard]):
        cam = traj["obs"]["sensor_data"]["base_camera"]
        k = np.asarray(meta["nominal_camera"]["intrinsic_cv"])
        table = meta["surface_segmentation_ids"][0]
        for t in range(0, len(cam["depth"]), 25):
            seg, depth = np.asarray(cam["segmentation"][t, ..., 0]), np.asarray(cam["depth"][t])
            for e in meta["entities"]:
                mask = seg == e["segmentation_id"]
                if mask.sum() >= 30:
                    assert not lies_flat(depth, k, mask), (t, e["name"])
                    checked["entities"] += 1
            v, u = np.argwhere(seg == table)[len(np.argwhere(seg == table)) // 2]
            patch = np.zeros_like(seg, bool)
            patch[v - 3 : v + 3, u - 3 : u + 3] = True
            if (seg[patch] == table).all():
                assert lies_flat(depth, k, patch), t
                checked["table"] += 1
    assert checked["entities"] >= 10 and checked["table"] >= 2, checked


def test_learned_robot_pixels_need_a_robot_class() -> None:
    from progal.perception.learned_detector import LearnedRobotPixels

    frame = Frame(
        rgb=np.zeros((32, 32, 3), np.uint8),
        depth=np.full((32, 32), 800, np.int16),
        segmentation=np.zeros((32, 32), np.int32),
    )
    with pytest.raises(ValueError, match="no robot class"):
        LearnedRobotPixels(LearnedDetector(DenseBackbone((8, 8, 16))))
    pixels = LearnedRobotPixels(LearnedDetector(DenseBackbone((8, 8, 16), robot_class=True)))
    mask, links = pixels(frame)
    assert mask.shape == (32, 32) and mask.dtype == bool and links is None


def test_learned_detector_reads_pixels_only(shard, tiny_backbone) -> None:
    """The segmentation is never read: scrambling it changes no detection."""
    det = make_detector("learned", backbone=tiny_backbone)
    assert isinstance(det, LearnedDetector)
    for meta, traj in iter_demo_files([shard]):  # the h5 file is open inside the loop only
        check_pixels_only(det, meta, traj, tiny_backbone)


def check_pixels_only(det, meta, traj, tiny_backbone) -> None:
    frame = Frame.from_demo(traj, 0)
    scrambled = Frame(
        frame.rgb,
        frame.depth,
        np.random.default_rng(0)
        .permutation(frame.segmentation.ravel())
        .reshape(frame.segmentation.shape),
    )
    a, b = det.detect(frame), det.detect(scrambled)
    assert [(d.category, d.box) for d in a] == [(d.category, d.box) for d in b]
    for d in a:
        assert d.mask.shape == frame.depth.shape and d.category in CLASSES[1:]
        assert 0 < d.confidence <= 1
    # the batched pass over a demo's stored frames equals the per-frame detector
    from progal.perception.learned_detector import StoredFramesDetector

    n = traj["obs"]["sensor_data"]["base_camera"]["rgb"].shape[0]
    cam = traj["obs"]["sensor_data"]["base_camera"]
    stored = StoredFramesDetector(det, np.asarray(cam["rgb"]), np.asarray(cam["depth"])[..., 0])
    for t in (0, n - 1):
        if t:
            for _ in range(n - 2):
                stored.detect(frame)
        a, b = stored.detect(Frame.from_demo(traj, t)), det.detect(Frame.from_demo(traj, t))
        assert [(d.category, d.box) for d in a] == [(d.category, d.box) for d in b]
        assert np.allclose([d.confidence for d in a], [d.confidence for d in b], atol=1e-6)
    states = track_demo(meta, traj, detector="learned", backbone=tiny_backbone)
    assert len(states) == traj["obs"]["sensor_data"]["base_camera"]["rgb"].shape[0]


def test_subcell_pool_finds_the_centre_peak_inside_its_cell() -> None:
    """The sub-cell token channels: a single centre peak gives its offset from the cell's
    centre (cell units), the depth under it and the peak logit; the token width agrees."""
    centre = torch.full((1, 1, 16, 16), -10.0)
    centre[0, 0, 3, 13] = 10.0
    depth = torch.zeros(1, 1, 16, 16)
    depth[0, 0, 3, 13] = 0.5
    out = subcell_pool(centre, depth, 2)
    assert out.shape == (1, 4, SUBCELL_DIM)
    u, v, d, peak = out[0, 1].tolist()  # row 0, column 1: pixels 0-7 x 8-15
    assert (u, v) == pytest.approx((5.5 / 8 - 0.5, 3.5 / 8 - 0.5), abs=1e-4)
    assert (d, peak) == pytest.approx((0.5, 10.0), abs=1e-4)
    assert out[0, 0, :2].abs().max() < 1e-6  # an empty cell: uniform weights, centred
    with pytest.raises(ValueError, match="multiple"):
        subcell_pool(torch.zeros(1, 1, 12, 12), torch.zeros(1, 1, 12, 12), 8)
    net = DenseBackbone(channels=(8, 8, 16))
    assert net.tokens(torch.zeros(1, 4, 32, 32), 8).shape == (1, 64, net.token_dim)


def test_touching_instances_are_split_at_their_centre_peaks() -> None:
    """Two touching blocks form one component; the centre heatmap has two peaks."""

    class Fixed(DenseBackbone):
        def forward(self, x):
            h, w = x.shape[-2:]
            cls = torch.full((1, len(CLASSES), h, w), -10.0)
            cls[0, 0] = 10
            cls[0, 0, 4:10, 2:14], cls[0, 1, 4:10, 2:14] = -10, 10  # one block-class region
            ctr = torch.full((1, 1, h, w), -10.0)
            ctr[0, 0, 7, 5] = ctr[0, 0, 7, 10] = 5.0
            return {"class": cls, "centre": ctr}

    frame = Frame(
        np.zeros((16, 16, 3), np.uint8),
        np.full((16, 16), 800, np.int16),
        np.zeros((16, 16), np.int32),
    )
    dets = LearnedDetector(Fixed((4, 4, 4))).detect(frame)
    assert [d.category for d in dets] == ["block", "block"]
    assert dets[0].mask.sum() == dets[1].mask.sum() == 36
    assert not (dets[0].mask & dets[1].mask).any()


def test_detector_factory_and_scoring_errors() -> None:
    with pytest.raises(ConfigError, match="pretrained backbone"):
        make_detector("learned")
    with pytest.raises(ConfigError, match="choose one of"):
        make_detector("yolo")
    with pytest.raises(ConfigError, match="id table"):
        make_detector("oracle")
    with pytest.raises(ConfigError, match=r"backbone\.crop"):
        BackboneConfig(crop=30)


def test_matching_and_frame_score_against_a_hand_made_case() -> None:
    from types import SimpleNamespace

    from progal.perception.detector import Detection, mask_box

    seg = np.zeros((10, 10), np.int32)
    seg[1:5, 1:5] = 1
    seg[6:9, 6:9] = 2
    seg[0, 9] = 3  # an instance too small to count
    m1 = seg == 1
    half = np.zeros_like(m1)
    half[1:3, 1:5] = True  # IoU 0.5 with instance 1 only if alone: here the duplicate
    dets = [
        Detection(m1, mask_box(m1), "block", 0.9),
        Detection(seg == 3, (9, 0, 10, 1), "mug", 0.5),
        Detection(half, mask_box(half), "block", 0.5),
    ]
    truth = {1: seg == 1, 2: seg == 2}
    assert [(i, k) for i, k, _ in match(dets, truth)] == [(0, 1)]
    spec = SimpleNamespace(category="block", colour="red", size="small")
    ents = {k: SimpleNamespace(spec=spec) for k in (1, 2, 3)}
    calib = {"intrinsic_cv": np.eye(3), "extrinsic_cv": np.eye(4)[:3]}
    out = score_frame(
        dets,
        Frame(np.zeros((10, 10, 3), np.uint8), np.full((10, 10), 500), seg),
        ents,
        {k: np.zeros(3) for k in ents},
        calib,
        4,
    )
    # one true positive, one false positive (the duplicate half mask), the tiny one ignored
    assert (out["tp"], out["fp"], out["gt"]) == ([1], [1], [2])
    assert out["category_ok"] == [True]
