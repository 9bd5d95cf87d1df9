"""Prop. 1's assumption on a trained checkpoint: ``I(L; a | g, C) = 0`` on validation frames.

Assumption 1 (verification bottleneck) is ``a_t ⊥ L | (g_t, q_t)``; Prop. 1 is then the chain
rule (on plug-in estimates an identity for any data, so only the assumption is tested).

Design. Observationally every validation frame has one instruction and its own ``(g_t, q_t)``
(continuous), so ``L`` and ``(g, q)`` are confounded by the scene. We randomise ``L`` instead:
each validation episode gets ``K`` instructions that the planner maps to the *same* sub-goals
(its demo's own and ``K - 1`` others realised by the instruction generator from those
sub-goals, each checked by re-planning), and each frame draws one of them uniformly
(``L`` = its index ``0..K-1``, seeded). Then ``s_t``, ``E_t``, ``q_t`` (hence ``g_t``) are
those of the frame whatever ``L`` is, and ``L`` is independent of every function of the frame:
a test of ``a ⊥ L | Z`` with ``Z`` any function of the frame has its nominal size under the
null, and with ``Z = (episode, s_t)`` (the strata) it conditions on what fixes ``g_t``'s
entity. ``a`` = the first action of pi_fast's predicted chunk, given ``(g_t, q_t)`` and, for
``lang_to_fast`` only, the embedding of the drawn ``L``; discretised into terciles of its
projection on the first principal component (over the sample).

Rows:

* ``G-test``: the G statistic of ``L ⊥ a_disc | strata`` (that of
  :func:`progal.theory.estimators.g_test`, with its asymptotic chi^2 p-value ``p_chi2``) and
  its *randomisation* p-value ``p_value``: ``L`` redrawn uniformly ``n_rand`` times as the
  design drew it, ``(1 + #{G_r >= G}) / (1 + n_rand)``, exact under the null whatever the
  cell counts (the chi^2 approximation is anti-conservative with ~27 frames per 3 x 3 table:
  ``p_chi2`` can fall below 0.05 under the null). The verdict reads ``p_value``.
* ``exact``: every frame evaluated under all ``K`` instructions with ``(g_t, q_t)`` held fixed:
  the largest change of the first action. For ``progal`` pi_fast has no argument for ``L``
  (``FastPolicy.forward``), so ``a`` is a function of ``(g_t, q_t)`` by construction and the
  change is exactly 0; the G-test cannot reject there, by construction, not by evidence.
* ``power``: the same test on a synthetic control at the same ``n`` and strata:
  ``a = proj + delta * sigma * z[episode, L]`` with ``z ~ N(0, 1)`` per (episode, instruction)
  and ``sigma`` the pooled within-stratum sd of ``proj``; rejection rate over replicates at
  ``alpha`` with its Wilson 95% interval (``delta = 0`` is the test's size); each replicate
  redraws ``L`` and ``z`` and runs the randomisation test with ``n_rand_power`` draws.

Verdict (``verdict``, rows of a variant): ``fails`` (the assumption is rejected) if
``p < alpha``; ``holds`` if ``p >= alpha`` and the control's power reaches 0.8 at some
``delta <= 0.5`` (``mde``: the smallest such ``delta``) and its size's Wilson interval
contains ``alpha`` or lies below it; ``inconclusive`` otherwise (no power at this ``n``).
``expected``: what the architecture predicts (``holds`` without a path from ``L`` to pi_fast,
``fails`` for ``lang_to_fast``, whose pi_fast reads ``L``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from progal.theory.estimators import codes, g_test
from progal.theory.trained import batches, r6

ALPHA = 0.05
DELTAS = (0.0, 0.02, 0.05, 0.1, 0.25, 0.5)


def same_plan_instructions(text: str, k: int, seed: int) -> list[str]:
    """``text`` and ``k - 1`` other instructions that plan to the same sub-goals (fewer if the
    generator finds none within 200 draws)."""
    from progal.envs.instructions import realise_instruction
    from progal.planning.planner import default_planner

    planner = default_planner()
    plan = planner.plan(text)
    if not plan.ok:
        return [text]
    want = [g.template for g in plan.subgoals]
    out = [text]
    rng = np.random.default_rng(seed)
    for _ in range(200):
        if len(out) == k:
            break
        for kind in ("spatial", "relational", "simple"):
            try:
                cand = realise_instruction(plan.subgoals, kind, rng)
            except ValueError:
                continue
            if cand not in out:
                again = planner.plan(cand)
                if again.ok and [g.template for g in again.subgoals] == want:
                    out.append(cand)
            break
    return out


def wilson(successes: int, total: int) -> tuple[float, float]:
    if total == 0:
        return 0.0, 1.0
    z, p = 1.96, successes / total
    den = 1 + z * z / total
    mid = (p + z * z / (2 * total)) / den
    half = z * math.sqrt(p * (1 - p) / total + z * z / (4 * total * total)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def terciles(x: np.ndarray) -> np.ndarray:
    edges = np.quantile(x, [1 / 3, 2 / 3])
    return np.searchsorted(edges, x, side="right")


def projection(a: np.ndarray) -> np.ndarray:
    """The first principal component score of rows of ``a`` (sign fixed by the largest
    loading), the scalar summary of the first action."""
    c = a - a.mean(0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    v = vt[0] * np.sign(vt[0][np.argmax(np.abs(vt[0]))])
    return c @ v


def pooled_within_sd(x: np.ndarray, strata: np.ndarray) -> float:
    res = np.empty_like(x)
    for s in np.unique(strata):
        sel = strata == s
        res[sel] = x[sel] - x[sel].mean()
    return float(np.sqrt((res**2).mean()))


def g_statistic(lang: np.ndarray, y: np.ndarray, strata: np.ndarray, k: int, m: int) -> float:
    """``G = 2 sum O log(O n_z / (O_z,l O_z,a))`` over the strata's ``k x m`` tables: the
    statistic of :func:`progal.theory.estimators.g_test`, vectorised (strata with one level
    of either variable contribute 0 here as there)."""
    n_s = int(strata.max()) + 1
    o = np.bincount((strata * k + lang) * m + y, minlength=n_s * k * m).reshape(n_s, k, m)
    o = o.astype(float)
    rows, cols = o.sum(2, keepdims=True), o.sum(1, keepdims=True)
    tot = o.sum((1, 2), keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(o > 0, o * np.log(o * tot / (rows * cols)), 0.0)
    return float(2 * terms.sum())


def randomisation_p(
    lang: np.ndarray,
    y: np.ndarray,
    strata: np.ndarray,
    k: int,
    n_rand: int,
    rng: np.random.Generator,
) -> tuple[float, float]:
    """(G, its randomisation p-value): ``L`` redrawn uniformly on ``0..k-1`` per frame."""
    m = int(y.max()) + 1
    g = g_statistic(lang, y, strata, k, m)
    exceed = sum(
        g_statistic(rng.integers(0, k, len(lang)), y, strata, k, m) >= g - 1e-9
        for _ in range(n_rand)
    )
    return g, (1 + exceed) / (1 + n_rand)


def power(
    proj: np.ndarray,
    episode: np.ndarray,
    strata: np.ndarray,
    *,
    k: int,
    deltas=DELTAS,
    replicates: int = 200,
    n_rand: int = 199,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Rejection rate of the randomisation G-test on the synthetic control, per ``delta``."""
    sigma = pooled_within_sd(proj, strata)
    ep = codes(episode)
    out = []
    for delta in deltas:
        rng = np.random.default_rng([seed, round(delta * 1000)])
        hits = 0
        for _ in range(replicates):
            lang = rng.integers(0, k, len(proj))
            z = rng.standard_normal((ep.max() + 1, k))
            y = terciles(proj + delta * sigma * z[ep, lang])
            hits += randomisation_p(lang, y, strata, k, n_rand, rng)[1] < ALPHA
        lo, hi = wilson(hits, replicates)
        out.append(
            {
                "delta": delta,
                "rejection_rate": r6(hits / replicates),
                "lo": r6(lo),
                "hi": r6(hi),
                "replicates": replicates,
            }
        )
    return out


