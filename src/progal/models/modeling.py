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

Ablations (``ProgalConfig`` switches; the defaults are the full model):

- ``no_gsm`` (``key_source="patches"``, :class:`PatchGround`): the paper removes "GSM Graph and
  GSM Memory and feed[s] SACA with keys and values derived from generic visual features (for
  example patch tokens)". Keys and values are linear maps of :class:`PatchEncoder` tokens of the
  current RGB frame; the query is still Embed_sym(s_t). There is no entity geometry: the values
  carry no passthrough and pi_fast gets no relative-geometry features (``N_GEOMETRY`` = 0); any
  position it needs must be learned from the patch features (with their positional embedding).
  The GAC positive is the patch that contains the projection of e+'s GSM centroid with the
  demos' nominal camera (dataset key ``positive_uv``).
- ``cond_L`` / ``cond_s`` / ``cond_g`` (fig:success_LI): pi_fast gets O_t
  (:class:`EntitySetEncoder`, a DeepSets encoding of the GSM entity set), q_t and one
  conditioning vector: the instruction embedding L, Embed_sym(s_t), or g_t. ``cond_L`` and
  ``cond_s`` have no SACA (``ProgalConfig.has_saca``), hence no g_t, H_t or L_GAC; their
  conditioning vector takes g_t's argument slot in :meth:`FastPolicy.forward`, without the
  geometry features, which are functions of g_t.

