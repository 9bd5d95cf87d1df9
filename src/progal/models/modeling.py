"""SACA, pi_fast and the GAC loss around plain ``nn.Module``s (paper section 3, eq. 2-10).

- :class:`SymbolEmbedding` is Embed_sym(s_t): one learned table per template field (action,
  category, colour, size, relation, the reference's category/colour/size; index 0 = absent),
  summed and passed through an MLP. The ``no_slow`` variant replaces it with a projection of
  the raw instruction embedding, Embed_sym(L).
- :class:`GroundEmbedding` is Embed_gnd(E_t): an MLP on each entity node's features
  (:mod:`progal.perception.features`) giving keys K and values V.
- :class:`SACA`: g_t = softmax(Q K^T / sqrt(d)) V over the valid (masked) entities, and the
  attention entropy H_t = -sum_i a_i log a_i (0 <= H_t <= log n). The values are
  [Embed_gnd(e), category one-hot, centroid, extent]: the last three pass through verbatim so
  that g_t carries the attended entity's position and kind, which control needs (a departure in
  form only; it is still a convex combination of per-entity values).
- :class:`FastPolicy` is pi_fast(h(g_t), q_t [, obs features]) -> K future actions (7-D
  pd_ee_delta_pose). The paper gives three inputs: pi_fast(g_t, O_t, q_t) in section 3,
  Assumption 1 (a_t independent of L, O_t, M given g_t, q_t) and x_t = h(g_t) alone in the
  supplement ("Verified Goal Conditioning"). The default here is (h(g_t), q_t); O_t features
  are behind ``use_obs_features``. Its ``forward`` takes only those tensors, so it has no path
  to L or s_t (the verification bottleneck, supplement "Formal Specification"); tests check it.
  Whether it is in a grasp or a place sub-goal it reads from g_t (a plate's category one-hot)
  and q_t (the finger joints); the active sub-goal advances on gripper events (scheduler: TODO).
- :func:`gac_loss`: InfoNCE with cosine similarity and temperature tau (eq. gac-tight).

The policy (:class:`ProgalPolicy`) is lerobot-shaped: ``forward(batch) -> (loss, loss_dict)``
with L_total = L_action + lambda L_GAC, and ``select_action(obs) -> (K, 7)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from progal.envs.vocabulary import ACTIONS, COLOURS, RELATIONS, SIZES, SubGoal
from progal.models.configuration import ProgalConfig, VariantConfig
from progal.perception.features import (
    ENTITY_CATEGORIES,
    GEOMETRY_DIM,
    GEOMETRY_SLICES,
    SLICES,
)

TEMPLATE_FIELDS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("action", ACTIONS),
    ("category", ENTITY_CATEGORIES),
    ("colour", COLOURS),
    ("size", SIZES),
    ("relation", RELATIONS),
    ("ref_category", ENTITY_CATEGORIES),
    ("ref_colour", COLOURS),
    ("ref_size", SIZES),
)


def template_tokens(goal: SubGoal) -> torch.Tensor:
    """The template's field indices (0 = absent), shape (8,), long."""
    ref = goal.ref
    values = (
        goal.action,
        goal.category,
        goal.colour,
        goal.size,
        goal.relation,
        ref.category if ref else None,
        ref.colour if ref else None,
        ref.size if ref else None,
    )
    ids = [
        0 if v is None else vocab.index(v) + 1
        for v, (_, vocab) in zip(values, TEMPLATE_FIELDS, strict=True)
    ]
    return torch.tensor(ids, dtype=torch.long)


def mlp(i: int, h: int, o: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, h), nn.GELU(), nn.Linear(h, h), nn.GELU(), nn.Linear(h, o))


class SymbolEmbedding(nn.Module):
    """Embed_sym(s_t): (B, 8) field indices -> (B, d)."""

    def __init__(self, d: int, hidden: int) -> None:
        super().__init__()
        self.tables = nn.ModuleList(nn.Embedding(len(v) + 1, d) for _, v in TEMPLATE_FIELDS)
        self.out = mlp(d, hidden, d)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        return self.out(sum(t(tokens[:, i]) for i, t in enumerate(self.tables)))


