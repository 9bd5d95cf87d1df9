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
