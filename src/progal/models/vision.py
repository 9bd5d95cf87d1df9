"""Image and text front ends shared by the monolithic baselines and the ``no_gsm`` ablation.

The paper's backbones are 7B VLMs (OpenVLA: SigLIP + DINOv2 patch tokens into Llama-2). At
CPU scale we keep the *interface*: an image becomes a grid of patch tokens, an instruction a
sequence of token embeddings from the same offline text encoder pi_slow uses
(all-MiniLM-L6-v2), and a transformer fuses them.

Patch tokens come from one of two encoders (``encoder`` in the model configs):

- ``backbone`` (every registered variant): :class:`TokenProjector` over the frozen tokens of
  the profile's pretrained backbone (:func:`progal.perception.backbone.frame_tokens`), the same
  network the learned detector reads, cached once in the training arrays. OpenVLA's encoders
  are pretrained too; ours is pretrained on the demo frames with dense labels (departure in
  the paper's table: no hub is reachable, and a 2-core CPU cannot fine-tune a ViT).
- ``scratch``: :class:`PatchEncoder`, a conv stem trained from scratch with the policy; what
  the checkpoints made before the backbone existed used (they rebuild with it).
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from progal.planning.encoder import EMBED_DIM, cached, sentence_encoder

MAX_TOKENS = 32


class FiLM(nn.Module):
    """Feature-wise linear modulation (OFT's language conditioning): x * (1 + gamma) + beta."""

    def __init__(self, cond_dim: int, channels: int) -> None:
        super().__init__()
        self.proj = nn.Linear(cond_dim, 2 * channels)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """``x``: a feature map (B, C, H, W), or tokens (B, P, C) with the channels last."""
        gamma, beta = self.proj(cond).chunk(2, dim=-1)
        if x.dim() == 3:
            return x * (1 + gamma[:, None]) + beta[:, None]
        shape = (x.shape[0], -1) + (1,) * (x.dim() - 2)
        return x * (1 + gamma.view(shape)) + beta.view(shape)


def resize_frames(rgb: torch.Tensor, size: int, block: int = 4096) -> torch.Tensor:
    """Camera frames (B, H, W, 3) uint8 -> (B, size, size, 3) uint8, area-averaged and rounded.

    Done once for the training arrays and on every frame at test time, so a policy sees the
    same pixels in both (and the per-step interpolation leaves the training loop)."""
    if rgb.shape[1] == size and rgb.shape[2] == size:
        return rgb
    out = []
    for i in range(0, len(rgb), block):
        img = rgb[i : i + block].permute(0, 3, 1, 2).float()
        img = F.interpolate(img, size=(size, size), mode="area")
        out.append(img.round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1).contiguous())
    return torch.cat(out) if out else rgb.new_zeros((0, size, size, 3))


def image_input(rgb: torch.Tensor, size: int) -> torch.Tensor:
    """Camera frames (B, H, W, 3) uint8 -> (B, 3, size, size) float in [0, 1], area-resized
    when the camera's resolution differs from the encoder's (the profile renders 128 px)."""
    img = rgb.permute(0, 3, 1, 2).float() / 255.0
    if img.shape[-1] != size or img.shape[-2] != size:
        img = F.interpolate(img, size=(size, size), mode="area")
    return img


class SpatialSoftmax(nn.Module):
    """Feature map (B, C, H, W) -> (B, 2C): each channel's soft-argmax image coordinates in
    [-1, 1] (Levine et al. 2016, "End-to-end training of deep visuomotor policies"; the
    keypoint layer of robomimic's and Diffusion Policy's image encoders), with a learned
    temperature. It hands the policy *where* a feature is as numbers, which a from-scratch
    patch encoder otherwise has to learn to write into its token values."""

    def __init__(self) -> None:
        super().__init__()
        self.log_temp = nn.Parameter(torch.zeros(()))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, c, h, w = x.shape
        att = (x.flatten(2) / self.log_temp.exp()).softmax(-1).view(b, c, h, w)
        ys = torch.linspace(-1, 1, h, device=x.device, dtype=x.dtype)
        xs = torch.linspace(-1, 1, w, device=x.device, dtype=x.dtype)
        return torch.cat([(att.sum(2) * xs).sum(-1), (att.sum(3) * ys).sum(-1)], -1)


