"""Entity retrieval from SACA's logits (the paper's tab:core, Recall@K with N candidates).

A query is one validation frame with an alignment pair: the sub-goal's query
Q = Embed_sym(s_t) (or the variant's own query) and the keys K_i = Embed_gnd(e_i) of the GSM
entities, SACA's logits q.K_i / sqrt(d) (paper eq. 5). The true candidate is e+, the pair's
entity.

- ``marginal`` negatives (the protocol of Thm. 1, and the main rows): the e+ keys of
  :data:`POOL` frames of *other* episodes, drawn once with a fixed seed, so negatives come from
  the marginal of test entities; a candidate set of N is e+ and N - 1 of them
  (:func:`progal.evaluation.metrics.recall_at_k` averages the draw exactly).
- ``hard`` negatives, reported apart: the other entities of the same frame (the scene's
  distractors, the set the GAC loss contrasts in training); N is what the scene holds.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from progal.config import ConfigError

CELLS: tuple[tuple[int, int], ...] = ((1, 8), (5, 8), (1, 16), (1, 32))
POOL = 64


@torch.no_grad()
def frame_logits(policy: Any, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, ...]:
    """(queries (B, d), keys (B, N, d), mask (B, N)) of SACA for a batch of frames."""
    model = policy.model
    if not model.cfg.has_saca or model.cfg.key_source != "entities":
        raise ConfigError(f"{model.cfg.name} has no SACA over GSM entities: no entity logits")
    q = model.query(batch)
    k, _, mask = model.ground(batch)
    return q, k, mask


def scorer_of(policy: Any) -> str:
    """The policy's entity scorer (:meth:`progal.models.policy.Policy.entity_scorer`), or an
    error for a policy with none (Base OFT, the ProGAL variants without SACA over entities)."""
    scorer = policy.entity_scorer()
    if scorer in ("SACA logits", "attention mass", "entity attention"):
        return scorer
    raise ConfigError(
        f"{policy.config.name} has no SACA over GSM entities and no instruction-to-patch "
        "attention: nothing scores entities for retrieval (progal variants lists the variants)"
    )


def query_frames(arrays: dict[str, Any], frames: int, rng: np.random.Generator) -> torch.Tensor:
    """Indices into ``arrays`` of ``frames`` validation frames with an alignment pair, drawn once
    with ``rng`` (sorted): the same frames for every scorer of the same arrays and seed."""
    keep = torch.nonzero(arrays["positive"] >= 0).squeeze(-1)
    if len(keep) < 2:
        raise ConfigError("fewer than 2 frames with an alignment pair: nothing to retrieve")
    chosen = torch.from_numpy(np.sort(rng.choice(len(keep), min(frames, len(keep)), False)))
    return keep[chosen]


def frame_inputs(policy: Any, arrays: dict[str, Any], rows: torch.Tensor) -> dict[str, Any]:
    """The network inputs of ``rows`` of ``arrays`` (:func:`progal.training.data.policy_inputs`
    on those rows only: a frame with a pair always has an entity, so none is dropped and the
    batch stays aligned with ``rows``), plus their ``positive`` index."""
    from progal.training.data import policy_inputs

    picked = {k: v[rows] if torch.is_tensor(v) else v for k, v in arrays.items()}
    data = policy_inputs(picked, policy.config)
    batch = {k: v for k, v in data.items() if torch.is_tensor(v)}
    return {**batch, "positive": picked["positive"]}


def box_cover(feats: np.ndarray, calib: dict, width: int, height: int, grid: int) -> np.ndarray:
    """(..., grid * grid): the share of each image patch (row-major, as
    ``adaptive_avg_pool2d(masks, grid).flatten()``) that an entity's footprint covers.

    The footprint is the image bounding box of the entity node's world-frame box (its GSM
    centroid and extent, :data:`progal.perception.features.SLICES`) projected with the camera
    ``calib`` (OpenCV ``intrinsic_cv``, world-to-camera ``extrinsic_cv``), clipped to the image;
    an entity with a corner behind the camera covers nothing. A box, not the entity's mask:
    the arrays keep E_t, not the frames' segmentation (departure, stated with the results)."""
    from progal.perception.features import SLICES

    feats = np.asarray(feats, np.float64)
    k = np.asarray(calib["intrinsic_cv"], np.float64)
    ext = np.asarray(calib["extrinsic_cv"], np.float64)[:3, :4]
    centre, half = feats[..., SLICES["centroid"]], feats[..., SLICES["extent"]] / 2
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, 8).T
    corners = centre[..., None, :] + signs * half[..., None, :]  # (..., 8, 3)
    cam = corners @ ext[:, :3].T + ext[:, 3]
    z = cam[..., 2]
    front = (z > 0).all(-1)
    z = np.where(z > 0, z, 1.0)
    u = (k[0, 0] * cam[..., 0] / z + k[0, 2]) / width
    v = (k[1, 1] * cam[..., 1] / z + k[1, 2]) / height
    edges = np.arange(grid + 1) / grid

    def overlap(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:  # (..., grid) share per cell
        lo, hi = np.clip(lo, 0, 1)[..., None], np.clip(hi, 0, 1)[..., None]
        return np.clip(np.minimum(hi, edges[1:]) - np.maximum(lo, edges[:-1]), 0, None) * grid

    cols, rows = overlap(u.min(-1), u.max(-1)), overlap(v.min(-1), v.max(-1))
    cover = rows[..., :, None] * cols[..., None, :]  # (..., grid rows (v), grid cols (u))
    return np.where(front[..., None], cover.reshape(*cover.shape[:-2], grid * grid), 0.0)


def saca_scores(policy: Any, batch: dict[str, torch.Tensor]) -> tuple:
    """SACA's logits q.K_i / sqrt(d) (paper eq. 5) as the three parts of :func:`_rows`: the true
    candidate's score per query, the scores of query ``i`` against the true candidates of
    frames ``js``, and the in-scene scores (B, N) with -inf on padding."""
    q, k, mask = frame_logits(policy, batch)
    d = q.shape[-1]
    pos_key = k[torch.arange(len(q)), batch["positive"]]  # (B, d)
    own = np.array([float(q[i] @ pos_key[i]) / d**0.5 for i in range(len(q))])
    scene = ((k @ q.unsqueeze(-1)).squeeze(-1) / d**0.5).masked_fill(~mask, float("-inf"))
    return own, lambda i, js: ((pos_key[js] @ q[i]) / d**0.5).numpy(), scene


@torch.no_grad()
def attention_scores(
    policy: Any, batch: dict[str, torch.Tensor], cover: torch.Tensor, chunk: int = 256
) -> tuple:
    """Base VLA's retrieval score, the parts of :func:`saca_scores`: the attention mass of its
    instruction tokens on each candidate's patches (:meth:`BaseVLA.patch_attention`, weighted
    by :func:`box_cover`). A candidate from another frame is its footprint there, laid on the
    query frame's attention: where that scene's target was. ``cover`` (B, N, P) holds the
    frames' own entities (zero on padding)."""
    att = torch.cat(
        [
            policy.patch_attention({k: v[i : i + chunk] for k, v in batch.items()}).double()
            for i in range(0, len(cover), chunk)
        ]
    )
    pos_cover = cover[torch.arange(len(cover)), batch["positive"]]  # (B, P)
    own = (pos_cover * att).sum(-1).numpy()
    scene = (cover @ att.unsqueeze(-1)).squeeze(-1)
    scene = scene.masked_fill(~batch["entity_mask"], float("-inf"))
    return own, lambda i, js: (pos_cover[js] @ att[i]).numpy(), scene


@torch.no_grad()
def entity_token_scores(policy: Any, batch: dict[str, torch.Tensor], chunk: int = 256) -> tuple:
    """The object-token baselines' retrieval score, the parts of :func:`saca_scores`: the
    attention mass of the instruction tokens on an entity token (last layer,
    :meth:`progal.models.baselines._Monolithic.text_entity_attention`). A candidate from
    another frame is scored in the query frame's scene in e+'s place (its features swapped into
    e+'s slot, the other entities as they are), so every candidate of a query, e+ included, is
    scored in the same context."""
    pos = batch["positive"]
    rows = torch.arange(len(pos))
    inputs = {k: v for k, v in batch.items() if k != "positive"}

    def mass(b: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.cat(
            [
                policy.text_entity_attention({k: v[i : i + chunk] for k, v in b.items()}).double()
                for i in range(0, len(b["entity_mask"]), chunk)
            ]
        )

    scene = mass(inputs).masked_fill(~inputs["entity_mask"], float("-inf"))
    own = scene[rows, pos].numpy()
    pos_feats = inputs["entity_feats"][rows, pos]  # (B, F): each frame's e+

    def against(i: int, js: np.ndarray) -> np.ndarray:
        js_t = torch.as_tensor(js, dtype=torch.long)
        b = {k: v[i : i + 1].expand(len(js_t), *v.shape[1:]).clone() for k, v in inputs.items()}
        b["entity_feats"][:, int(pos[i])] = pos_feats[js_t]
        return mass(b)[:, int(pos[i])].numpy()

    return own, against, scene


def retrieval_rows(
    policy: Any,
    arrays: dict[str, Any],
    frames: int = 1000,
    seed: int = 0,
    camera: dict | None = None,
) -> list[dict]:
    """Recall@K per (negatives, N, K) over ``frames`` validation frames with a positive: from
    SACA's logits for a policy with SACA over GSM entities, from the instruction tokens'
    attention on each entity token for the object-token baselines, from the attention mass on
    each entity's footprint for the pixel stand-ins (``camera``: the frames' nominal
    calibration). All read the same frames, candidates and marginal draws for the same arrays
    and seed."""
    scorer = scorer_of(policy)
    rng = np.random.default_rng(seed)
    rows_idx = query_frames(arrays, frames, rng)
    if scorer in ("attention mass", "entity attention"):
        policy.eval()
        policy.prepare(arrays, fit_stats=False)  # the validation instruction table
    if scorer == "attention mass" and camera is None:
        raise ConfigError("attention-mass retrieval needs the frames' nominal camera")
    batch = frame_inputs(policy, arrays, rows_idx)
    pos = batch["positive"]
    if scorer == "attention mass":
        height, width = arrays["rgb"].shape[1:3]
        feats = arrays["entity_feats"][rows_idx].numpy()
        grid = policy.backbone.patches.grid
        cover = torch.from_numpy(box_cover(feats, camera, width, height, grid))
        cover = cover * arrays["entity_mask"][rows_idx][..., None]
        batch["entity_mask"] = arrays["entity_mask"][rows_idx]
        parts = attention_scores(policy, batch, cover)
    elif scorer == "entity attention":
        parts = entity_token_scores(policy, batch)
    else:
        parts = saca_scores(policy, batch)
    return _rows(*parts, pos, arrays["episode"][rows_idx].numpy(), rng)


def _rows(own, against, scene: torch.Tensor, pos: torch.Tensor, episode, rng) -> list[dict]:
    """Recall@K rows from a scorer's parts (:func:`saca_scores`)."""
    from progal.evaluation.metrics import recall_at_k

    out = []
    # marginal pool: e+ of frames from other episodes, a fixed draw per query
    marginal = np.zeros((len(pos), POOL + 1))
    for i in range(len(pos)):
        others = np.flatnonzero(episode != episode[i])
        pool = rng.choice(others, min(POOL, len(others)), replace=False)
        marginal[i, 0] = own[i]
        marginal[i, 1 : len(pool) + 1] = against(i, pool)
    for kk, n in CELLS:
        out.append(
            {
                "negatives": "marginal",
                "n": n,
                "k": kk,
                "queries": len(pos),
                "recall": recall_at_k(marginal, np.zeros(len(pos), int), kk, n),
            }
        )
    # hard: the same frame's other entities
    mask = torch.isfinite(scene)
    valid = mask.sum(-1).numpy()
    for n in sorted({int(v) for v in valid if v >= 2}):
        sel = np.flatnonzero(valid == n)
        s = scene[sel].numpy()[:, :n] if bool(mask[sel][:, :n].all()) else None
        if s is None:
            continue
        out.append(
            {
                "negatives": f"hard (in-scene, N={n})",
                "n": n,
                "k": 1,
                "queries": len(sel),
                "recall": recall_at_k(s, pos[sel].numpy(), 1, n),
            }
        )
    return out