def verdict(p: float, power_rows: list[dict[str, Any]]) -> tuple[str, float | None]:
    """(verdict, mde) by the rule in the module docstring."""
    if p < ALPHA:
        return "fails", None
    size = next(r for r in power_rows if r["delta"] == 0.0)
    mde = next(
        (r["delta"] for r in power_rows if r["delta"] > 0 and r["rejection_rate"] >= 0.8), None
    )
    if size["lo"] <= ALPHA and mde is not None and mde <= 0.5:
        return "holds", mde
    return "inconclusive", mde


@torch.no_grad()
def first_actions(
    policy: torch.nn.Module, data: dict[str, Any], language: torch.Tensor | None
) -> np.ndarray:
    """(B, 7) pi_fast's first predicted action from the frame's (g_t, q_t) and, where the
    variant reads it, ``language`` (B, 384) in place of the demo's instruction."""
    model = policy.model
    out = []
    for s, b in zip(range(0, len(data["q"]), 512), batches(data), strict=True):
        inputs, _, _ = model.fast_inputs(b)
        if inputs["language"] is not None:
            inputs["language"] = language[s : s + 512]
        out.append(model.pi_fast(**inputs)[:, 0])
    return torch.cat(out).numpy().astype(np.float64)


def design(data: dict[str, Any], k: int, seed: int) -> tuple[np.ndarray, torch.Tensor]:
    """Per frame the K same-plan instructions' embeddings (B, K, 384), and whether each
    episode found K of them (episodes with fewer reuse their first ones, cyclically)."""
    from progal.planning.encoder import encode

    episode = data["episode"].numpy()
    texts = {}
    for ep in np.unique(episode):
        i = int(np.flatnonzero(episode == ep)[0])
        text = data["instructions"][int(data["instr_id"][i])]
        found = same_plan_instructions(text, k, seed + int(ep))
        texts[int(ep)] = [found[j % len(found)] for j in range(k)], len(found)
    flat = sorted({t for ts, _ in texts.values() for t in ts})
    emb = dict(zip(flat, torch.as_tensor(np.asarray(encode(flat), np.float32)), strict=True))
    per_frame = torch.stack([torch.stack([emb[t] for t in texts[int(e)][0]]) for e in episode])
    found = np.array([texts[int(e)][1] for e in np.unique(episode)])
    return found, per_frame


