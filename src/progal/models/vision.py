"""Image and text front ends shared by the monolithic baselines and the ``no_gsm`` ablation.

The paper's backbones are 7B VLMs (OpenVLA: SigLIP + DINOv2 patch tokens into Llama-2). At
CPU scale we keep the *interface*: an image becomes a grid of patch tokens, an instruction a
sequence of token embeddings from the same offline text encoder pi_slow uses
(all-MiniLM-L6-v2), and a transformer fuses them. Departure (written in the paper's table):
the patch encoder is a small CNN trained from scratch on our demos, not a pretrained ViT,
because no model hub is reachable here and a 2-core CPU cannot fine-tune a ViT.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from progal.planning.encoder import EMBED_DIM, sentence_encoder

MAX_TOKENS = 32


class FiLM(nn.Module):
    """Feature-wise linear modulation (OFT's language conditioning): x * (1 + gamma) + beta."""

    def __init__(self, cond_dim: int, channels: int) -> None:
        super().__init__()
        self.proj = nn.Linear(cond_dim, 2 * channels)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        gamma, beta = self.proj(cond).chunk(2, dim=-1)
        shape = (x.shape[0], -1) + (1,) * (x.dim() - 2)
        return x * (1 + gamma.view(shape)) + beta.view(shape)


def image_input(rgb: torch.Tensor, size: int) -> torch.Tensor:
    """Camera frames (B, H, W, 3) uint8 -> (B, 3, size, size) float in [0, 1], area-resized
    when the camera's resolution differs from the encoder's (the profile renders 128 px)."""
    img = rgb.permute(0, 3, 1, 2).float() / 255.0
    if img.shape[-1] != size or img.shape[-2] != size:
        img = F.interpolate(img, size=(size, size), mode="area")
    return img


class PatchEncoder(nn.Module):
    """RGB (B, 3, H, W) in [0, 1] -> patch tokens (B, P, d) on an (H/16) x (W/16) grid.

    With ``film_dim`` set, every conv stage is FiLM-modulated by a conditioning vector
    (OpenVLA-OFT's FiLM: language reaches the visual features, not only the fusion layers).
    """

    def __init__(self, dim: int, image_size: int, film_dim: int | None = None) -> None:
        super().__init__()
        if image_size % 16:
            raise ValueError(f"image_size={image_size} must be a multiple of 16")
        chans = [3, 32, 64, 128, dim]
        self.convs = nn.ModuleList(
            nn.Conv2d(chans[i], chans[i + 1], 3, stride=2, padding=1) for i in range(4)
        )
        self.norms = nn.ModuleList(nn.GroupNorm(8, c) for c in chans[1:])
        self.films = (
            nn.ModuleList(FiLM(film_dim, c) for c in chans[1:]) if film_dim is not None else None
        )
        self.grid = image_size // 16
        self.pos = nn.Parameter(torch.zeros(1, self.grid * self.grid, dim))
        nn.init.trunc_normal_(self.pos, std=0.02)

    def forward(self, rgb: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        x = rgb
        for i, (conv, norm) in enumerate(zip(self.convs, self.norms, strict=True)):
            x = norm(conv(x))
            if self.films is not None:
                if cond is None:
                    raise ValueError("this encoder is FiLM-conditioned: pass cond")
                x = self.films[i](x, cond)
            x = torch.relu(x)
        return x.flatten(2).transpose(1, 2) + self.pos


@cache
def _token_embeddings(text: str) -> np.ndarray:
    out = sentence_encoder().encode(text, output_value="token_embeddings")
    return np.asarray(out, dtype=np.float32)[:MAX_TOKENS]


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
    """A pre-norm transformer block that also returns its attention weights (for retrieval)."""

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.n1, self.n2 = nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.mlp = nn.Sequential(nn.Linear(dim, 4 * dim), nn.GELU(), nn.Linear(4 * dim, dim))

    def forward(
        self, x: torch.Tensor, pad: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.n1(x)
        out, weights = self.attn(
            h, h, h, key_padding_mask=pad, need_weights=True, average_attn_weights=True
        )
        x = x + out
        return x + self.mlp(self.n2(x)), weights