class GroundEmbedding(nn.Module):
    """Embed_gnd(E_t): (B, N, F) entity features -> keys (B, N, d) and values (B, N, d + geo)."""

    def __init__(self, entity_dim: int, d: int, hidden: int) -> None:
        super().__init__()
        self.net = mlp(entity_dim, hidden, 2 * d)
        self.d = d

    def forward(self, feats: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        k, v = self.net(feats).split(self.d, dim=-1)
        geo = torch.cat([feats[..., SLICES[s]] for s in GEOMETRY_SLICES], dim=-1)
        return k, torch.cat([v, geo], dim=-1)


@dataclass
class SacaOutput:
    g: torch.Tensor  # (B, d + GEOMETRY_DIM) verified goal embedding g_t
    attention: torch.Tensor  # (B, N), zero on padding
    entropy: torch.Tensor  # (B,) H_t in nats
    keys: torch.Tensor  # (B, N, d)


def attention_entropy(a: torch.Tensor) -> torch.Tensor:
    """H = -sum a log a with 0 log 0 = 0, over the last axis."""
    return -(torch.where(a > 0, a * a.clamp_min(1e-30).log(), torch.zeros_like(a))).sum(-1)


class SACA(nn.Module):
    """State Alignment Cross Attention (paper eq. 5-6)."""

    def __init__(self, d: int) -> None:
        super().__init__()
        self.d = d

    def forward(
        self, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor
    ) -> SacaOutput:
        if not bool(mask.any(-1).all()):
            raise ValueError("SACA needs at least one valid entity per sample (mask all False)")
        logits = (k @ q.unsqueeze(-1)).squeeze(-1) / math.sqrt(self.d)
        a = logits.masked_fill(~mask, float("-inf")).softmax(-1)
        g = (a.unsqueeze(-1) * v).sum(1)
        return SacaOutput(g=g, attention=a, entropy=attention_entropy(a), keys=k)


class FastPolicy(nn.Module):
    """pi_fast: (g_t, q_t [, obs features] [, L embedding for lang_to_fast]) -> (B, K, 7).

    There is no argument for s_t; ``language`` exists only for the ``lang_to_fast`` ablation
    and is rejected when ``fast_gets_language`` is off. Besides h(g_t) and q_t it reads the
    attended geometry relative to the gripper, (centroid(g_t) - TCP) and the extent, in
    decimetres: a fixed function of (g_t, q_t), so the bottleneck is unchanged, that spares an
    MLP from learning a subtraction of two ~5 cm-scale inputs (BC converges much faster).
    """

    GEO_SCALE = 10.0

    def geometry(self, g: torch.Tensor, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(centroid(g) - TCP position, extent(g)) scaled to decimetres."""
        base = self.cfg.d
        offsets = {}
        for name in GEOMETRY_SLICES:
            width = SLICES[name].stop - SLICES[name].start
            offsets[name] = slice(base, base + width)
            base += width
        centroid, extent = g[:, offsets["centroid"]], g[:, offsets["extent"]]
        return (centroid - q[:, :3]) * self.GEO_SCALE, extent * self.GEO_SCALE

    def __init__(self, cfg: ProgalConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.h = nn.Sequential(nn.Linear(cfg.d + GEOMETRY_DIM, cfg.hidden), nn.GELU())
        extra = cfg.obs_dim + (cfg.instruction_dim if cfg.fast_gets_language else 0)
        self.head = mlp(cfg.hidden + cfg.q_dim + 6 + extra, cfg.hidden, cfg.chunk * cfg.action_dim)

    def forward(
        self,
        g: torch.Tensor,
        q: torch.Tensor,
        obs: torch.Tensor | None = None,
        language: torch.Tensor | None = None,
    ) -> torch.Tensor:
        parts = [self.h(g), q, *self.geometry(g, q)]
        if self.cfg.use_obs_features != (obs is not None):
            raise ValueError(f"use_obs_features={self.cfg.use_obs_features} but obs is {obs!r}")
        if self.cfg.fast_gets_language != (language is not None):
            raise ValueError(
                f"fast_gets_language={self.cfg.fast_gets_language} but language was "
                f"{'given' if language is not None else 'not given'}"
            )
        parts += [x for x in (obs, language) if x is not None]
        out = self.head(torch.cat(parts, dim=-1))
        return torch.tanh(out).view(-1, self.cfg.chunk, self.cfg.action_dim)


def gac_loss(
    q: torch.Tensor,
    keys: torch.Tensor,
    mask: torch.Tensor,
    positive: torch.Tensor,
    tau: float,
    marginal_negatives: bool,
) -> torch.Tensor:
    """L_GAC = -log exp(sim(q,k+)/tau) / sum_i exp(sim(q,k_i)/tau) (paper eq. gac-tight).

    ``q`` (B, d), ``keys`` (B, N, d), ``mask`` (B, N), ``positive`` (B,) the index of e+ among
    the sample's entities (-1: no pair, skipped). Negatives are the other valid entities in the
    scene and, with ``marginal_negatives``, every valid entity of the other scenes in the batch
    (draws from the marginal, which Thm. 1's bound log N - L <= I(S;E) needs; FACTS.md).
    """
    keep = positive >= 0
    if not bool(keep.any()):
        return q.new_zeros(())
    qn = F.normalize(q, dim=-1)
    kn = F.normalize(keys, dim=-1)
    b, n, _ = keys.shape
    if marginal_negatives:
        sims = qn @ kn.reshape(b * n, -1).T / tau  # (B, B*N)
        valid = mask.reshape(1, b * n).expand(b, -1)
        target = torch.arange(b, device=q.device) * n + positive.clamp_min(0)
    else:
        sims = (kn @ qn.unsqueeze(-1)).squeeze(-1) / tau  # (B, N)
        valid = mask
        target = positive.clamp_min(0)
    sims = sims.masked_fill(~valid, float("-inf"))
    return F.cross_entropy(sims[keep], target[keep])


class ProgalModel(nn.Module):
    """Embed_sym + Embed_gnd + SACA + pi_fast as one module (the variants switch inputs)."""

    def __init__(self, cfg: ProgalConfig) -> None:
        super().__init__()
        self.cfg = cfg
        if cfg.query_from == "template":
            self.embed_sym: nn.Module = SymbolEmbedding(cfg.d, cfg.hidden)
        else:
            self.embed_sym = mlp(cfg.instruction_dim, cfg.hidden, cfg.d)
        self.embed_gnd = GroundEmbedding(cfg.entity_dim, cfg.d, cfg.hidden)
        self.saca = SACA(cfg.d)
        self.pi_fast = FastPolicy(cfg)

    def query(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        key = "template_tokens" if self.cfg.query_from == "template" else "instruction_emb"
        return self.embed_sym(batch[key])

    def forward(
        self, batch: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, SacaOutput, torch.Tensor]:
        q = self.query(batch)
        k, v = self.embed_gnd(batch["entity_feats"])
        out = self.saca(q, k, v, batch["entity_mask"])
        actions = self.pi_fast(
            out.g,
            batch["q"],
            batch.get("obs_feats") if self.cfg.use_obs_features else None,
            batch["instruction_emb"] if self.cfg.fast_gets_language else None,
        )
        return actions, out, q


class ProgalPolicy(nn.Module):
    """The public policy: ``forward(batch) -> (loss, loss_dict)``, ``select_action(obs)``.

    Batch keys: ``template_tokens`` (B, 8) long or ``instruction_emb`` (B, 384) per variant,
    ``entity_feats`` (B, N, F), ``entity_mask`` (B, N) bool, ``q`` (B, q_dim),
    ``actions`` (B, K, 7) expert chunk, ``positive`` (B,) alignment-pair index (-1 = none),
    optionally ``obs_feats`` (B, obs_dim).
    """

    def __init__(self, cfg: ProgalConfig) -> None:
        super().__init__()
        self.config = cfg
        self.model = ProgalModel(cfg)

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        pred, out, q = self.model(batch)
        l_action = ((pred - batch["actions"]) ** 2).sum(-1).mean()
        l_gac = gac_loss(
            q,
            out.keys,
            batch["entity_mask"],
            batch["positive"],
            self.config.tau,
            self.config.marginal_negatives,
        )
        loss = l_action + self.config.gac_weight * l_gac
        return loss, {
            "loss": loss.item(),
            "l_action": l_action.item(),
            "l_gac": l_gac.item(),
            "entropy": out.entropy.mean().item(),
        }

    @torch.no_grad()
    def select_action(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One observation (no batch axis) -> ``action_chunk`` (K, 7), ``entropy``, ``attention``.

        The entropy is the ambiguity signal the clarify gate thresholds (the gate itself,
        calibrated on validation, is evaluation code).
        """
        batch = {k: v.unsqueeze(0) for k, v in obs.items()}
        pred, out, _ = self.model(batch)
        return {"action_chunk": pred[0], "entropy": out.entropy[0], "attention": out.attention[0]}


def _policies() -> dict[str, type[nn.Module]]:
    from progal.models.baselines import BaseOFT, BaseVLA

    return {"progal": ProgalPolicy, "base_vla": BaseVLA, "base_oft": BaseOFT}


POLICIES: dict[str, type[nn.Module]] = _policies()


def make_policy(cfg: VariantConfig) -> nn.Module:
    if cfg.policy not in POLICIES:
        from progal.config import ConfigError

        raise ConfigError(f"unknown policy {cfg.policy!r}: registered are {', '.join(POLICIES)}")
    return POLICIES[cfg.policy](cfg)
