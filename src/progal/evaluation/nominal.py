"""Nominal rollouts of one checkpoint, suite by suite: the rows and the result files.

``results/<profile>/rollouts/<variant>/seed<S>/<suite>.json`` holds the episodes of a nominal
rollout and its success rate with the Wilson interval; ``<suite>.timing.json`` beside it the
seconds of each episode (kept apart so that the same seed gives a byte-identical result file).

Shared by ``progal rollout`` (:mod:`progal.training.commands`) and the sweep's learning curves
(:mod:`progal.training.sweep`), which both sit above the evaluation layer this belongs to.
Heavy imports (torch, the agents, the rollout loop) stay inside :func:`rollout_suites`.
"""

from __future__ import annotations

from contextlib import nullcontext
from pathlib import Path

from progal.config import ConfigError, repo_relative
from progal.utils.io import atomic_write_json
from progal.utils.lock import folder_lock

#: The outcomes other than success that a rollout row counts.
OUTCOMES = ("grounding_fail", "grasp_fail", "planning_fail", "clarify")


def rollout_suites(
    profile,
    variant: str,
    seed: int,
    ckpt: Path,
    suites,
    episodes: int,
    out: Path | None = None,
    execute: int | None = None,
    split: str = "validation",
) -> list[dict]:
    """Nominal rollouts of checkpoint ``ckpt`` per suite: a table row per suite and the pooled
    ``all`` row (the success a :class:`~progal.evaluation.metrics.Rate`, then the count of
    each failure outcome); with ``out``, one ``<suite>.json`` each (episodes, rate, Wilson
    interval).
    ``split``: the scene seeds (:mod:`progal.seeds`); ``evaluation`` is the final
    evaluation's, and only the workflow's final rollouts ask for it."""
    import torch

    from progal.evaluation.agents import make_agent
    from progal.evaluation.metrics import wilson
    from progal.evaluation.rollout import evaluate
    from progal.models.checkpoint import load_checkpoint
    from progal.models.configuration import trained_as
    from progal.seeds import split_base
    from progal.training.data import backbone_path, data_key_of

    if episodes < 1:  # 0 episodes "succeed" at 0/0 with a NaN rate: refuse, write nothing
        raise ConfigError(f"episodes={episodes}: a rollout needs at least 1 episode per suite")
    policy, meta = load_checkpoint(ckpt, variant=trained_as(variant))
    if meta.get("seed") is not None and meta["seed"] != seed:
        raise ConfigError(
            f"checkpoint {ckpt} was trained with seed {meta['seed']}, not {seed}: its rows "
            f"would be labelled seed {seed}; pass --seed {meta['seed']} or that seed's checkpoint"
        )
    torch.set_num_threads(1)
    agent = make_agent(policy, variant, backbone=backbone_path(profile))
    # one writer per folder: two rollouts into it would interleave (progal.utils.lock)
    with folder_lock(out, "rollout folder") if out is not None else nullcontext():
        rows, total_s, total_n = [], 0, 0
        for suite in suites:
            results = evaluate(
                agent,
                suite,
                episodes,
                seed=seed,
                seed_base=split_base(split),
                final=split == "evaluation",
                resolution=profile.render.resolution,
                execute=execute,
                max_steps=profile.eval.max_steps,
            )
            rate = wilson(sum(r.success for r in results), len(results))
            total_s, total_n = total_s + rate.successes, total_n + rate.n
            outcomes = {o: sum(r.outcome == o for r in results) for o in OUTCOMES}
            rows.append({"suite": suite, "success": rate, **outcomes})
            if out is not None:  # the result (same seed -> same bytes) and, apart, its timing
                episodes_ = [r.result_dict() for r in results]
                atomic_write_json(
                    out / f"{suite}.json",
                    {
                        "variant": variant,
                        "seed": seed,
                        "checkpoint": repo_relative(ckpt),
                        "checkpoint_sha256": meta.get("sha256"),
                        "data_key": data_key_of(meta.get("data")),
                        "split": split,
                        "successes": rate.successes,
                        "n": rate.n,
                        "rate": rate.rate,
                        "wilson95": [rate.low, rate.high],
                        "episodes": episodes_,
                    },
                )
                atomic_write_json(
                    out / f"{suite}.timing.json",
                    {
                        "wall_s": [round(r.wall_s, 3) for r in results],
                        "latency_ms": [r.extra.get("latency_ms", {}) for r in results],
                    },
                )
    mean = wilson(total_s, total_n)
    pooled = {o: sum(r[o] for r in rows) for o in OUTCOMES}
    rows.append({"suite": "all", "success": mean, **pooled})
    return rows


def _is_count(x: object) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 0


