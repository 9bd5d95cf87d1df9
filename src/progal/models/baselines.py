"""The monolithic baselines: Base VLA (OpenVLA-style head) and Base OFT (OFT-style head).

Both are one network with no grounding step: no planner, no template, no verification, no
scheduler, no phase, and no label of which entity is the target. One transformer fuses, token
to token, the scene tokens, the instruction's MiniLM token embeddings, a proprio token and
learned action queries (VIMA's and VIOLA's design: object-proposal tokens and instruction
tokens through one transformer).

Scene tokens (``MonolithicConfig.scene``):

- ``entities`` (the registered ``base_vla``, ``base_oft``): one token per entity of the GSM's
  set E_t, the same perception ProGAL's SACA reads (learned detector, lifting, memory), each
  with, for every entity, the relative features ProGAL's pi_fast reads for its attended one
  (:func:`progal.models.geometry.relative_geometry`). No positional embedding: the entity
  order carries nothing, and training shuffles it. Where ProGAL is handed the verified goal's
  geometry, these must find the named entity themselves, by attention.
- ``patches`` (the ``*_pixels`` stand-ins): the frozen pretrained backbone's 8 x 8 patch tokens
  (or a conv stem from scratch, older checkpoints), which left both heads at 0/120 nominal:
  they must learn from about 800 demos which object is named and where it is to about 1 cm.

Heads:

- :class:`BaseVLA` follows OpenVLA's action discretisation: each of the 7 action dimensions
  is a 256-way classification over uniform bins on [-1, 1] (zero exactly representable),
  trained with cross-entropy. Departure: the ``7 * chunk`` action tokens are predicted in
  parallel, the 7 token distributions of each action read off one learned query (the pixel
  stand-ins: one query per token), instead of autoregressively by a language model, and bins are
  uniform on the controller's range instead of OpenVLA's 1st-99th percentile bins. ``chunk``
  (1 is OpenVLA's own) is a sweep axis. Its token-entropy score is the entropy of the first
  action's 7 token distributions.
- :class:`BaseOFT` takes OFT's changes (Kim et al. 2025): a continuous head that regresses a
  chunk of ``chunk`` future actions in parallel with an L1 loss, FiLM language conditioning
  of the scene tokens, and proprio input.

Ambiguity and retrieval (entity scenes): the action queries' head-averaged last-layer
attention over the entity tokens, renormalised over the entities, has an entropy at the
first step: the analogue of SACA's H_t (:meth:`_Monolithic.query_entity_entropy`), which the
CAB gate thresholds; the instruction tokens' attention mass on each entity token is its entity
retrieval score (:meth:`_Monolithic.entity_attention`).

Loss masking (``mask_padding``): a chunk's steps past the end of its sub-goal are padding in the
arrays (:func:`progal.perception.dataset.subgoal_chunk`), whose motion is never executed (a
chunk stops at its first gripper event); the loss skips their motion, so the heads are not
taught to hover there, and keeps their gripper command (:meth:`_Monolithic.masked_mean`).

``proprio`` is standardised inside the network by the training rows' per-dimension mean and
std (:meth:`_Backbone.set_input_stats`, called by the trainer; buffers saved in the checkpoint,
so a rollout's raw q_t is scaled as in training).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from progal.models.configuration import MonolithicConfig
from progal.models.geometry import attention_entropy, relative_geometry
from progal.models.policy import Policy
from progal.models.vision import (
    AttnBlock,
    FiLM,
    PatchEncoder,
    TokenProjector,
    image_input,
    instruction_tokens,
)
from progal.perception.backbone import ORACLE_DIM, TOKEN_GRID
from progal.perception.features import SLICES
from progal.planning.encoder import EMBED_DIM

ACTION_DIM = 7
N_BINS = 256


#: Bin k decodes to (k - ZERO_BIN) / ZERO_BIN: a step of 1/128, zero exactly representable.
ZERO_BIN = N_BINS // 2
#: The smallest std a proprio dimension is divided by (a constant dimension stays near 0).
PROPRIO_STD_FLOOR = 1e-3


def to_bins(actions: torch.Tensor) -> torch.Tensor:
    """Continuous actions in [-1, 1] -> bin indices 0..255 (uniform bins, 1/128 apart).

    Bin 128 is exactly 0: 256 centres spaced evenly from -1 to +1 inclusive would put 0
    between two bins (the nearest decodes to +0.0039, a constant roll/pitch drift of several
    degrees over an episode), so the centres are (k - 128) / 128, from -1 to 127/128;
    +1 (the gripper's open command) decodes to 127/128, which the rollout binarises."""
    return (actions.clamp(-1, 1) * ZERO_BIN).round().long().add(ZERO_BIN).clamp(0, N_BINS - 1)


def from_bins(bins: torch.Tensor) -> torch.Tensor:
    return (bins.float() - ZERO_BIN) / ZERO_BIN


#: Width of an entity token's input: its features plus the relative geometry (3 + 3 + 4).
N_RELATIVE = 10


class EntityTokens(nn.Module):
    """E_t (B, N, F) + q_t -> one token per entity (B, N, d): the entity's features and its
    geometry relative to the gripper (:func:`progal.models.geometry.relative_geometry`),
    LayerNorm, a two-layer MLP, and FiLM by a conditioning vector when ``film_dim`` is set (OFT's
    language conditioning reaching the scene features). No positional embedding: a set."""

    def __init__(self, entity_dim: int, dim: int, film_dim: int | None = None) -> None:
        super().__init__()
        width = entity_dim + N_RELATIVE
        self.norm = nn.LayerNorm(width)
        self.mlp = nn.Sequential(nn.Linear(width, dim), nn.GELU(), nn.Linear(dim, dim))
        self.film = FiLM(film_dim, dim) if film_dim is not None else None
        self.films = self.film  # the attribute the trunk tests for FiLM, as on the patch encoders

    def forward(
        self, feats: torch.Tensor, q: torch.Tensor, cond: torch.Tensor | None = None
    ) -> torch.Tensor:
        rel = relative_geometry(
            feats[..., SLICES["centroid"]],
            feats[..., SLICES["extent"]],
            feats[..., SLICES["yaw"]],
            q,
        )
        x = self.mlp(self.norm(torch.cat([feats.float(), *rel], -1)))
        if self.film is not None:
            if cond is None:
                raise ValueError("these entity tokens are FiLM-conditioned: pass cond")
            x = self.film(x, cond)
        return x


def compact_entities(
    batch: dict[str, torch.Tensor], generator: torch.Generator | None = None, shuffle: bool = False
) -> dict[str, torch.Tensor]:
    """The batch with each row's valid entities first and the slots cut to the batch's
    largest set (a padded slot gets no attention, so dropping slots that are padding in every
    row changes no output and shortens the sequence: 16 slots, typically 3-7 entities).

    ``shuffle`` (training): the valid entities in a random order. The trunk has no positional
    embedding on entities, so the order changes no output; the shuffle keeps any positional
    leak from teaching the slot order of the GSM's memory."""
    feats, mask = batch["entity_feats"], batch["entity_mask"]
    if shuffle:
        noise = torch.rand(mask.shape, generator=generator)
        rank = torch.where(mask, noise, noise + 2.0)  # valid (in [0, 1)) before padding
    else:
        rank = (~mask).float() + torch.linspace(0, 0.5, mask.shape[1])  # stable
    order = rank.argsort(-1)
    width = max(1, int(mask.sum(-1).max()))
    order = order[:, :width]
    return {
        **batch,
        "entity_feats": feats.gather(1, order[..., None].expand(-1, -1, feats.shape[-1])),
        "entity_mask": mask.gather(1, order),
    }


class _Backbone(nn.Module):
    """Scene tokens (entities or patches) + instruction tokens + a proprio token + readout
    queries -> transformer."""

    def __init__(self, cfg: MonolithicConfig, n_queries: int, film: bool) -> None:
        super().__init__()
        self.cfg = cfg
        film_dim = EMBED_DIM if film else None
        if cfg.scene == "entities":
            self.patches = EntityTokens(cfg.entity_dim, cfg.dim, film_dim)
        elif cfg.encoder == "backbone":
            extra = ORACLE_DIM if cfg.oracle_maps else 0
            self.patches = TokenProjector(cfg.token_dim + extra, cfg.dim, TOKEN_GRID, film_dim)
        else:
            self.patches = PatchEncoder(cfg.dim, cfg.image_size, film_dim, cfg.keypoints)
        self.text = nn.Linear(EMBED_DIM, cfg.dim)
        self.proprio = nn.Sequential(
            nn.Linear(cfg.proprio_dim, cfg.dim), nn.GELU(), nn.Linear(cfg.dim, cfg.dim)
        )
        self.queries = nn.Parameter(torch.randn(1, n_queries, cfg.dim) * 0.02)
        self.type_emb = nn.Parameter(torch.zeros(4, cfg.dim))
        self.blocks = nn.ModuleList(
            AttnBlock(cfg.dim, cfg.heads, cfg.mlp_ratio, cfg.dropout) for _ in range(cfg.layers)
        )
        self.norm = nn.LayerNorm(cfg.dim)
        self.register_buffer("instr_tok", torch.zeros(0, 1, EMBED_DIM), persistent=False)
        self.register_buffer("instr_mask", torch.zeros(0, 1, dtype=torch.bool), persistent=False)
        # training-set statistics of the inputs (saved with the weights, so that a rollout
        # normalises exactly as training did); the identity until set_input_stats is called
        self.register_buffer("proprio_mean", torch.zeros(cfg.proprio_dim))
        self.register_buffer("proprio_std", torch.ones(cfg.proprio_dim))

    def set_instructions(self, texts: list[str]) -> None:
        tok, mask = instruction_tokens(texts)
        self.instr_tok, self.instr_mask = tok, mask

    def set_input_stats(self, proprio: torch.Tensor) -> None:
        """Standardise q_t by the training rows' per-dimension mean and std (OFT normalises
        its proprio input): raw q_t mixes TCP positions that vary by a few cm with a unit
        quaternion, and a position enters the actions at 10 units per metre (``POS_SCALE``);
        unscaled, AdamW needs thousands of steps to grow the weights that read it."""
        q = proprio.double()
        self.proprio_mean.copy_(q.mean(0).float())
        self.proprio_std.copy_(q.std(0).clamp(min=PROPRIO_STD_FLOOR).float())

    def instruction(self, instr_id: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The rows' instruction tokens (B, T, 384) and valid mask (B, T), T the batch's
        longest instruction: the table pads every one to ``MAX_TOKENS``, and keys that are
        padding in every row are masked anyway, so dropping them changes no output and
        shortens the sequence (about 105 -> 85 tokens, a fifth of each training step)."""
        tok, tmask = self.instr_tok[instr_id], self.instr_mask[instr_id]
        width = max(1, int(tmask.sum(1).max()))
        return tok[:, :width], tmask[:, :width]

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # checkpoints written before the statistics existed trained on raw q_t: the identity
        for name, fill in (("proprio_mean", 0.0), ("proprio_std", 1.0)):
            if prefix + name not in state_dict:
                state_dict[prefix + name] = torch.full_like(getattr(self, name), fill)
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def forward(
        self, batch: dict[str, torch.Tensor], weights: bool = False
    ) -> tuple[torch.Tensor, list[torch.Tensor | None], int]:
        """Return (query outputs (B, Q, d), attention maps per layer (None unless
        ``weights``), number of scene tokens: the entity slots, or the patches and any
        keypoint token)."""
        proprio, instr_id = batch["proprio"], batch["instr_id"]
        tok, tmask = self.instruction(instr_id)
        pooled = (tok * tmask[..., None]).sum(1) / tmask.sum(1, keepdim=True).clamp(min=1)
        cond = pooled if self.patches.films is not None else None
        scene_pad = None
        if self.cfg.scene == "entities":
            patches = self.patches(batch["entity_feats"], proprio, cond)
            scene_pad = ~batch["entity_mask"]
        elif self.cfg.encoder == "backbone":
            visual = batch["tokens"].float()
            if self.cfg.oracle_maps:
                visual = torch.cat([visual, batch["oracle_maps"].float()], -1)
            patches = self.patches(visual, cond)
        else:
            patches = self.patches(image_input(batch["rgb"], self.cfg.image_size), cond)
        b, p = patches.shape[:2]
        parts = [
            patches + self.type_emb[0],
            self.text(tok) + self.type_emb[1],
            self.proprio((proprio - self.proprio_mean) / self.proprio_std)[:, None]
            + self.type_emb[2],
            self.queries.expand(b, -1, -1) + self.type_emb[3],
        ]
        x = torch.cat(parts, 1)
        free = torch.zeros(b, 1, dtype=torch.bool, device=x.device)
        scene_pad = free.expand(b, p) if scene_pad is None else scene_pad
        pad = torch.cat([scene_pad, ~tmask, free, free.expand(b, self.queries.shape[1])], 1)
        maps, nq = [], self.queries.shape[1]
        for i, blk in enumerate(self.blocks):
            # the last block updates the queries only when no maps are asked for: the other
            # tokens' outputs are never read (AttnBlock ``keep``)
            last = i == len(self.blocks) - 1 and not weights
            x, w = blk(x, pad, weights, keep=nq if last else None)
            maps.append(w)
        return self.norm(x[:, -nq:]), maps, p


class _Monolithic(Policy):
    """What the two baselines share around :class:`_Backbone`: its instruction table and
    proprio statistics, set from the training arrays, the masked chunk loss, and the
    attention read-outs (ambiguity, retrieval)."""

    backbone: _Backbone
    cfg: MonolithicConfig

    def set_instructions(self, texts: list[str]) -> None:
        self.backbone.set_instructions(texts)

    def set_input_stats(self, proprio: torch.Tensor) -> None:
        self.backbone.set_input_stats(proprio)

    def prepare(self, arrays: Mapping[str, Any], *, fit_stats: bool) -> None:
        """The arrays' instruction table, and (``fit_stats``) the statistics of their q_t."""
        self.set_instructions(arrays["instructions"])
        if fit_stats:
            self.set_input_stats(arrays["q"])

    def batch_lengths(self, data: Mapping[str, torch.Tensor]) -> list[int] | None:
        """With ``group_by_length``: each row's entity count, then its instruction's token
        count, as one sortable int (entities first: a batch then shares its entity count and
        spans few instruction lengths; :func:`compact_entities` and
        :meth:`_Backbone.instruction` cut the padding that every row of a batch shares). The
        instruction table must be set (:meth:`prepare`)."""
        if not self.cfg.group_by_length:
            return None
        words = self.backbone.instr_mask.sum(1)
        if len(words) == 0:
            raise ValueError(f"{self.cfg.name}: prepare() the instruction table before batching")
        key = data["entity_mask"].sum(1) * (self.backbone.instr_mask.shape[1] + 1)
        return (key + words[data["instr_id"]]).tolist()

    def training_batch(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The batch a training step sees: entity slots compacted, their order shuffled
        (:func:`compact_entities`)."""
        if self.training and self.cfg.scene == "entities":
            return compact_entities(batch, shuffle=True)
        return batch

    def masked_mean(self, err: torch.Tensor, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Mean of a per-element loss ``err`` (B, chunk, 7): with ``mask_padding``, a chunk step
        past the end of the active sub-goal (``action_valid``) enters with its gripper command
        only, not its motion. The padding is a hold (zero motion, the gripper as the sub-goal
        left it): its motion is never executed (a chunk stops at its first gripper event), but
        its gripper command is what the expert does next (stay closed once it closed), and
        masking it too left the close command on one chunk step a grasp: the first sweep point
        of Base OFT so trained never closed the gripper (``results/default/sweep/history/``)."""
        if not self.cfg.mask_padding:
            return err.mean()
        steps = torch.arange(err.shape[1], device=err.device)
        inside = (steps[None] < batch["action_valid"][:, None]).to(err.dtype)  # (B, chunk)
        keep = inside[..., None].expand(-1, -1, err.shape[-1]).clone()
        keep[..., -1] = 1.0  # the gripper command of every step
        return (err * keep).sum() / keep.sum().clamp(min=1)

    def _last_attention(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, int, int]:
        """(last layer's head-averaged attention (B, T, T), scene tokens p, text tokens t)."""
        _, maps, p = self.backbone(batch, weights=True)
        _, tmask = self.backbone.instruction(batch["instr_id"])
        return maps[-1], p, tmask.shape[1]

    @torch.no_grad()
    def query_entity_attention(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, N): the action queries' last-layer attention over the entity tokens, averaged
        over the queries and renormalised over the valid entities: where the policy looks
        among E_t for the action it emits (the analogue of SACA's weights a_t, eq. 5)."""
        if self.cfg.scene != "entities":
            raise ValueError(f"{self.cfg.name} reads patches: no attention over entities")
        att, p, _ = self._last_attention(batch)
        nq = self.backbone.queries.shape[1]
        mass = att[:, -nq:, :p].mean(1) * batch["entity_mask"]
        return mass / mass.sum(-1, keepdim=True).clamp(min=1e-12)

    @torch.no_grad()
    def query_entity_entropy(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B,): the entropy (nats) of :meth:`query_entity_attention`, the baselines' analogue
        of SACA's H_t, thresholded by their CAB gate at the first step."""
        return attention_entropy(self.query_entity_attention(batch))

    def entity_scorer(self) -> str | None:
        """``entity attention`` (entity scenes: the instruction tokens' attention mass on each
        entity token), ``attention mass`` on each entity's patches (the pixel Base VLA), or
        None (the pixel Base OFT, whose retrieval the tables never asked for)."""
        if self.cfg.scene == "entities":
            return "entity attention"
        return "attention mass" if self.cfg.policy == "base_vla" else None

    @torch.no_grad()
    def text_entity_attention(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, N): the last layer's head-averaged attention of the instruction tokens on each
        entity token, averaged over the valid tokens (zero on padded slots)."""
        att, p, t = self._last_attention(batch)
        _, tmask = self.backbone.instruction(batch["instr_id"])
        att = att[:, p : p + t, :p]
        mass = (att * tmask[..., None]).sum(1) / tmask.sum(1, keepdim=True).clamp(min=1)
        return mass * batch["entity_mask"]

    @torch.no_grad()
    def patch_attention(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, grid * grid): the last layer's head-averaged attention of the instruction tokens
        on each image patch (row-major over the patch grid), averaged over the valid tokens.
        Its sum over the patches is at most 1 (the rest goes to text, proprio and queries)."""
        att, p, t = self._last_attention(batch)
        _, tmask = self.backbone.instruction(batch["instr_id"])
        grid = self.backbone.patches.grid
        att = att[:, p : p + t, : grid * grid]  # text queries -> patch keys
        return (att * tmask[..., None]).sum(1) / tmask.sum(1, keepdim=True).clamp(min=1)

    @torch.no_grad()
    def entity_attention(self, batch: dict[str, torch.Tensor], masks: torch.Tensor) -> torch.Tensor:
        """Attention mass of the instruction tokens on each entity's patches, (B, n_entities).

        ``masks``: (B, n, H, W) boolean entity masks at image resolution; a patch belongs to an
        entity in proportion to the fraction of its pixels the mask covers.
        """
        att = self.patch_attention(batch)
        cover = F.adaptive_avg_pool2d(masks.float(), self.backbone.patches.grid).flatten(2)
        return (cover * att[:, None]).sum(-1)

    def scores(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The first row's ambiguity read-outs besides the action (entity scenes: ``entropy``,
        the query attention's entropy over E_t, and ``attention`` over E_t)."""
        if self.cfg.scene != "entities":
            return {}
        att = self.query_entity_attention(batch)
        return {"entropy": attention_entropy(att)[0], "attention": att[0]}


def first_action_entropy(logits: torch.Tensor) -> torch.Tensor:
    """(B,): the mean entropy (nats) of the first action's 7 token distributions of Base VLA's
    ``(B, chunk, 7, 256)`` logits (its token-entropy score)."""
    logp = logits[:, 0].log_softmax(-1)
    return -(logp.exp() * logp).sum(-1).mean(-1)


class BaseVLA(_Monolithic):
    """OpenVLA-style head: 7 action dimensions x 256 bins, cross-entropy, for each of the
    ``chunk`` actions it predicts at once (1: OpenVLA's one step per call)."""

    def __init__(self, cfg: MonolithicConfig) -> None:
        super().__init__()
        self.config = self.cfg = cfg
        pixels = cfg.scene == "patches"  # the stand-ins: one query per action token
        self.backbone = _Backbone(cfg, cfg.chunk * (ACTION_DIM if pixels else 1), film=False)
        self.head = nn.Linear(cfg.dim, N_BINS * (1 if pixels else ACTION_DIM))

    def logits(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, chunk, 7, 256): one bin distribution per action dimension and chunk step (the
        object-token model reads an action's 7 token distributions off one query per action;
        the pixel stand-ins off one query per token)."""
        out, _, _ = self.backbone(batch)
        return self.head(out).reshape(len(out), self.cfg.chunk, ACTION_DIM, N_BINS)

    def predict_chunk(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """The greedy action tokens of each row, decoded: a (B, chunk, 7) chunk."""
        return from_bins(self.logits(batch).argmax(-1))

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        batch = self.training_batch(batch)
        logits = self.logits(batch)
        target = to_bins(batch["actions"][:, : self.cfg.chunk])
        ce = F.cross_entropy(logits.flatten(0, 2), target.flatten(), reduction="none")
        loss = self.masked_mean(ce.view(target.shape), batch)
        return loss, {"action_ce": loss.detach()}

    @torch.no_grad()
    def select_action(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One observation (no batch axis) -> greedy action tokens as a (chunk, 7) chunk, the
        first action's token entropy, and for entity scenes the query attention's entropy
        over E_t (``entropy``, the CAB gate's signal; ``token_entropy`` beside it)."""
        batch = {k: v.unsqueeze(0) for k, v in obs.items()}
        logits = self.logits(batch)
        token = first_action_entropy(logits)[0]
        out = {"action_chunk": from_bins(logits[0].argmax(-1)), "entropy": token}
        return out | {"token_entropy": token} | self.scores(batch)

    @torch.no_grad()
    def ambiguity_score(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Mean entropy (nats) of the first action's 7 token distributions: the paper's
        baseline score (the action about to be executed, so the score means the same for
        any chunk)."""
        return first_action_entropy(self.logits(batch))


class BaseOFT(_Monolithic):
    """OFT-style head: a continuous action chunk decoded in parallel (L1), FiLM, proprio."""

    def __init__(self, cfg: MonolithicConfig) -> None:
        super().__init__()
        self.config = self.cfg = cfg
        self.backbone = _Backbone(cfg, cfg.chunk, film=True)
        self.head = nn.Sequential(
            nn.Linear(cfg.dim, cfg.dim), nn.GELU(), nn.Linear(cfg.dim, ACTION_DIM)
        )

    def predict(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        out, _, _ = self.backbone(batch)
        return torch.tanh(self.head(out))  # (B, chunk, 7) in the controller's [-1, 1]

    def predict_chunk(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """The regressed chunk (B, chunk, 7) of each row."""
        return self.predict(batch)

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        batch = self.training_batch(batch)
        target = batch["actions"][:, : self.cfg.chunk]
        err = F.l1_loss(self.predict(batch), target, reduction="none")
        loss = self.masked_mean(err, batch)
        return loss, {"action_l1": loss.detach()}

    @torch.no_grad()
    def select_action(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One observation (no batch axis) -> a (chunk, 7) action chunk, and for entity
        scenes the query attention's entropy over E_t (``entropy``)."""
        batch = {k: v.unsqueeze(0) for k, v in obs.items()}
        return {"action_chunk": self.predict(batch)[0]} | self.scores(batch)