def check_bottleneck(
    variant: str,
    policy: torch.nn.Module,
    data: dict[str, Any],
    *,
    k: int = 3,
    replicates: int = 200,
    n_rand: int = 999,
    n_rand_power: int = 199,
    seed: int = 0,
    expected: str = "holds",
) -> list[dict[str, Any]]:
    """The rows of one variant (module docstring)."""
    found, emb = design(data, k, seed)
    n = len(data["q"])
    rng = np.random.default_rng([seed, 7])
    lang = rng.integers(0, k, n)
    all_a = np.stack([first_actions(policy, data, emb[:, j]) for j in range(k)], 1)  # B, K, 7
    a = all_a[np.arange(n), lang]
    episode = data["episode"].numpy()
    strata = codes(episode, data["template_tokens"].numpy())
    proj = projection(a)
    y = terciles(proj)
    test = g_test(lang, y, strata)
    _, p_rand = randomisation_p(lang, y, strata, k, n_rand, np.random.default_rng([seed, 8]))
    pw = power(proj, episode, strata, k=k, replicates=replicates, n_rand=n_rand_power, seed=seed)
    v, mde = verdict(p_rand, pw)
    change = float(np.abs(all_a - all_a[:, :1]).max())
    base = {
        "variant": variant,
        "n": n,
        "K": k,
        "episodes": len(found),
        "episodes_with_K": int((found >= k).sum()),
        "strata": int(test.strata),
    }
    rows = [
        {
            **base,
            "row": "G-test",
            "statistic": r6(test.statistic),
            "dof": test.dof,
            "p_chi2": r6(test.p_value),
            "p_value": r6(p_rand),
            "n_rand": n_rand,
            "mde": mde,
            "expected": expected,
            "verdict": v,
        },
        {
            **base,
            "row": "exact",
            "max_action_change": r6(change),
            "pi_fast_reads_L": bool(policy.config.fast_gets_language),
            "verdict": "holds" if change <= 1e-6 else "fails",
        },
    ]
    rows += [{**base, "row": "power", **r} for r in pw]
    return rows


def run(
    checkpoints: dict[str, Path],
    arrays: Path,
    *,
    k: int = 3,
    replicates: int = 200,
    n_rand: int = 999,
    seed: int = 0,
) -> dict[str, Any]:
    """``progal theory bottleneck``: every variant whose checkpoint exists; the rest listed."""
    from progal.theory.trained import existing_policies, load_arrays, provenance, record

    torch.set_num_threads(1)
    data = load_arrays(arrays)
    rows = []
    loaded, used, missing = existing_policies(checkpoints)
    for name, policy in loaded:
        expected = "fails" if policy.config.fast_gets_language else "holds"
        rows += check_bottleneck(
            name,
            policy,
            data,
            k=k,
            replicates=replicates,
            n_rand=n_rand,
            seed=seed,
            expected=expected,
        )
    return record(
        "bottleneck",
        rows,
        checkpoints=used,
        missing_checkpoints=missing,
        arrays=provenance(arrays),
        n=len(data["q"]),
        seed=seed,
        alpha=ALPHA,
        L="index of K same-plan instructions, drawn uniformly per frame",
        a="pi_fast's first action, terciles of its first principal component",
        conditioner="strata (episode, s_t); (g_t, q_t) fixed per frame by design",
    )