def read_suite_file(path: Path, needs: tuple[str, ...] = ("successes", "n", "episodes")) -> dict:
    """A nominal rollout's ``<suite>.json``, its counts checked against each other and its
    episodes: every table that reads one (``progal nominal``, the ablation table, the
    robustness tables' nominal rows, the selective-prediction records) reads it through here,
    so that a file whose ``successes``, ``n``, ``rate`` and episodes disagree (an edit, a merge
    of two runs) is refused, naming the file, rather than pooled as written (``15/10``, a rate
    of 150%). ``needs``: the keys the reader uses (a file that lacks one is refused); every key
    present is checked against the others."""
    from progal.utils.io import CorruptResultError, read_json

    doc = read_json(path, dict)
    redo = "delete it and rerun the rollout that writes it ('progal rollout ... --out')"
    missing = [k for k in needs if k not in doc]
    if missing:
        raise CorruptResultError(f"{path} has no {', '.join(missing)}: {redo}")
    s, n = doc.get("successes"), doc.get("n")
    if ("successes" in doc or "n" in doc) and not (
        _is_count(s) and _is_count(n) and n >= 1 and s <= n
    ):
        raise CorruptResultError(
            f"{path}: successes={s!r} of n={n!r} are not counts with 0 <= successes <= n, "
            f"n >= 1: {redo}"
        )
    if "episodes" in doc:
        episodes = doc["episodes"]
        if not isinstance(episodes, list) or not all(
            isinstance(e, dict) and isinstance(e.get("success"), bool) for e in episodes
        ):
            raise CorruptResultError(
                f"{path}: episodes is not a list of episodes with success: {redo}"
            )
        won = sum(e["success"] for e in episodes)
        if n is not None and (won, len(episodes)) != (s, n):
            raise CorruptResultError(
                f"{path} says {s}/{n} but its episodes are {won}/{len(episodes)}: {redo}"
            )
    rate = doc.get("rate")
    if rate is not None and n and (not isinstance(rate, int | float) or abs(rate - s / n) > 1e-9):
        raise CorruptResultError(f"{path}: rate {rate!r} is not successes/n = {s}/{n}: {redo}")
    return doc


def pool_rollouts(root: Path, seeds) -> dict[str, dict]:
    """The pooled nominal success (``progal nominal``) of the rollout folder ``root``
    (``<variant>/``, one ``seed<S>/`` per seed of ``seeds``): per suite the successes, n, the
    Wilson interval (a :class:`~progal.evaluation.metrics.Rate`) and the per-seed counts
    (:class:`~progal.utils.tables.Count`); ``all`` also lists the scene-seed splits the
    files name.

    A table is built from one checkpoint per seed, one scene split and one demo build: a seed
    whose suite files name different checkpoints (an interrupted rollout rerun after
    retraining), a folder that mixes validation and evaluation scenes, or one whose networks
    trained on different demo builds (the suite files' ``data_key``), is refused with the fix,
    never pooled.
    """
    from progal.envs.episode import SUITE_NAMES
    from progal.evaluation.metrics import wilson
    from progal.utils.tables import Count

    files = {
        (suite, seed): read_suite_file(f, needs=("successes", "n"))
        for suite in SUITE_NAMES
        for seed in seeds
        if (f := root / f"seed{seed}" / f"{suite}.json").exists()
    }
    _refuse_mixed(root, files)
    out, total, seeds_seen, splits = {}, [0, 0], set(), set()
    for suite in SUITE_NAMES:
        found = {seed: files[suite, seed] for seed in seeds if (suite, seed) in files}
        if not found:
            continue
        seeds_seen |= set(found)
        splits |= {r.get("split", "validation") for r in found.values()}
        s = sum(r["successes"] for r in found.values())
        n = sum(r["n"] for r in found.values())
        total = [total[0] + s, total[1] + n]
        per_seed = {seed: Count(r["successes"], r["n"]) for seed, r in found.items()}
        out[suite] = {"successes": s, "n": n, "rate": wilson(s, n), "per_seed": per_seed}
    if out:
        out["all"] = {
            "successes": total[0],
            "n": total[1],
            "rate": wilson(*total),
            "seeds": sorted(seeds_seen),
            "splits": sorted(splits),
            "data_keys": sorted({f["data_key"] for f in files.values() if f.get("data_key")}),
        }
    return out


def _refuse_mixed(root: Path, files: dict[tuple[str, int], dict]) -> None:
    """A ConfigError when the suite files of one seed come from different checkpoints (path
    or content hash), or the folder's files come from different scene splits."""
    redo = "rerun every suite of it ('progal rollout' without --suite), or delete the folder"
    for seed in sorted({s for _, s in files}):
        made = {
            suite: (f.get("checkpoint"), f.get("checkpoint_sha256"))
            for (suite, s), f in files.items()
            if s == seed
        }
        paths = {p for p, _ in made.values()}
        hashes = {h for _, h in made.values() if h is not None}
        if len(paths) > 1 or len(hashes) > 1:
            which = ", ".join(
                f"{suite}: {p} ({(h or 'no hash')[:12]})" for suite, (p, h) in made.items()
            )
            raise ConfigError(
                f"{root / f'seed{seed}'} mixes the rollouts of different "
                f"checkpoints ({which}): {redo}"
            )
    keys = {f["data_key"] for f in files.values() if f.get("data_key")}
    if len(keys) > 1:  # (files written before rollouts recorded the key are not compared)
        raise ConfigError(
            f"{root} pools networks trained on different demo builds (data keys "
            f"{', '.join(sorted(keys))}): retrain every seed on one build "
            "(progal data-check) and roll them out again"
        )
    splits = {f.get("split", "validation") for f in files.values()}
    if len(splits) > 1:
        raise ConfigError(f"{root} mixes scene splits {sorted(splits)}: a table reads one; {redo}")
