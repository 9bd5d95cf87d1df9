"""The monolithic baselines: Base VLA (the OpenVLA stand-in) and Base OFT (OpenVLA-OFT+).

Both read the same inputs, RGB patch tokens + instruction tokens + proprio q_t, through one
network with no grounding step:

- :class:`BaseVLA` follows OpenVLA's action discretisation: each of the 7 action dimensions
  is a 256-way classification over uniform bins on [-1, 1] (the ``pd_ee_delta_pose`` range),
  trained with cross-entropy. Departure: the 7 action tokens are predicted in parallel from
  7 learned queries instead of autoregressively by a language model, and bins are uniform
  on the controller's range instead of OpenVLA's 1st-99th percentile bins. ``chunk`` (1,
  OpenVLA's own, is the registered value; the sweep also tries 8) is how many future actions
  it predicts at once, 7 tokens each from ``7 * chunk`` queries, executed as a chunk.
  Its ambiguity score is the entropy of its action-token distribution (the first action's
  7 tokens, the action about to be executed, whatever the chunk); its entity-retrieval score
  is the attention mass its instruction tokens put on each entity's patches.
- :class:`BaseOFT` takes OFT's changes (Kim et al. 2025): a continuous head that regresses a
  chunk of ``chunk`` future actions in parallel with an L1 loss, FiLM language conditioning
  of the visual features, and proprio input.

Images: the camera renders at the profile's resolution (128 px by default); the baselines read
it area-downsampled to ``image_size`` (64 px by default) so that their training fits the CPU
budget; a departure recorded in the report (the paper's OpenVLA reads 224 px).

Batches (the same keys for every image policy): ``tokens`` (B, 64, token_dim), the frozen
pretrained backbone's patch tokens of the frame (``encoder="backbone"``, every registered
baseline; ``rgb`` (B, H, W, 3) uint8 with the from-scratch ``encoder="scratch"``), ``proprio``
(B, P) float, ``instr_id`` (B,) long into the table given to :meth:`set_instructions`,
``actions`` (B, K, 7) float (K >= ``chunk``; each policy trains on its first ``chunk``), and for
``oracle_maps=True`` (``base_oft_oracle``) ``oracle_maps`` (B, 64, 7): the oracle detector's
pooled class masks and depth, appended to each token.

``proprio`` is standardised inside the network by the training rows' per-dimension mean and
std (:meth:`_Backbone.set_input_stats`, called by the trainer; buffers saved in the checkpoint,
so a rollout's raw q_t is scaled as in training). Without it, Base OFT's base sweep point fit
its translation actions at training R^2 0.02 / 0.00 (x / y) after 1500 steps and 0.27 / 0.13
after 6000 (``progal action-fit``), 0/40 validation success at each.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from progal.models.configuration import MonolithicConfig
from progal.models.policy import Policy
from progal.models.vision import (
    AttnBlock,
    PatchEncoder,
    TokenProjector,
    image_input,
    instruction_tokens,
)
from progal.perception.backbone import ORACLE_DIM, TOKEN_GRID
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


class _Backbone(nn.Module):
    """Patch tokens + instruction tokens + a proprio token + readout queries -> transformer."""

    def __init__(self, cfg: MonolithicConfig, n_queries: int, film: bool) -> None:
        super().__init__()
        self.cfg = cfg
        film_dim = EMBED_DIM if film else None
        if cfg.encoder == "backbone":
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
            AttnBlock(cfg.dim, cfg.heads, cfg.mlp_ratio) for _ in range(cfg.layers)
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
        ``weights``), number of image tokens: the patches and any keypoint token)."""
        proprio, instr_id = batch["proprio"], batch["instr_id"]
        tok, tmask = self.instruction(instr_id)
        pooled = (tok * tmask[..., None]).sum(1) / tmask.sum(1, keepdim=True).clamp(min=1)
        cond = pooled if self.patches.films is not None else None
        if self.cfg.encoder == "backbone":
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
        pad = torch.cat([free.expand(b, p), ~tmask, free, free.expand(b, self.queries.shape[1])], 1)
        maps = []
        for blk in self.blocks:
            x, w = blk(x, pad, weights)
            maps.append(w)
        return self.norm(x[:, -self.queries.shape[1] :]), maps, p


