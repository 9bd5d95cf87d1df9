"""Offline alignment pairs (paper section 3, "Offline Generation of Alignment Pairs").

As the paper makes them: each demonstration is segmented into sub-goals at gripper events
(the steps where the recorded gripper command flips between open and closed); the GSM tracks
entities over the demo's frames; for each sub-goal, e+ is the tracked entity nearest the
gripper (the TCP position, part of q_t) at the sub-goal's end, the frame of its gripper event.
No privileged label enters: frames, the nominal calibration, q_t and the actions only.

Two details the paper leaves open, and our choices:

- "Nearest" is measured in the horizontal plane (xy). At a grasp event the TCP is inside the
  object; at a release the object just placed is still between the fingers and the plate lies
  under it, so in 3-D the held object (or a neighbour beside the plate) can be nearer the TCP
  than the plate's centre, while in xy the plate's centre is within a centimetre or two.
- At a release (a ``place_on`` sub-goal), the entity paired with the preceding grasp is the
  one in the hand; it is excluded, so that e+ is the receptacle, as the template says. So is
  every track born after that grasp: carried quickly, the held object can outrun the memory's
  association radius and be re-detected as a new track (track ids grow in order of birth, and
  nothing else appears in a scene where only the hand moves things).

:func:`alignment_accuracy` compares e+ with the privileged truth stored in the demos (the
segmentation id of each sub-goal's target): a measurement that is reported and never used
in training.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from progal.envs.demos import iter_demo_files
from progal.perception.detector import DetectorNoise, Frame, labels_from_demo
from progal.perception.detector_factory import make_detector
from progal.perception.features import SLICES
from progal.perception.gsm import EntityState, GroundedStateModule, GSMConfig


@dataclass(frozen=True)
class AlignmentPair:
    """One sub-goal's pair: its template, end frame, e+'s track id and row in that frame."""

    subgoal: int
    template: str | None
    end_frame: int
    track: int | None
    row: int | None


def gripper_events(actions: np.ndarray) -> list[int]:
    """Steps t at which the gripper command flips (action t closes or opens, paper section 3)."""
    closed = np.asarray(actions)[:, 6] < 0
    flips = np.flatnonzero(np.diff(np.concatenate([[False], closed]).astype(int)))
    return [int(t) for t in flips]


def active_subgoal(t: int, events: list[int]) -> int:
    """Sub-goal index of step t: the number of events strictly before t (the event step itself
    belongs to the sub-goal it ends)."""
    return int(sum(e < t for e in events))


def track_demo(
    meta: dict[str, Any],
    traj: Any,
    config: GSMConfig | None = None,
    noise: DetectorNoise | None = None,
    detector: str = "oracle",
    backbone: str | Path | None = None,
    tokens_out: list | None = None,
) -> list[EntityState]:
    """E_t for every stored frame of a demo, with the nominal calibration of its json, through
    the ``detector`` of :func:`progal.perception.detector_factory.make_detector` (the oracle
    reads the demo's segmentation-id table; the learned one, the pixels through ``backbone``).
    With the learned detector and a ``tokens_out`` list, the frames' backbone tokens from the
    same forward pass are appended to it (the image policies' inputs, computed once)."""
    det = make_detector(
        detector,
        labels=labels_from_demo(meta),
        backbone=backbone,
        noise=noise,
        seed=int(meta["episode_seed"]),
    )
    cam = traj["obs"]["sensor_data"]["base_camera"]
    if detector == "learned":  # one batched backbone pass over the demo's frames
        from progal.perception.backbone import TOKEN_GRID
        from progal.perception.learned_detector import StoredFramesDetector

        grid = TOKEN_GRID if tokens_out is not None else None
        det = StoredFramesDetector(
            det, np.asarray(cam["rgb"]), np.asarray(cam["depth"])[..., 0], grid=grid
        )
        if tokens_out is not None:
            tokens_out.append(det.tokens)
    gsm = GroundedStateModule(det, config)
    gsm.reset(int(meta["episode_seed"]))
    calib = {k: np.asarray(v) for k, v in meta["nominal_camera"].items()}
    return [gsm.update(Frame.from_demo(traj, t), calib) for t in range(cam["rgb"].shape[0])]


def tcp_positions(traj: Any) -> np.ndarray:
    """(T+1, 3) TCP positions from q_t (``obs/extra/tcp_pose``)."""
    return np.asarray(traj["obs"]["extra"]["tcp_pose"][:, :3], np.float64)


def alignment_pairs(
    meta: dict[str, Any], traj: Any, states: list[EntityState]
) -> list[AlignmentPair]:
    """e+ for each sub-goal (module docstring); one pair per gripper event."""
    templates = list(meta.get("templates", []))
    tcp = tcp_positions(traj)
    pairs: list[AlignmentPair] = []
    held: int | None = None
    newest = -1  # the newest track id at the last grasp event
    for k, t in enumerate(gripper_events(np.asarray(traj["actions"]))):
        state = states[t]
        closing = bool(traj["actions"][t, 6] < 0)
        rows = [i for i, tr in enumerate(state.tracks) if closing or (tr != held and tr <= newest)]
        template = templates[k] if k < len(templates) else None
        if not rows:
            pairs.append(AlignmentPair(k, template, t, None, None))
            continue
        xy = state.feats[rows][:, SLICES["centroid"]][:, :2]
        row = rows[int(np.argmin(np.linalg.norm(xy - tcp[t, :2], axis=1)))]
        track = state.tracks[row]
        held = track if closing else None
        newest = max(state.tracks) if closing else newest
        pairs.append(AlignmentPair(k, template, t, track, row))
    return pairs


def track_segmentation_ids(traj: Any, states: list[EntityState]) -> dict[int, int]:
    """Evaluation only: each track's instance id (the majority id under its latest mask)."""
    seg = traj["obs"]["sensor_data"]["base_camera"]["segmentation"]
    out: dict[int, int] = {}
    for t, state in enumerate(states):
        if not any(state.visible):
            continue
        frame_seg = seg[t][..., 0]
        for track, mask in zip(state.tracks, state.masks, strict=True):
            if mask is not None:
                ids, counts = np.unique(frame_seg[mask], return_counts=True)
                out[track] = int(ids[np.argmax(counts)])
    return out


def pair_correct(
    meta: dict[str, Any], traj: Any, states: list[EntityState], pairs: list[AlignmentPair]
) -> list[bool]:
    """Per sub-goal of the demo: whether e+ is the true target (privileged, evaluation only).
    A sub-goal without a pair counts as wrong; extra gripper events are ignored."""
    truth = meta["target_segmentation_ids"]
    ids = track_segmentation_ids(traj, states)
    by_k = {p.subgoal: p for p in pairs}
    return [
        k in by_k and by_k[k].track is not None and ids.get(by_k[k].track) == truth[k]
        for k in range(len(truth))
    ]


def alignment_accuracy(
    paths: list[str | Path],
    config: GSMConfig | None = None,
    noise: DetectorNoise | None = None,
) -> dict[str, Any]:
    """Accuracy of e+ against the stored targets over demo files; per suite and overall."""
    per: dict[str, list[bool]] = {}
    events_match = 0
    episodes = 0
    for meta, traj in iter_demo_files(paths):
        states = track_demo(meta, traj, config, noise)
        pairs = alignment_pairs(meta, traj, states)
        suite = meta["reset_kwargs"]["options"]["episode"]["suite"]
        per.setdefault(suite, []).extend(pair_correct(meta, traj, states, pairs))
        events_match += len(pairs) == len(meta["target_segmentation_ids"])
        episodes += 1
    everything = [c for cs in per.values() for c in cs]
    return {
        "episodes": episodes,
        "episodes_with_one_event_per_subgoal": events_match,
        "per_suite": {s: {"pairs": len(c), "accuracy": float(np.mean(c))} for s, c in per.items()},
        "pairs": len(everything),
        "accuracy": float(np.mean(everything)) if everything else float("nan"),
    }
