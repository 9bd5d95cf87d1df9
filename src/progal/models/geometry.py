"""Fixed functions shared by ProGAL's pi_fast and SACA and the monolithic baselines.

- :func:`relative_geometry`: an entity's geometry relative to the gripper, which pi_fast reads
  for the attended entity g_t (a fixed function of (g_t, q_t), so the bottleneck is unchanged)
  and the object-token baselines read for every entity;
- :func:`attention_entropy`: the entropy H_t of an attention distribution (paper eq. 6), of
  SACA's weights or of a baseline's action queries over the entity tokens.

torch only, no model: both :mod:`progal.models.modeling` and :mod:`progal.models.baselines`
import it.
"""

from __future__ import annotations

import torch

#: Metres to decimetres: relative positions and extents enter the networks at this scale.
GEO_SCALE = 10.0


def attention_entropy(a: torch.Tensor) -> torch.Tensor:
    """H = -sum a log a with 0 log 0 = 0, over the last axis."""
    return -(torch.where(a > 0, a * a.clamp_min(1e-30).log(), torch.zeros_like(a))).sum(-1)


def relative_geometry(
    centroid: torch.Tensor, extent: torch.Tensor, yaw: torch.Tensor, q: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """An entity's geometry relative to the gripper, a fixed function of (entity, q_t):
    (centroid - TCP position) and the extent in decimetres (:data:`GEO_SCALE`), and
    the yaw error between the entity's perceived grasp orientation and the fingers' closing
    direction, as (cos, sin) of k (phi - psi) for k = 4 (block faces) and k = 2 (mug axis).

    ``centroid``, ``extent`` (..., 3) and ``yaw`` (..., 4) for one entity per row (B, .) or for
    every entity of a set (B, N, .); ``q`` (B, q_dim) in the training layout (TCP position,
    quaternion wxyz, fingers). pi_fast reads it for the attended entity g_t; the object-token
    baselines (:mod:`progal.models.baselines`) for every entity."""
    w, x, y, z = q[:, 3], q[:, 4], q[:, 5], q[:, 6]  # TCP quaternion (wxyz)
    psi = torch.atan2(1 - 2 * (x * x + z * z), 2 * (x * y - w * z))  # closing direction
    tcp = q[:, :3]
    if centroid.dim() == 3:  # a set of entities: broadcast the gripper over them
        psi, tcp = psi[:, None], tcp[:, None]
    rel = []
    for i, k in ((0, 4), (2, 2)):
        c, s_ = yaw[..., i], yaw[..., i + 1]
        ck, sk = torch.cos(k * psi), torch.sin(k * psi)
        rel += [c * ck + s_ * sk, s_ * ck - c * sk]
    return (centroid - tcp) * GEO_SCALE, extent * GEO_SCALE, torch.stack(rel, dim=-1)
