"""Thm. 1 on a trained checkpoint: ``log N - L_GAC <= I(S; E)`` on validation frames.

For every validation frame the model's own query ``q = Embed_sym(s_t)`` and keys
``k_i = Embed_gnd(e_i)`` (with the reference hop's term, as SACA reads them) give the critic
``f(s, e) = cos(q, k) / tau`` of the GAC loss (paper eq. ``gac-tight``, ``tau`` the
checkpoint's). Two samplers of the ``N - 1`` negatives:

* ``marginal`` (Thm. 1's assumption): the positive keys ``k+`` of frames from *other*
  episodes, uniformly; i.e. draws of ``E`` from its marginal over the validation frames,
  independent of the query's ``s``. Frames of the query's own episode are left out: they show
  the same entity again (a draw of ``p(e | s)``, not of ``p(e)``). ``trials`` independent
  draws per frame, averaged.
* ``in-scene`` (the loss as trained, its in-scene part): ``N - 1`` of the *other* entities
  of the same frame (only frames with at least ``N`` entities; the scenes hold 2-9), and a
  row ``N = scene`` with every entity of the frame, whose ``log N`` is the mean of
  ``log n_t``. These negatives are never the positive's own kind of draw; the synthetic
  check (:mod:`progal.theory.infonce`) shows such a "bound" tracks ``N``, not ``I(S; E)``.

``I(S; E)``: ``S`` = the sub-goal template (its 8 field indices, discrete); ``E`` = e+'s
*perceived discrete attributes* (category, colour, size, as the GSM reads them from the
entity features), so ``I(S; E)`` is a plug-in estimate with the Miller-Madow correction
(:func:`progal.theory.estimators.plugin_mi`, validated in ``progal theory validate``), over
the same frames the loss averages over. The critic reads e+'s full feature vector, of which
the attributes are a function, so by data processing ``I(S; E_attr) <= I(S; E_feat)``: a
bound above ``I(S; E_attr)`` does not by itself contradict Thm. 1 for ``E_feat``. The rows
therefore also give ``H(S)``, which caps ``I(S; E)`` for *any* ``E``: a bound above ``H(S)``
would contradict Thm. 1 whatever ``E`` is.

Intervals: frames of one episode are not independent, so both the bound's and the MI's 95%
intervals are percentile intervals of an *episode* bootstrap (whole episodes resampled).

Verdict per row (``verdict``): ``holds`` if the bound's upper end is at most the MI's lower
end, ``fails`` if the bound's lower end exceeds the MI's upper end, ``inconclusive``
otherwise. ``exceeds_entropy``: the bound's lower end is above the plug-in ``H(S)`` (a
violation for every choice of ``E``; an episode bootstrap of a plug-in entropy is biased
down, as resampled episodes repeat templates, so the point estimate is the cap used).
``saturated``: bound >= 0.9 log N (the ``log N`` cap of InfoNCE binds, so the row says
little about ``I``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from progal.theory.estimators import codes, plugin_entropy, plugin_mi
from progal.theory.trained import batches, cluster_bootstrap, r6

NS = (2, 4, 8, 16, 32)


@dataclass(frozen=True)
class BoundRow:
    variant: str
    sampler: str
    N: int | str
    frames: int
    episodes: int
    log_n: float
    loss: float
    bound: float
    lo: float
    hi: float
    mi: float
    mi_lo: float
    mi_hi: float
    entropy_s: float
    marginal_negatives: bool
    saturated: bool
    exceeds_entropy: bool
    verdict: str

    def to_json(self) -> dict:
        return asdict(self)


def verdict(lo: float, hi: float, mi_lo: float, mi_hi: float) -> str:
    """``holds`` if ``hi <= mi_lo``, ``fails`` if ``lo > mi_hi``, else ``inconclusive``."""
    if hi <= mi_lo:
        return "holds"
    if lo > mi_hi:
        return "fails"
    return "inconclusive"


@torch.no_grad()
def embeddings(policy: torch.nn.Module, data: dict[str, Any]) -> dict[str, np.ndarray]:
    """Per frame: the normalised query (B, d), all normalised keys (B, n, d), the mask, the
    index of e+, and ``f = 1 / tau`` (cosine similarities are scaled by it)."""
    model = policy.model
    if not model.cfg.has_saca or model.cfg.key_source != "entities":
        raise ValueError(f"{model.cfg.name}: no SACA over GSM entities, no L_GAC to bound")
    qs, ks = [], []
    for b in batches(data):
        q = model.query(b)
        k, _, _ = model.ground(b)
        qs.append(F.normalize(q, dim=-1))
        ks.append(F.normalize(k, dim=-1))
    return {
        "q": torch.cat(qs).numpy().astype(np.float64),
        "k": torch.cat(ks).numpy().astype(np.float64),
        "mask": data["entity_mask"].numpy(),
        "positive": data["positive"].numpy(),
        "scale": 1.0 / float(model.cfg.tau),
    }


def entity_attributes(feats: np.ndarray) -> np.ndarray:
    """(B, 3) integer codes of (category, colour, size) of each row's entity feature vector."""
    from progal.perception.gsm import entity_category, entity_colour, entity_size

    out = [(entity_category(f), entity_colour(f), entity_size(f)) for f in feats]
    _, inv = np.unique(np.array(out, dtype=object).astype(str), axis=0, return_inverse=True)
    return inv.reshape(-1)