The policy (:class:`ProgalPolicy`) is lerobot-shaped: ``forward(batch) -> (loss, loss_dict)``
with L_total = L_action + lambda L_GAC, and ``select_action(obs) -> (K, 7)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from progal.envs.vocabulary import ACTIONS, COLOURS, RELATIONS, SIZES, SubGoal
from progal.models.configuration import PHASES, ProgalConfig, VariantConfig
from progal.models.geometry import GEO_SCALE, attention_entropy, relative_geometry
from progal.models.policy import Policy
from progal.models.vision import PatchEncoder, TokenProjector, image_input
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
    """Embed_gnd(E_t): (B, N, F) entity features -> keys (B, N, d) and values (B, N, d + geo).

    The GSM's entity *graph* (paper eq. 2: G_t; section 3, "constructs a 3D entity-centric
    graph"): before the keys are made, every node receives one round of messages from the other
    valid nodes, m_ij = MLP([descriptors_j, (centroid_j - centroid_i) in dm]), max-pooled over j.
    Without the edges a key describes one entity alone, and a spatial template
    (``grasp_block_left_of_green_mug``) cannot tell two identical blocks apart.

    Opt-in (``ProgalConfig.relational_keys``, off by default): it lowered the training losses
    (L_GAC most) but did not raise closed-loop success in our default-profile comparison, so
    the default stays the per-entity keys the paper's equations describe.
    """

    RELATION_DIM = 32
    RELATION_HIDDEN = 64  # the (B, N, N, .) message tensor dominates the cost: keep it small

    def __init__(self, entity_dim: int, d: int, hidden: int, relational: bool = True) -> None:
        super().__init__()
        desc = sum(SLICES[s].stop - SLICES[s].start for s in ("category", "colour", "extent"))
        self.relational = relational
        if relational:
            self.message = mlp(desc + 3, self.RELATION_HIDDEN, self.RELATION_DIM)
        self.net = mlp(entity_dim + (self.RELATION_DIM if relational else 0), hidden, 2 * d)
        self.d = d

    def relations(self, feats: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        """(B, N, RELATION_DIM): max over the other valid entities j of the message m_ij.

        Only the first ``n`` slots (up to the last valid entity in the batch) take part: the
        GSM pads at the end, so the padding beyond them is skipped (most scenes hold 5-9
        entities of the 16 slots, and the pair tensor is quadratic)."""
        b, full = feats.shape[:2]
        valid = mask if mask is not None else torch.ones(b, full, dtype=torch.bool)
        used = torch.nonzero(valid.any(0))
        n = int(used.max()) + 1 if len(used) else 1
        f, valid = feats[:, :n], valid[:, :n]
        desc = torch.cat([f[..., SLICES[s]] for s in ("category", "colour", "extent")], -1)
        c = f[..., SLICES["centroid"]]
        offset = (c[:, None, :, :] - c[:, :, None, :]) * 10.0  # [b, i, j] = c_j - c_i
        msg = self.message(torch.cat([desc[:, None].expand(-1, n, -1, -1), offset], -1))
        pair = valid[:, None, :] & ~torch.eye(n, dtype=torch.bool, device=feats.device)
        msg = msg.masked_fill(~pair[..., None], float("-inf")).amax(2)
        msg = torch.where(torch.isfinite(msg), msg, torch.zeros_like(msg))
        return F.pad(msg, (0, 0, 0, full - n))

    def forward(
        self, feats: torch.Tensor, mask: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.cat([feats, self.relations(feats, mask)], -1) if self.relational else feats
        k, v = self.net(x).split(self.d, dim=-1)
        geo = torch.cat([feats[..., SLICES[s]] for s in GEOMETRY_SLICES], dim=-1)
        return k, torch.cat([v, geo], dim=-1)


class ReferenceHop(nn.Module):
    """Bind the template's reference entity, then add each entity's relation to it to its key.

    A spatial template (``grasp_block_behind_fruit``) names its target by a relation to a
    reference entity. The paper's GSM is "a 3D entity-centric graph" and the supplement's
    template resolution Gamma(s_t) filters candidates by the relation to the reference; a key
    Embed_gnd(e_i) of one node alone cannot express that, and a single-hop SACA then learns the
    training layouts instead of the relation (we measured it: 98.5% attention accuracy on the
    training frames, 6/10 on held-out Spatial scenes, with the wrong block grasped).

    This module is a first attention hop over the same entities: the query is an embedding of
    the template's reference fields (``ref_category``, ``ref_colour``, ``ref_size``; for
    ``no_slow`` a projection of L), the keys an MLP of each node's semantic descriptors
    (category, colour, extent); c_ref = sum_i a_ref,i c_i. The target hop's keys become
    K_i = Embed_gnd(e_i)_K + has_ref * R((c_i - c_ref) in dm), R an MLP; the values and the
    attention are SACA's (eq. 5-6) unchanged, so g_t, H_t and L_GAC are the paper's, and a
    template without a reference (``has_ref`` = 0: every non-spatial one) gets exactly the
    single-hop keys. What departs is that K depends on s_t through c_ref (paper/departures.md).
    An earlier form that appended the offsets to Embed_gnd's input left the place sub-goals'
    attention diffuse (mean H_t 0.66 nats on Object place frames against 0.01 single-hop).
    """

    REF_FIELDS = (5, 6, 7)  # ref_category, ref_colour, ref_size in TEMPLATE_FIELDS
    HIDDEN = 64  # both MLPs run on every entity of the batch: keep them narrow (CPU cost)

    def __init__(
        self, d: int, hidden: int, query_from: str, instruction_dim: int, norm: bool = False
    ) -> None:
        super().__init__()
        # query_norm: the reference query LayerNormed as SACA's (ProgalModel.query)
        self.norm = nn.LayerNorm(d) if norm else None
        if query_from == "template":
            self.tables = nn.ModuleList(
                nn.Embedding(len(TEMPLATE_FIELDS[i][1]) + 1, d) for i in self.REF_FIELDS
            )
        else:
            width = language_query_dim(query_from, instruction_dim)
            self.from_language = mlp(width, hidden, d)
            # Without pi_slow nothing says whether s_t has a reference: a gate predicted from
            # the same input stands in for has_ref (trained on the demos' sub-goals,
            # ProgalPolicy.forward), so the hop acts where the full model's would.
            self.gate = mlp(width, self.HIDDEN, 1)
        self.query_from = query_from
        desc = sum(SLICES[s].stop - SLICES[s].start for s in ("category", "colour", "extent"))
        self.keys = mlp(desc, self.HIDDEN, d)
        self.relation = mlp(3, self.HIDDEN, d)
        self.d = d

    def forward(
        self, batch: dict[str, torch.Tensor], feats: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Return the relational key term (B, N, d) and the reference attention (B, N)."""
        if self.query_from == "template":
            tokens = batch["template_tokens"]
            q = sum(t(tokens[:, i]) for t, i in zip(self.tables, self.REF_FIELDS, strict=True))
            has_ref = (tokens[:, self.REF_FIELDS[0]] > 0).float()
        else:  # no_slow / no_slow_phase: no template; the gate predicts has_ref
            x = language_query_input(batch, self.query_from)
            q = self.from_language(x)
            has_ref = torch.sigmoid(self.gate(x)).squeeze(-1)
        if self.norm is not None:
            q = self.norm(q)
        desc = torch.cat([feats[..., SLICES[s]] for s in ("category", "colour", "extent")], -1)
        logits = (self.keys(desc) @ q.unsqueeze(-1)).squeeze(-1) / math.sqrt(self.d)
        a = logits.masked_fill(~mask, float("-inf")).softmax(-1)
        centroid = feats[..., SLICES["centroid"]]
        c_ref = (a.unsqueeze(-1) * centroid).sum(1, keepdim=True)
        offset = (centroid - c_ref) * FastPolicy.GEO_SCALE
        return self.relation(offset) * has_ref[:, None, None], a


def language_query_dim(query_from: str, instruction_dim: int) -> int:
    """The width of the query input of the planner-free variants: L, or L and the phase."""
    return instruction_dim + (PHASES if query_from == "instruction_phase" else 0)


def language_query_input(batch: dict[str, torch.Tensor], query_from: str) -> torch.Tensor:
    """L (``no_slow``), or L with the one-hot phase index (``no_slow_phase``; clipped to
    ``PHASES - 1``): what Embed_sym reads in place of s_t."""
    emb = batch["instruction_emb"]
    if query_from != "instruction_phase":
        return emb
    phase = batch["phase"].long().clamp(0, PHASES - 1)
    return torch.cat([emb, F.one_hot(phase, PHASES).to(emb.dtype)], -1)


def has_reference(template_tokens: torch.Tensor) -> torch.Tensor:
    """1.0 where the sub-goal's template names a reference entity (a spatial grasp)."""
    return (template_tokens[:, ReferenceHop.REF_FIELDS[0]] > 0).float()


@dataclass
class SacaOutput:
    g: torch.Tensor  # (B, d + GEOMETRY_DIM) verified goal embedding g_t
    attention: torch.Tensor  # (B, N), zero on padding
    entropy: torch.Tensor  # (B,) H_t in nats
    keys: torch.Tensor  # (B, N, d)


class PatchGround(nn.Module):
    """Embed_gnd for ``no_gsm``: patch keys and values (B, P, d) and an all-valid mask on a
    row-major grid, from the frozen backbone's tokens (``encoder="backbone"``, 8 x 8) or from
    RGB (B, H, W, 3) uint8 through a conv stem trained from scratch (``"scratch"``,
    (image_size / 16)^2 patches of the area-resized frame)."""

    def __init__(self, cfg: ProgalConfig) -> None:
        super().__init__()
        from progal.perception.backbone import TOKEN_GRID

        d = cfg.d
        if cfg.encoder == "backbone":
            self.encoder = TokenProjector(cfg.token_dim, d, TOKEN_GRID)
            self.key = "tokens"
        else:
            self.encoder = PatchEncoder(d, cfg.image_size)
            self.key = "rgb"
        self.net = nn.Linear(d, 2 * d)
        self.image_size, self.d = cfg.image_size, d

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, ...]:
        x = batch[self.key]
        tokens = self.encoder(image_input(x, self.image_size) if self.key == "rgb" else x)
        k, v = self.net(tokens).split(self.d, dim=-1)
        return k, v, torch.ones(k.shape[:2], dtype=torch.bool, device=k.device)

    def positive_patch(self, uv: torch.Tensor) -> torch.Tensor:
        """(B, 2) normalised image coordinates of e+ (u right, v down, in [0, 1); negative =
        no pair) -> the index of the patch that contains it, -1 where there is none."""
        grid = self.encoder.grid
        cell = (uv.clamp(0, 1 - 1e-6) * grid).long()
        idx = cell[:, 1] * grid + cell[:, 0]
        return torch.where((uv >= 0).all(-1), idx, torch.full_like(idx, -1))


class EntitySetEncoder(nn.Module):
    """O_t for the fig:success_LI variants: DeepSets over E_t, permutation invariant.

    phi (an MLP) on each valid entity's features plus its centroid relative to the TCP (dm),
    masked mean and max pooling, then rho -> (B, out_dim).
    """

    def __init__(self, entity_dim: int, hidden: int, out_dim: int) -> None:
        super().__init__()
        self.phi = mlp(entity_dim + 3, hidden, hidden)
        self.rho = nn.Sequential(
            nn.Linear(2 * hidden, hidden), nn.GELU(), nn.Linear(hidden, out_dim)
        )

    def forward(self, feats: torch.Tensor, mask: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        rel = (feats[..., SLICES["centroid"]] - q[:, None, :3]) * FastPolicy.GEO_SCALE
        h = self.phi(torch.cat([feats, rel], dim=-1))
        m = mask.unsqueeze(-1)
        mean = (h * m).sum(1) / m.sum(1).clamp_min(1)
        peak = h.masked_fill(~m, float("-inf")).amax(1)
        peak = torch.where(mask.any(-1, keepdim=True), peak, torch.zeros_like(peak))
        return self.rho(torch.cat([mean, peak], dim=-1))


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
    """pi_fast: (g_t, q_t [, O_t features] [, L embedding for lang_to_fast]) -> (B, K, 7).

    ``g`` is the conditioning vector: g_t (width d + GEOMETRY_DIM; d for ``no_gsm``), or for
    ``cond_L`` / ``cond_s`` the instruction embedding / Embed_sym(s_t) (module docstring).

    There is no argument for s_t; ``language`` exists only for the ``lang_to_fast`` ablation
    and is rejected when ``fast_gets_language`` is off. Besides h(g_t) and q_t it reads the
    attended geometry relative to the gripper, (centroid(g_t) - TCP) and the extent, in
    decimetres: a fixed function of (g_t, q_t), so the bottleneck is unchanged, that spares an
    MLP from learning a subtraction of two ~5 cm-scale inputs (BC converges much faster).
    """

    GEO_SCALE = GEO_SCALE
    N_GEOMETRY = 10  # 3 relative position + 3 extent + 4 relative yaw

    def geometry(self, g: torch.Tensor, q: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Features of the attended entity relative to the gripper, all functions of (g_t, q_t)
        (:func:`relative_geometry` of g_t's passthrough slices)."""
        if not self.uses_geometry:
            return ()
        base = self.cfg.d
        offsets = {}
        for name in GEOMETRY_SLICES:
            width = SLICES[name].stop - SLICES[name].start
            offsets[name] = slice(base, base + width)
            base += width
        return relative_geometry(
            g[:, offsets["centroid"]], g[:, offsets["extent"]], g[:, offsets["yaw"]], q
        )

    def __init__(self, cfg: ProgalConfig) -> None:
        super().__init__()
        self.cfg = cfg
        # g_t carries the attended entity's geometry (SACA's value passthrough) where SACA reads
        # GSM entities; the relative-geometry features, functions of (g_t, q_t), are read
        # only there and only with ``fast_geometry`` (off for the fig:success_LI variants, so
        # that cond_L / cond_s / cond_g differ in the conditioning vector alone)
        carries = cfg.has_saca and cfg.key_source == "entities"
        self.uses_geometry = carries and cfg.fast_geometry
        cond = {
            "g": cfg.d + (GEOMETRY_DIM if carries else 0),
            "instruction": cfg.instruction_dim,
            "template": cfg.d,
        }[cfg.fast_condition]
        self.h = nn.Sequential(nn.Linear(cond, cfg.hidden), nn.GELU())
        extra = cfg.obs_dim + (cfg.instruction_dim if cfg.fast_gets_language else 0)
        n_geometry = self.N_GEOMETRY if self.uses_geometry else 0
        width = cfg.hidden + cfg.q_dim + n_geometry + extra
        self.head = mlp(width, cfg.hidden, cfg.chunk * cfg.action_dim)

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

    ``q`` (B, d), ``keys`` (B, N, d), ``mask`` (B, N), ``positive`` (B,) the index of e+ among the
    sample's entities (-1: no pair, skipped). Negatives are the other valid entities in the scene
    and, with ``marginal_negatives``, every valid entity of the other scenes in the batch (draws
    from the marginal, which Thm. 1's bound log N - L <= I(S;E) needs; hard negatives can break it).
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
    """Embed_sym + Embed_gnd + SACA + pi_fast as one module (the variants switch inputs).

    Only the modules a variant uses exist, so the full model's parameters are unchanged by
    the ablation switches: ``embed_sym`` (not for ``cond_L``), ``embed_gnd`` (GSM entities) or
    ``embed_patches`` (``no_gsm``), ``obs_encoder`` (with ``use_obs_features``).
    """

    def __init__(self, cfg: ProgalConfig) -> None:
        super().__init__()
        self.cfg = cfg
        if cfg.has_saca and cfg.query_from != "template":
            width = language_query_dim(cfg.query_from, cfg.instruction_dim)
            self.embed_sym: nn.Module = mlp(width, cfg.hidden, cfg.d)
        elif cfg.has_saca or cfg.fast_condition == "template":
            self.embed_sym = SymbolEmbedding(cfg.d, cfg.hidden)
        if cfg.has_saca and cfg.key_source == "entities":
            self.embed_gnd = GroundEmbedding(
                cfg.entity_dim, cfg.d, cfg.hidden, relational=cfg.relational_keys
            )
            if cfg.uses_reference_hop:
                self.reference = ReferenceHop(
                    cfg.d, cfg.hidden, cfg.query_from, cfg.instruction_dim, cfg.query_norm
                )
        elif cfg.has_saca:
            self.embed_patches = PatchGround(cfg)
        if cfg.use_obs_features:
            self.obs_encoder = EntitySetEncoder(cfg.entity_dim, cfg.hidden, cfg.obs_dim)
        if cfg.query_norm and cfg.has_saca:
            # The template query's norm grows to ~150 in training, an MLP of L's stays at 1-3
            # (logit spread 41 against 0.2-1.7): LayerNorm fixes both at sqrt(d) times a
            # learned gain, so only the direction differs between the query sources.
            self.query_norm = nn.LayerNorm(cfg.d)
        self.saca = SACA(cfg.d)
        self.pi_fast = FastPolicy(cfg)
        # The training rows' statistics of L (the sentence embedding), saved with the weights;
        # the identity until set_input_stats is called (module docstring of set_input_stats).
        self.register_buffer("lang_mean", torch.zeros(cfg.instruction_dim))
        self.register_buffer("lang_std", torch.ones(cfg.instruction_dim))

    def set_input_stats(self, instruction_emb: torch.Tensor) -> None:
        """Standardise L per dimension by the training rows' mean and std, for every variant
        that reads L (no_slow, no_slow_phase, lang_to_fast, cond_L; the others never do).

        The unit-norm MiniLM embeddings of our instructions differ little (per-dimension std
        0.029 on the validation instructions, pairwise cosine 0.66 on average): fed raw, the
        first no_slow and no_slow_phase runs kept SACA's first-frame attention uniform
        (median H_t 1.79 nats = log 6) through 6000 steps, 0/40 validation success.
        """
        x = instruction_emb.double()
        self.lang_mean.copy_(x.mean(0).float())
        self.lang_std.copy_(x.std(0).clamp(min=1e-4).float())

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # checkpoints written before the statistics existed read raw L: the identity
        for name, fill in (("lang_mean", 0.0), ("lang_std", 1.0)):
            if prefix + name not in state_dict:
                state_dict[prefix + name] = torch.full_like(getattr(self, name), fill)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def standardised(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The batch with L standardised (once: a batch already standardised is returned)."""
        if "instruction_emb" not in batch or "_l_standardised" in batch:
            return batch
        emb = (batch["instruction_emb"] - self.lang_mean) / self.lang_std
        return {**batch, "instruction_emb": emb, "_l_standardised": torch.ones(())}

    def query(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        if self.cfg.query_from == "template":
            q = self.embed_sym(batch["template_tokens"])
        else:
            batch = self.standardised(batch)
            q = self.embed_sym(language_query_input(batch, self.cfg.query_from))
        return self.query_norm(q) if self.cfg.query_norm else q

    def ground(
        self, batch: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """SACA's keys, values and valid mask: from E_t, or from patch tokens (``no_gsm``)."""
        if self.cfg.key_source == "patches":
            return self.embed_patches(batch)
        batch = self.standardised(batch)
        feats, mask = batch["entity_feats"], batch["entity_mask"]
        k, v = self.embed_gnd(feats, mask)
        if self.cfg.uses_reference_hop:
            k = k + self.reference(batch, feats, mask)[0]
        return k, v, mask

    def fast_inputs(
        self, batch: dict[str, torch.Tensor]
    ) -> tuple[dict[str, torch.Tensor | None], SacaOutput | None, torch.Tensor | None]:
        """Exactly what pi_fast receives (``FastPolicy.forward``'s keyword arguments), with the
        SACA output and the query (None for the variants without SACA)."""
        cfg = self.cfg
        batch = self.standardised(batch)
        out = q = None
        if cfg.has_saca:
            q = self.query(batch)
            out = self.saca(q, *self.ground(batch))
            cond = out.g
        elif cfg.fast_condition == "template":
            cond = self.embed_sym(batch["template_tokens"])
        else:
            cond = batch["instruction_emb"]
        obs = None
        if cfg.use_obs_features:
            obs = self.obs_encoder(batch["entity_feats"], batch["entity_mask"], batch["q"])
        language = batch["instruction_emb"] if cfg.fast_gets_language else None
        return {"g": cond, "q": batch["q"], "obs": obs, "language": language}, out, q

    def forward(
        self, batch: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, SacaOutput | None, torch.Tensor | None]:
        inputs, out, q = self.fast_inputs(batch)
        return self.pi_fast(**inputs), out, q


class ProgalPolicy(Policy):
    """The public policy: ``forward(batch) -> (loss, loss_dict)``, ``select_action(obs)``.

    Batch keys (``ProgalConfig.input_keys``): ``template_tokens`` (B, 8) long,
    ``instruction_emb`` (B, 384), ``q`` (B, q_dim), ``actions`` (B, K, 7) expert chunk,
    ``positive`` (B,) alignment-pair index (-1 = none), and either ``entity_feats`` (B, N, F)
    with ``entity_mask`` (B, N) bool, or for ``no_gsm`` ``rgb`` (B, H, W, 3) uint8 with
    ``positive_uv`` (B, 2) (e+'s projected centroid, :meth:`PatchGround.positive_patch`).
    Without SACA (``cond_L``, ``cond_s``) L_GAC is 0 and there is no entropy.
    """

    def __init__(self, cfg: ProgalConfig) -> None:
        super().__init__()
        self.config = cfg
        self.model = ProgalModel(cfg)

    def entity_scorer(self) -> str | None:
        """SACA's logits q.K_i / sqrt(d) (eq. 5) when SACA attends over GSM entities."""
        cfg = self.model.cfg
        return "SACA logits" if cfg.has_saca and cfg.key_source == "entities" else None

    def prepare(self, arrays: Mapping[str, Any], *, fit_stats: bool) -> None:
        """The statistics of L (``fit_stats``, :meth:`ProgalModel.set_input_stats`) from every
        row of ``arrays``, before the rows without a perceived entity are dropped; no
        instruction table (each row carries its own L)."""
        if fit_stats:
            self.model.set_input_stats(arrays["instruction_emb"])

    def predict_chunk(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """pi_fast's chunk (B, K, 7) of each row."""
        return self.model(batch)[0]

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        pred, out, q = self.model(batch)
        l_action = ((pred - batch["actions"]) ** 2).sum(-1).mean()
        if out is None:
            loss = l_action
            return loss, {"loss": loss.item(), "l_action": l_action.item(), "l_gac": 0.0}
        if self.config.key_source == "patches":
            positive = self.model.embed_patches.positive_patch(batch["positive_uv"])
            mask = torch.ones(out.keys.shape[:2], dtype=torch.bool, device=out.keys.device)
        else:
            positive, mask = batch["positive"], batch["entity_mask"]
        l_gac = gac_loss(
            q, out.keys, mask, positive, self.config.tau, self.config.marginal_negatives
        )
        loss = l_action + self.config.gac_weight * l_gac
        extra = {}
        if self.config.query_from != "template" and self.config.uses_reference_hop:
            # the planner-free variants learn where s_t would have had a reference
            x = language_query_input(self.model.standardised(batch), self.config.query_from)
            logit = self.model.reference.gate(x).squeeze(-1)
            l_ref = F.binary_cross_entropy_with_logits(
                logit, has_reference(batch["template_tokens"])
            )
            loss = loss + l_ref
            extra["l_ref_gate"] = l_ref.item()
        return loss, {
            "loss": loss.item(),
            "l_action": l_action.item(),
            "l_gac": l_gac.item(),
            "entropy": out.entropy.mean().item(),
            **extra,
        }

    @torch.no_grad()
    def select_action(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One observation (no batch axis) -> ``action_chunk`` (K, 7), ``entropy``, ``attention``.

        The entropy is the ambiguity signal the clarify gate thresholds (the gate itself,
        calibrated on validation, is :mod:`progal.evaluation.clarify`); variants without SACA
        return the action chunk only.
        """
        import time

        batch = {k: v.unsqueeze(0) for k, v in obs.items()}
        t0 = time.perf_counter()
        inputs, out, _ = self.model.fast_inputs(batch)  # Embed_sym, Embed_gnd, SACA
        t1 = time.perf_counter()
        pred = self.model.pi_fast(**inputs)
        timing = {"saca_ms": 1e3 * (t1 - t0), "pi_fast_ms": 1e3 * (time.perf_counter() - t1)}
        if out is None:
            return {"action_chunk": pred[0], "timing": timing}
        return {
            "action_chunk": pred[0],
            "entropy": out.entropy[0],
            "attention": out.attention[0],
            "timing": timing,
        }


def _policies() -> dict[str, type[Policy]]:
    from progal.models.baselines import BaseOFT, BaseVLA

    return {"progal": ProgalPolicy, "base_vla": BaseVLA, "base_oft": BaseOFT}


POLICIES: dict[str, type[Policy]] = _policies()


def make_policy(cfg: VariantConfig) -> Policy:
    if cfg.policy not in POLICIES:
        from progal.config import ConfigError

        raise ConfigError(f"unknown policy {cfg.policy!r}: registered are {', '.join(POLICIES)}")
    return POLICIES[cfg.policy](cfg)
