"""Demo files -> training arrays for :class:`progal.models.modeling.ProgalPolicy`.

:func:`build_training_arrays` runs the GSM over every stored frame of every demo (the same
nominal-calibration GSM the policy sees at test time) and returns, for each step t with an
action (the last observation has none):

- ``entity_feats`` (B, N, 19) float32 and ``entity_mask`` (B, N) bool: E_t padded to N = 16.
- ``q`` (B, 9): TCP position (3), TCP quaternion wxyz (4), finger joints (2)
  (``obs/extra/tcp_pose``, the last two of ``obs/agent/qpos``): ProgalConfig's layout.
- ``actions`` (B, K, 7): the clean expert actions a*_t..a*_{t+K-1} (``expert_actions``; under
  DART noise the executed ones differ). Past the episode's end the chunk is padded with a
  zero-motion action that keeps the last gripper command (the robot holds still, which is
  what the expert does once done).
- ``template_tokens`` (B, 8) long: the active sub-goal's template
  (:func:`progal.models.modeling.template_tokens`); the active sub-goal is the count of gripper
  events before t (:func:`progal.perception.alignment.active_subgoal`), the same rule a
  scheduler uses at test time; after the last event it stays at the last sub-goal. The
  templates are the demo's (what pi_slow outputs on training instructions).
- ``instruction_emb`` (B, 384) float32: ``planner.instruction_embedding`` of the instruction.
- ``positive`` (B,) long: the row of e+ (the active sub-goal's alignment pair) in E_t,
  -1 when the sub-goal has no pair, e+'s track is not in E_t, or t is past the last event.
- ``episode`` (B,) long and ``step`` (B,) long: bookkeeping for splits (not model inputs).
- with ``with_images=True``, for the monolithic baselines trained on the same demos:
  ``rgb`` (B, H, W, 3) uint8, the stored camera frame at t; ``instr_id`` (B,) long, an index
  into ``instructions``, the list of distinct instructions in order of first appearance.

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
from progal.perception.detector import DetectorNoise
from progal.perception.gsm import GSMConfig

MAX_ENTITIES = 16


def build_training_arrays(
    demo_paths: list[str | Path],
    chunk: int = 8,
    max_entities: int = MAX_ENTITIES,
    config: GSMConfig | None = None,
    noise: DetectorNoise | None = None,
    with_images: bool = False,
) -> dict[str, torch.Tensor | list[str]]:
    """Training tensors for ProgalPolicy from demo shards or suite directories (module doc)."""
    from progal.models.modeling import template_tokens
    from progal.planning.planner import instruction_embedding

    if chunk < 1:
        raise ValueError(f"chunk={chunk!r}: at least 1")
    cols: dict[str, list] = {k: [] for k in ("entity_feats", "entity_mask", "q", "actions",
                                             "template_tokens", "instruction_emb", "positive",
                                             "episode", "step", "rgb",
                                             "instr_id")}  # fmt: skip
    instructions: list[str] = []
    for ep, (meta, traj) in enumerate(iter_demo_files(demo_paths)):
        states = track_demo(meta, traj, config, noise)
        pairs = {p.subgoal: p for p in alignment_pairs(meta, traj, states)}
        actions = np.asarray(traj["expert_actions"], np.float32)
        events = gripper_events(np.asarray(traj["actions"]))
        tcp = np.asarray(traj["obs"]["extra"]["tcp_pose"], np.float32)
        fingers = np.asarray(traj["obs"]["agent"]["qpos"], np.float32)[:, -2:]
        tokens = [template_tokens(parse_template(t)) for t in meta["templates"]]
        emb = torch.from_numpy(np.asarray(instruction_embedding(meta["instruction"]), np.float32))
        hold = np.zeros(7, np.float32)
        hold[6] = actions[-1, 6]
        padded = np.concatenate([actions, np.repeat(hold[None], chunk - 1, 0)])
        if with_images:
            if meta["instruction"] not in instructions:
                instructions.append(meta["instruction"])
            rgb = np.asarray(traj["obs"]["sensor_data"]["base_camera"]["rgb"], np.uint8)
            cols["rgb"].extend(rgb[: len(actions)])
            cols["instr_id"].extend([instructions.index(meta["instruction"])] * len(actions))
        for t in range(len(actions)):
            feats, mask = states[t].padded(max_entities)
            k = active_subgoal(t, events)
            pair = pairs.get(k) if k < len(events) else None
            pos = -1
            if pair is not None and pair.track in states[t].tracks:
                pos = states[t].tracks.index(pair.track)
            cols["entity_feats"].append(feats)
            cols["entity_mask"].append(mask)
            cols["q"].append(np.concatenate([tcp[t], fingers[t]]))
            cols["actions"].append(padded[t : t + chunk])
            cols["template_tokens"].append(tokens[min(k, len(tokens) - 1)])
            cols["instruction_emb"].append(emb)
            cols["positive"].append(pos)
            cols["episode"].append(ep)
            cols["step"].append(t)
    if not cols["q"]:
        raise ValueError(f"no demo episodes in {[str(p) for p in demo_paths]}")
    images: dict[str, torch.Tensor | list[str]] = {}
    if with_images:
        images = {"rgb": torch.from_numpy(np.stack(cols["rgb"])),
                  "instr_id": torch.tensor(cols["instr_id"], dtype=torch.long),
                  "instructions": instructions}  # fmt: skip
    return images | {
        "entity_feats": torch.from_numpy(np.stack(cols["entity_feats"])),
        "entity_mask": torch.from_numpy(np.stack(cols["entity_mask"])),
        "q": torch.from_numpy(np.stack(cols["q"]).astype(np.float32)),
        "actions": torch.from_numpy(np.stack(cols["actions"])),
        "template_tokens": torch.stack(cols["template_tokens"]),
        "instruction_emb": torch.stack(cols["instruction_emb"]),
        "positive": torch.tensor(cols["positive"], dtype=torch.long),
        "episode": torch.tensor(cols["episode"], dtype=torch.long),
        "step": torch.tensor(cols["step"], dtype=torch.long),
    }