def _losses(pos: np.ndarray, neg: np.ndarray) -> np.ndarray:
    """``-log softmax`` of the positive's score against the negatives' (last axis)."""
    scores = np.concatenate([pos[..., None], neg], axis=-1)
    top = scores.max(-1, keepdims=True)
    return (top[..., 0] + np.log(np.exp(scores - top).sum(-1))) - scores[..., 0]


def marginal_losses(
    emb: dict[str, np.ndarray], episode: np.ndarray, n: int, trials: int, rng: np.random.Generator
) -> np.ndarray:
    """Per frame, the loss with ``n - 1`` marginal negatives (other episodes' e+ keys),
    averaged over ``trials`` draws."""
    idx = np.arange(len(episode))
    kpos = emb["k"][idx, emb["positive"]]
    sims = emb["scale"] * emb["q"] @ kpos.T  # [query frame, frame whose e+ key]
    out = np.empty(len(idx))
    for i in idx:
        pool = np.flatnonzero(episode != episode[i])
        draw = pool[rng.integers(0, len(pool), (trials, n - 1))]
        out[i] = _losses(np.full(trials, sims[i, i]), sims[i, draw]).mean()
    return out


def in_scene_losses(
    emb: dict[str, np.ndarray], n: int | None, trials: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Per frame with at least ``n`` entities (every frame for ``n=None``): the loss with
    ``n - 1`` other entities of the same frame (all of them for None), and log of the
    candidate count. Returns (frame indices, losses, log counts) as two arrays of rows."""
    rows, losses, logs = [], [], []
    for i in range(len(emb["q"])):
        valid = np.flatnonzero(emb["mask"][i])
        p = int(emb["positive"][i])
        others = valid[valid != p]
        if n is not None and len(others) < n - 1:
            continue
        s = emb["scale"] * emb["k"][i] @ emb["q"][i]
        if n is None:
            loss = float(_losses(np.array(s[p]), s[others])) if len(others) else 0.0
            count = len(valid)
        else:
            draw = np.stack([rng.choice(others, n - 1, replace=False) for _ in range(trials)])
            loss = float(_losses(np.full(trials, s[p]), s[draw]).mean())
            count = n
        rows.append(i)
        losses.append(loss)
        logs.append(math.log(count))
    return np.array(rows, int), np.stack([np.array(losses), np.array(logs)])


def mutual_information(
    s: np.ndarray, e: np.ndarray, episode: np.ndarray, n_boot: int, seed: int
) -> dict[str, float]:
    """Plug-in (Miller-Madow) ``I(S; E)`` with its episode-bootstrap interval, and ``H(S)``."""
    mi = plugin_mi(s, e)
    mi_lo, mi_hi = cluster_bootstrap(
        lambda ix: plugin_mi(s[ix], e[ix]), episode, n_boot=n_boot, seed=seed
    )
    return {"mi": mi, "mi_lo": mi_lo, "mi_hi": mi_hi, "hs": plugin_entropy(s)}


def check_bound(
    variant: str,
    policy: torch.nn.Module,
    data: dict[str, Any],
    *,
    ns: tuple[int, ...] = NS,
    trials: int = 20,
    n_boot: int = 200,
    seed: int = 0,
) -> list[BoundRow]:
    """Rows of ``log N - L`` against ``I(S; E_attr)`` for both samplers and every ``N``."""
    keep = (data["positive"] >= 0).numpy()
    data = {k: (v[torch.from_numpy(keep)] if torch.is_tensor(v) else v) for k, v in data.items()}
    emb = embeddings(policy, data)
    episode = data["episode"].numpy()
    s = codes(data["template_tokens"].numpy())
    idx = np.arange(len(s))
    e = entity_attributes(data["entity_feats"].numpy()[idx, emb["positive"]])
    info = mutual_information(s, e, episode, n_boot, seed)
    rows = []

    def row(sampler: str, n: int | str, frames: np.ndarray, loss: np.ndarray, logn: np.ndarray):
        ep = episode[frames]
        bound_of = lambda ix: float(np.mean(logn[ix] - loss[ix]))  # noqa: E731
        bound = bound_of(np.arange(len(frames)))
        lo, hi = cluster_bootstrap(bound_of, ep, n_boot=n_boot, seed=seed)
        mean_log = float(np.mean(logn))
        rows.append(
            BoundRow(
                variant=variant,
                sampler=sampler,
                N=n,
                frames=len(frames),
                episodes=len(np.unique(ep)),
                log_n=r6(mean_log),
                loss=r6(float(loss.mean())),
                bound=r6(bound),
                lo=r6(lo),
                hi=r6(hi),
                mi=r6(info["mi"]),
                mi_lo=r6(info["mi_lo"]),
                mi_hi=r6(info["mi_hi"]),
                entropy_s=r6(info["hs"]),
                marginal_negatives=sampler == "marginal",
                saturated=bool(bound >= 0.9 * mean_log),
                exceeds_entropy=bool(lo > info["hs"]),
                verdict=verdict(lo, hi, info["mi_lo"], info["mi_hi"]),
            )
        )

    for n in ns:
        rng = np.random.default_rng([seed, n, 0])
        loss = marginal_losses(emb, episode, n, trials, rng)
        row("marginal", n, idx, loss, np.full(len(idx), math.log(n)))
    for n in (*ns, None):
        rng = np.random.default_rng([seed, n or 0, 1])
        frames, (loss, logn) = in_scene_losses(emb, n, trials, rng)
        if len(frames) == 0:
            continue
        row("in-scene", n if n is not None else "scene", frames, loss, logn)
    return rows


def run(
    checkpoints: dict[str, Path],
    arrays: Path,
    *,
    ns: tuple[int, ...] = NS,
    trials: int = 20,
    n_boot: int = 200,
    seed: int = 0,
) -> dict[str, Any]:
    """``progal theory bound``: every variant whose checkpoint exists; the others listed."""
    from progal.theory.trained import existing_policies, load_arrays, provenance, record

    torch.set_num_threads(1)
    data = load_arrays(arrays)
    rows = []
    loaded, used, missing = existing_policies(checkpoints)
    for name, policy in loaded:
        rows += [
            r.to_json()
            for r in check_bound(name, policy, data, ns=ns, trials=trials, n_boot=n_boot, seed=seed)
        ]
    return record(
        "bound",
        rows,
        checkpoints=used,
        missing_checkpoints=missing,
        arrays=provenance(arrays),
        n=int((data["positive"] >= 0).sum()),
        seed=seed,
        trials=trials,
        n_boot=n_boot,
        S="sub-goal template (8 field indices)",
        E="e+'s perceived (category, colour, size); H(S) caps I(S; E) for any E",
        estimator="plug-in MI, Miller-Madow; 95% episode-bootstrap intervals",
    )