class PatchEncoder(nn.Module):
    """RGB (B, 3, H, W) in [0, 1] -> patch tokens (B, P, d) on an (H/16) x (W/16) grid.

    A patchifying conv stem, in the spirit of a ViT's patch embedding (OpenVLA's SigLIP and
    DINOv2 cut 14-px patches) but in three non-overlapping stages (4 x 4 px cells, then 2 x 2
    cells twice), each GroupNorm + ReLU, so that a from-scratch encoder still sees inside a
    16-px patch. It replaced a four-stage 3 x 3 stride-2 CNN whose backward pass was a quarter
    of a Base OFT training step; the whole step went from about 330 to 290 ms at width 128
    (``progal train-bench``; the transformer over ~60 tokens is the rest).

    With ``film_dim`` set, every stage is FiLM-modulated by a conditioning vector
    (OpenVLA-OFT's FiLM: language reaches the visual features, not only the fusion layers).

    With ``keypoints`` set, one more token follows the patch tokens: a :class:`SpatialSoftmax`
    over the first stage's (image/4)-px cells, projected to ``dim``. Without it the baselines
    did not learn where to move: a Base OFT trained for the default budget (6000 steps) had a
    training-set R^2 of 0.05 / 0.02 on the x / y translation actions, no better than a
    constant, and 0/40 nominal success (``results/oft_probe``). On held-out demos after 1500
    steps the keypoint token raised the y R^2 from about 0 to 0.27 and z from 0.12 to 0.35.
    (Numbers from a diagnostic run, named in the report.)
    """

    STAGES = ((4, 32), (2, 64), (2, None))  # (kernel = stride, out channels; None = dim)

    def __init__(
        self, dim: int, image_size: int, film_dim: int | None = None, keypoints: bool = False
    ) -> None:
        super().__init__()
        if image_size % 16:
            raise ValueError(f"image_size={image_size} must be a multiple of 16")
        chans = [3] + [c or dim for _, c in self.STAGES]
        self.convs = nn.ModuleList(
            nn.Conv2d(chans[i], chans[i + 1], k, stride=k) for i, (k, _) in enumerate(self.STAGES)
        )
        self.norms = nn.ModuleList(nn.GroupNorm(8, c) for c in chans[1:])
        self.films = (
            nn.ModuleList(FiLM(film_dim, c) for c in chans[1:]) if film_dim is not None else None
        )
        self.grid = image_size // 16
        self.keypoints = (
            nn.Sequential(SpatialSoftmax(), nn.Linear(2 * chans[1], dim)) if keypoints else None
        )
        self.pos = nn.Parameter(torch.zeros(1, self.grid * self.grid, dim))
        nn.init.trunc_normal_(self.pos, std=0.02)

    def forward(self, rgb: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        """(B, P, d) patch tokens, then the keypoint token when the encoder has one."""
        x, key = rgb, None
        for i, (conv, norm) in enumerate(zip(self.convs, self.norms, strict=True)):
            x = norm(conv(x))
            if self.films is not None:
                if cond is None:
                    raise ValueError("this encoder is FiLM-conditioned: pass cond")
                x = self.films[i](x, cond)
            x = torch.relu(x)
            if i == 0 and self.keypoints is not None:
                key = self.keypoints(x)[:, None]
        tokens = x.flatten(2).transpose(1, 2) + self.pos
        return tokens if key is None else torch.cat([tokens, key], 1)


class TokenProjector(nn.Module):
    """Frozen backbone tokens (B, P, token_dim) -> patch tokens (B, P, d) on a square grid:
    LayerNorm, a linear map, FiLM by a conditioning vector when ``film_dim`` is set (OFT's
    language conditioning reaches the visual features, here after the frozen encoder), and a
    learned positional embedding. ``grid`` is the side of the token grid."""

    def __init__(self, token_dim: int, dim: int, grid: int, film_dim: int | None = None) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(token_dim)
        self.proj = nn.Linear(token_dim, dim)
        self.film = FiLM(film_dim, dim) if film_dim is not None else None
        self.films = self.film  # the attribute PatchEncoder's callers test for FiLM
        self.grid = grid
        self.pos = nn.Parameter(torch.zeros(1, grid * grid, dim))
        nn.init.trunc_normal_(self.pos, std=0.02)

    def forward(self, tokens: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        x = self.proj(self.norm(tokens.float()))
        if self.film is not None:
            if cond is None:
                raise ValueError("this projector is FiLM-conditioned: pass cond")
            x = torch.relu(self.film(x, cond))
        return x + self.pos


def _tokens_of(text: str) -> np.ndarray:
    out = sentence_encoder().encode(text, output_value="token_embeddings")
    return np.asarray(out, dtype=np.float32)[:MAX_TOKENS]


@cache
def _token_embeddings(text: str) -> np.ndarray:
    """MiniLM's token embeddings of one text, memoised and kept on disk
    (:func:`progal.planning.encoder.cached`)."""
    return cached(f"tokens{MAX_TOKENS}", text, _tokens_of)


def instruction_tokens(texts: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
    """Frozen MiniLM token embeddings, padded: (B, MAX_TOKENS, 384) and a (B, T) valid mask."""
    out = torch.zeros(len(texts), MAX_TOKENS, EMBED_DIM)
    mask = torch.zeros(len(texts), MAX_TOKENS, dtype=torch.bool)
    for i, text in enumerate(texts):
        emb = torch.from_numpy(_token_embeddings(text))
        out[i, : len(emb)] = emb
        mask[i, : len(emb)] = True
    return out, mask


class AttnBlock(nn.Module):
    """A pre-norm transformer block; with ``weights=True`` it also returns its head-averaged
    attention weights (for entity retrieval), else None.

    Training and rollouts use torch's fused ``scaled_dot_product_attention`` with the
    padding as an additive -inf mask (measured on the 2-core CPU at batch 128, 4 heads of 16,
    105 tokens: 39 ms forward + backward against 85 ms for the written-out softmax). The
    written-out path remains for ``weights=True``, which needs the weights themselves."""

    def __init__(self, dim: int, heads: int, mlp_ratio: int = 4, dropout: float = 0.0) -> None:
        super().__init__()
        self.dropout = dropout  # on both residual branches, in training, when > 0
        self.n1, self.n2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.heads = heads
        self.mlp = nn.Sequential(
            nn.Linear(dim, mlp_ratio * dim), nn.GELU(), nn.Linear(mlp_ratio * dim, dim)
        )

    def forward(
        self,
        x: torch.Tensor,
        pad: torch.Tensor | None = None,
        weights: bool = False,
        keep: int | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``pad`` (B, T) True = a padding key (gets no attention).

        ``keep``: only the last ``keep`` tokens are updated and returned, (B, keep, d); every
        token is still a key and value. For a last block whose other outputs nobody reads (the
        baselines read their action queries only), this is the same function of the inputs
        without the projection and MLP of the tokens that are dropped anyway (a third of a
        Base OFT training step). Not with ``weights``, whose maps cover every token."""
        b, t, d = x.shape
        if keep is not None and weights:
            raise ValueError("AttnBlock: keep drops the rows that weights=True returns")
        q, k, v = self.qkv(self.n1(x)).view(b, t, 3, self.heads, d // self.heads).unbind(2)
        if keep is not None:
            x, q = x[:, t - keep :], q[:, t - keep :]
        q, k, v = (z.transpose(1, 2) for z in (q, k, v))  # (B, H, T, d_h)
        a = None
        if weights:
            scores = q @ k.transpose(-1, -2) / math.sqrt(d // self.heads)
            if pad is not None:
                scores = scores.masked_fill(pad[:, None, None, :], float("-inf"))
            a = scores.softmax(-1)
            out = a @ v
        else:
            mask = None
            if pad is not None:
                mask = torch.zeros(b, 1, 1, t, dtype=q.dtype, device=q.device)
                mask = mask.masked_fill(pad[:, None, None, :], float("-inf"))
            out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        out = out.transpose(1, 2).reshape(b, x.shape[1], d)
        x = x + self._drop(self.proj(out))
        return x + self._drop(self.mlp(self.n2(x))), (a.mean(1) if a is not None else None)

    def _drop(self, h: torch.Tensor) -> torch.Tensor:
        """Residual dropout (the transformer's own regulariser, Vaswani et al. 2017): a
        no-op, drawing no random numbers, at ``dropout=0`` and in eval mode."""
        if self.dropout > 0 and self.training:
            return F.dropout(h, self.dropout, training=True)
        return h
