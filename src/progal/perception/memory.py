"""The GSM's entity memory M_t (supplement, "Entity Memory Update Mechanism in GSM").

Nodes are entity feature vectors (:mod:`progal.perception.features`) with a track id and the
step they were last seen. ``update`` follows the supplement: append while |M| < N_max; when
full, drop the oldest entries (FIFO) and insert the new ones. We add what the main text asks
of the GSM ("short-term temporal consistency"): a detection associated with a remembered node
(same category, centroid within ``assoc_radius``) updates that node in place, its geometry
smoothed by an EMA (colour probabilities, mean RGB, centroid and extent), instead of adding
a duplicate. ``retrieve`` returns the remembered nodes
not detected now (occluded ones), so E_t = Concat(G_t, Retrieve(M_{t-1}, O_t)) (eq. 4).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from progal.config import ConfigError
from progal.perception.features import SLICES

SMOOTHED = ("colour", "rgb", "centroid", "extent", "yaw")


@dataclass
class Node:
    track: int
    feats: np.ndarray
    last_seen: int
    born: int


@dataclass
class EntityMemory:
    n_max: int = 16
    assoc_radius: float = 0.04
    ema: float = 0.5  # weight of the new observation in the geometry EMA
    nodes: list[Node] = field(default_factory=list)
    _next_track: int = 0

    def __post_init__(self) -> None:
        if self.n_max < 1:
            raise ConfigError(f"EntityMemory.n_max={self.n_max!r} must be >= 1")
        if not 0.0 < self.ema <= 1.0:
            raise ConfigError(f"EntityMemory.ema={self.ema!r} must be in (0, 1]")

    def _match(self, feats: np.ndarray, taken: set[int]) -> Node | None:
        cat = int(np.argmax(feats[SLICES["category"]]))
        best, best_d = None, self.assoc_radius
        for node in self.nodes:
            if node.track in taken or int(np.argmax(node.feats[SLICES["category"]])) != cat:
                continue
            d = float(np.linalg.norm(node.feats[SLICES["centroid"]] - feats[SLICES["centroid"]]))
            if d <= best_d:
                best, best_d = node, d
        return best

    def update(self, detections: list[np.ndarray], step: int) -> list[Node]:
        """Insert this frame's entities G_t; return the nodes they became (tracked ids)."""
        current, taken = [], set()
        for feats in detections:
            node = self._match(feats, taken)
            if node is None:
                node = Node(self._next_track, feats.copy(), step, step)
                self._next_track += 1
                if len(self.nodes) >= self.n_max:
                    self.nodes.pop(0)  # FIFO: the oldest entry leaves
                self.nodes.append(node)
            else:
                new = feats.copy()
                for key in SMOOTHED:
                    s = SLICES[key]
                    new[s] = self.ema * feats[s] + (1 - self.ema) * node.feats[s]
                node.feats, node.last_seen = new, step
            taken.add(node.track)
            current.append(node)
        return current

    def retrieve(self, current: list[Node]) -> list[Node]:
        """Remembered nodes not detected in the current frame (occluded or missed)."""
        seen = {n.track for n in current}
        return [n for n in self.nodes if n.track not in seen]

    def forget(self, tracks: set[int]) -> None:
        """Drop the nodes with these track ids (entities seen to have left their place)."""
        self.nodes = [n for n in self.nodes if n.track not in tracks]

    def transform_centroids(self, old_extrinsic: np.ndarray, new_extrinsic: np.ndarray) -> None:
        """Move every node's centroid from the world of one camera calibration to another's
        (the self-calibration refined its estimate: the same camera-frame point, re-lifted)."""
        old, new = np.eye(4), np.eye(4)
        old[:3, :4] = np.asarray(old_extrinsic, np.float64)[:3, :4]
        new[:3, :4] = np.asarray(new_extrinsic, np.float64)[:3, :4]
        move = np.linalg.inv(new) @ old
        for n in self.nodes:
            c = n.feats[SLICES["centroid"]]
            n.feats[SLICES["centroid"]] = move[:3, :3] @ c + move[:3, 3]
