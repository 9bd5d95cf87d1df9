"""Demo files -> training arrays for :class:`progal.models.modeling.ProgalPolicy`.

:func:`build_training_arrays` runs the GSM over every stored frame of every demo (the same
nominal-calibration GSM the policy sees at test time) and returns, for each step t with an
action (the last observation has none):

- ``entity_feats`` (B, N, 19) float32 and ``entity_mask`` (B, N) bool: E_t padded to N = 16.
- ``q`` (B, 9): TCP position (3), TCP quaternion wxyz (4), finger joints (2)
  (``obs/extra/tcp_pose``, the last two of ``obs/agent/qpos``): ProgalConfig's layout.
- ``actions`` (B, K, 7): the clean expert actions a*_t..a*_{t+K-1} (``expert_actions``; under
  DART noise the executed ones differ), cut at the end of the active sub-goal and padded with
  a zero-motion action that keeps the gripper command (:func:`subgoal_chunk`).
- ``template_tokens`` (B, 8) long: the active sub-goal's template
  (:func:`progal.models.modeling.template_tokens`); the active sub-goal is the count of gripper
  events before t (:func:`progal.perception.alignment.active_subgoal`), the same rule a
  scheduler uses at test time; after the last event it stays at the last sub-goal. The
  templates are the demo's (what pi_slow outputs on training instructions).
- ``instruction_emb`` (B, 384) float32: ``planner.instruction_embedding`` of the instruction.
- ``positive`` (B,) long: the row of e+ (the active sub-goal's alignment pair) in E_t,
  -1 when the sub-goal has no pair, e+'s track is not in E_t, or t is past the last event.
- ``positive_uv`` (B, 2) float32: e+'s GSM centroid projected with the demo's nominal camera
  (``nominal_camera``; the camera is fixed), as image coordinates normalised to [0, 1)
  (u right, v down): the ``no_gsm`` variant's GAC positive is the patch containing it.
  (-1, -1) where ``positive`` is -1 or the point falls outside the image.
- ``episode`` (B,) long and ``step`` (B,) long: bookkeeping for splits (not model inputs).
- with ``with_images=True``, for the monolithic baselines trained on the same demos:
  ``rgb`` (B, H, W, 3) uint8, the stored camera frame at t; ``instr_id`` (B,) long, an index
  into ``instructions``, the list of distinct instructions in order of first appearance;
  ``oracle_maps`` (B, 64, 7) float16, the oracle's pooled class one-hot and depth
  (:func:`progal.perception.backbone.oracle_maps`, for ``base_oft_oracle``); and, when a
  ``backbone`` is given, ``tokens`` (B, 64, token_dim) float16, the frozen backbone's patch
  tokens of the frame (:func:`progal.perception.backbone.frame_tokens`), which the image
  policies read.

Deterministic: the same files and arguments give the same tensors.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from progal.envs.vocabulary import parse_template
from progal.perception.alignment import (
    active_subgoal,
    alignment_pairs,
    gripper_events,
    iter_demo_files,
    track_demo,
)
from progal.perception.detector import DetectorNoise, labels_from_demo
from progal.perception.features import SLICES
from progal.perception.gsm import GSMConfig

MAX_ENTITIES = 16


def project_uv(point: np.ndarray, calib: dict, width: int, height: int) -> np.ndarray:
    """World point (3,) -> normalised image coordinates (2,) with the OpenCV intrinsics and
    world-to-camera extrinsics of ``calib``; (-1, -1) behind the camera or off the image."""
    k = np.asarray(calib["intrinsic_cv"], np.float64)
    ext = np.asarray(calib["extrinsic_cv"], np.float64)[:3, :4]
    cam = ext[:, :3] @ np.asarray(point, np.float64) + ext[:, 3]
    if cam[2] <= 0:
        return np.full(2, -1.0, np.float32)
    uv = np.array(
        [
            (k[0, 0] * cam[0] / cam[2] + k[0, 2]) / width,
            (k[1, 1] * cam[1] / cam[2] + k[1, 2]) / height,
        ]
    )
    if not ((uv >= 0) & (uv < 1)).all():
        return np.full(2, -1.0, np.float32)
    return uv.astype(np.float32)


def subgoal_chunk(actions: np.ndarray, t: int, end: int, chunk: int) -> np.ndarray:
    """a*_t .. a*_{t+K-1}, cut at the active sub-goal's last step ``end`` and padded with a
    zero-motion action that keeps that step's gripper command.

    A chunk never reaches into the next sub-goal: the next sub-goal has another s_t and hence
    another g_t, and a chunk that straddles a gripper event teaches the regression to average
    "close" with "open". At test time the rollout re-observes after a gripper event
    (:func:`progal.evaluation.rollout.run_episode`), so the cut matches what is executed.
    """
    stop = min(t + chunk, end + 1)
    hold = np.zeros((chunk - (stop - t), actions.shape[1]), np.float32)
    hold[:, 6] = actions[end, 6]
    return np.concatenate([actions[t:stop], hold])


def build_training_arrays(
    demo_paths: list[str | Path],
    chunk: int = 8,
    max_entities: int = MAX_ENTITIES,
    config: GSMConfig | None = None,
    noise: DetectorNoise | None = None,
    with_images: bool = False,
    *,
    detector: str,
    backbone: str | Path | None = None,
) -> dict[str, torch.Tensor | list[str]]:
    """Training tensors for ProgalPolicy from demo shards or suite directories (module doc);
    E_t through ``detector`` (``learned`` with the ``backbone`` path, or ``oracle``)."""
    from progal.models.modeling import template_tokens
    from progal.planning.planner import instruction_embedding

    if chunk < 1:
        raise ValueError(f"chunk={chunk!r}: at least 1")
    cols: dict[str, list] = {
        k: []
        for k in (
            "entity_feats",
            "entity_mask",
            "q",
            "actions",
            "template_tokens",
            "instruction_emb",
            "positive",
            "positive_uv",
            "episode",
            "step",
            "rgb",
            "instr_id",
            "tokens",
            "oracle_maps",
        )
    }
    instructions: list[str] = []
    net = None
    if with_images and backbone is not None:
        from progal.perception.backbone import load_backbone

        net = load_backbone(backbone)
    from tqdm import tqdm

    episodes = tqdm(iter_demo_files(demo_paths), desc="training arrays", unit="episode")
    for ep, (meta, traj) in enumerate(episodes):
        shared: list = []  # the learned detector's pass also gives the frames' tokens
        share = net is not None and detector == "learned"
        states = track_demo(
            meta, traj, config, noise, detector, backbone, tokens_out=shared if share else None
        )
        pairs = {p.subgoal: p for p in alignment_pairs(meta, traj, states)}
        actions = np.asarray(traj["expert_actions"], np.float32)
        events = gripper_events(np.asarray(traj["actions"]))
        tcp = np.asarray(traj["obs"]["extra"]["tcp_pose"], np.float32)
        fingers = np.asarray(traj["obs"]["agent"]["qpos"], np.float32)[:, -2:]
        tokens = [template_tokens(parse_template(t)) for t in meta["templates"]]
        emb = torch.from_numpy(np.asarray(instruction_embedding(meta["instruction"]), np.float32))
        calib = meta["nominal_camera"]
        height, width = traj["obs"]["sensor_data"]["base_camera"]["rgb"].shape[1:3]
        ends = [*events, len(actions) - 1]  # the last step of each sub-goal (events end them)
        if with_images:
            if meta["instruction"] not in instructions:
                instructions.append(meta["instruction"])
            from progal.perception.backbone import frame_tokens, oracle_maps

            cam = traj["obs"]["sensor_data"]["base_camera"]
            rgb = np.asarray(cam["rgb"], np.uint8)[: len(actions)]
            depth = np.asarray(cam["depth"])[: len(actions), ..., 0]
            seg = np.asarray(cam["segmentation"])[: len(actions), ..., 0]
            cols["rgb"].extend(rgb)
            cols["instr_id"].extend([instructions.index(meta["instruction"])] * len(actions))
            cols["oracle_maps"].append(oracle_maps(seg, labels_from_demo(meta), depth))
            if net is not None:
                cols["tokens"].append(
                    shared[0][: len(actions)] if share else frame_tokens(net, rgb, depth)
                )
        for t in range(len(actions)):
            feats, mask = states[t].padded(max_entities)
            k = active_subgoal(t, events)
            pair = pairs.get(k) if k < len(events) else None
            pos, uv = -1, np.full(2, -1.0, np.float32)
            if pair is not None and pair.track in states[t].tracks:
                pos = states[t].tracks.index(pair.track)
                uv = project_uv(feats[pos, SLICES["centroid"]], calib, width, height)
            cols["entity_feats"].append(feats)
            cols["entity_mask"].append(mask)
            cols["q"].append(np.concatenate([tcp[t], fingers[t]]))
            cols["actions"].append(subgoal_chunk(actions, t, ends[min(k, len(ends) - 1)], chunk))
            cols["template_tokens"].append(tokens[min(k, len(tokens) - 1)])
            cols["instruction_emb"].append(emb)
            cols["positive"].append(pos)
            cols["positive_uv"].append(uv)
            cols["episode"].append(ep)
            cols["step"].append(t)
    if not cols["q"]:
        raise ValueError(f"no demo episodes in {[str(p) for p in demo_paths]}")
    images: dict[str, torch.Tensor | list[str]] = {}
    if with_images:
        images = {
            "rgb": torch.from_numpy(np.stack(cols["rgb"])),
            "instr_id": torch.tensor(cols["instr_id"], dtype=torch.long),
            "oracle_maps": torch.cat(cols["oracle_maps"]),
            "instructions": instructions,
        }
        if net is not None:
            images["tokens"] = torch.cat(cols["tokens"])
    return images | {
        "entity_feats": torch.from_numpy(np.stack(cols["entity_feats"])),
        "entity_mask": torch.from_numpy(np.stack(cols["entity_mask"])),
        "q": torch.from_numpy(np.stack(cols["q"]).astype(np.float32)),
        "actions": torch.from_numpy(np.stack(cols["actions"])),
        "template_tokens": torch.stack(cols["template_tokens"]),
        "instruction_emb": torch.stack(cols["instruction_emb"]),
        "positive": torch.tensor(cols["positive"], dtype=torch.long),
        "positive_uv": torch.from_numpy(np.stack(cols["positive_uv"])),
        "episode": torch.tensor(cols["episode"], dtype=torch.long),
        "step": torch.tensor(cols["step"], dtype=torch.long),
    }