class _Monolithic(Policy):
    """What the two baselines share around :class:`_Backbone`: its instruction table and
    proprio statistics, set from the training arrays."""

    backbone: _Backbone

    def set_instructions(self, texts: list[str]) -> None:
        self.backbone.set_instructions(texts)

    def set_input_stats(self, proprio: torch.Tensor) -> None:
        self.backbone.set_input_stats(proprio)

    def prepare(self, arrays: Mapping[str, Any], *, fit_stats: bool) -> None:
        """The arrays' instruction table, and (``fit_stats``) the statistics of their q_t."""
        self.set_instructions(arrays["instructions"])
        if fit_stats:
            self.set_input_stats(arrays["q"])


def first_action_entropy(logits: torch.Tensor) -> torch.Tensor:
    """(B,): the mean entropy (nats) of the first action's 7 token distributions of Base VLA's
    ``(B, chunk, 7, 256)`` logits (its ambiguity score)."""
    logp = logits[:, 0].log_softmax(-1)
    return -(logp.exp() * logp).sum(-1).mean(-1)


class BaseVLA(_Monolithic):
    """OpenVLA stand-in: 7 action dimensions x 256 bins, cross-entropy, for each of the
    ``chunk`` actions it predicts at once (1: OpenVLA's one step per call)."""

    def __init__(self, cfg: MonolithicConfig) -> None:
        super().__init__()
        self.config = self.cfg = cfg
        self.backbone = _Backbone(cfg, ACTION_DIM * cfg.chunk, film=False)
        self.head = nn.Linear(cfg.dim, N_BINS)

    def logits(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, chunk, 7, 256): one bin distribution per action dimension and chunk step."""
        out, _, _ = self.backbone(batch)
        return self.head(out).unflatten(1, (self.cfg.chunk, ACTION_DIM))

    def predict_chunk(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """The greedy action tokens of each row, decoded: a (B, chunk, 7) chunk."""
        return from_bins(self.logits(batch).argmax(-1))

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        logits = self.logits(batch)
        target = to_bins(batch["actions"][:, : self.cfg.chunk])
        loss = F.cross_entropy(logits.reshape(-1, N_BINS), target.reshape(-1))
        return loss, {"action_ce": loss.detach()}

    @torch.no_grad()
    def select_action(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One observation (no batch axis) -> greedy action tokens as a (chunk, 7) chunk, and
        the first action's token entropy (its ambiguity score, :meth:`ambiguity_score`)."""
        logits = self.logits({k: v.unsqueeze(0) for k, v in obs.items()})
        entropy = first_action_entropy(logits)[0]
        return {"action_chunk": from_bins(logits[0].argmax(-1)), "entropy": entropy}

    @torch.no_grad()
    def ambiguity_score(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Mean entropy (nats) of the first action's 7 token distributions: the paper's
        baseline score (the action about to be executed, so the score means the same for
        any chunk)."""
        return first_action_entropy(self.logits(batch))

    def entity_scorer(self) -> str:
        """The attention mass on each entity's patches (:meth:`entity_attention`)."""
        return "attention mass"

    @torch.no_grad()
    def patch_attention(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, grid * grid): the last layer's head-averaged attention of the instruction tokens
        on each image patch (row-major over the patch grid), averaged over the valid tokens.
        Its sum over the patches is at most 1 (the rest goes to text, proprio and queries)."""
        _, maps, p = self.backbone(batch, weights=True)
        _, tmask = self.backbone.instruction(batch["instr_id"])
        grid = self.backbone.patches.grid
        att = maps[-1][:, p : p + tmask.shape[1], : grid * grid]  # text queries -> patch keys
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


class BaseOFT(_Monolithic):
    """OpenVLA-OFT+ stand-in: parallel continuous action chunk (L1), FiLM, proprio."""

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
        target = batch["actions"][:, : self.cfg.chunk]
        loss = F.l1_loss(self.predict(batch), target)
        return loss, {"action_l1": loss.detach()}

    @torch.no_grad()
    def select_action(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """One observation (no batch axis) -> a (chunk, 7) action chunk."""
        return {"action_chunk": self.predict({k: v.unsqueeze(0) for k, v in obs.items()})[0]}
