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


def retrieval_rows(
    policy: Any, arrays: dict[str, torch.Tensor], frames: int = 1000, seed: int = 0
) -> list[dict]:
    """Recall@K per (negatives, N, K) over ``frames`` validation frames with a positive."""
    from progal.evaluation.metrics import recall_at_k
    from progal.training.data import policy_inputs

    data = policy_inputs(arrays, policy.config)
    keep = torch.nonzero(data["positive"] >= 0).squeeze(-1)
    if len(keep) < 2:
        raise ConfigError("fewer than 2 frames with an alignment pair: nothing to retrieve")
    rng = np.random.default_rng(seed)
    chosen = torch.from_numpy(np.sort(rng.choice(len(keep), min(frames, len(keep)), False)))
    rows_idx = keep[chosen]
    batch = {k: v[rows_idx] for k, v in data.items() if torch.is_tensor(v)}
    q, k, mask = frame_logits(policy, batch)
    d = q.shape[-1]
    pos = batch["positive"]
    ar = torch.arange(len(pos))
    pos_key = k[ar, pos]  # (B, d)
    episode = arrays["episode"][rows_idx].numpy()
    out = []
    # marginal pool: e+ keys of frames from other episodes, a fixed draw per query
    marginal = np.zeros((len(pos), POOL + 1))
    for i in range(len(pos)):
        others = np.flatnonzero(episode != episode[i])
        pool = rng.choice(others, min(POOL, len(others)), replace=False)
        logits = (pos_key[pool] @ q[i]) / d**0.5
        marginal[i, 0] = float(q[i] @ pos_key[i]) / d**0.5
        marginal[i, 1 : len(pool) + 1] = logits.numpy()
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
    scene = ((k @ q.unsqueeze(-1)).squeeze(-1) / d**0.5).masked_fill(~mask, float("-inf"))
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
