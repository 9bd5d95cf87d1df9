"""How much does a model's success move when its demos are rebuilt? Validation rollouts of
networks of one variant trained on different demo builds (the same seeds, expert and code;
other trajectories where the recording differed), read from ``progal rollout --out`` folders
and compared: per network and per build, successes with Wilson 95% intervals; between two
builds, the pooled difference with Newcombe's interval (statsmodels; it treats the two as
independent samples, ignoring the pairing by scene, so it is conservative) and, per seed,
the share of scenes whose outcome is the same under both builds (every network is rolled out
on the same validation scenes, so outcomes pair by scene).

Each ``--run BUILD:SEED=DIR`` names a build, a training seed and the folder of that network's
``<suite>.json`` files; each ``--demos BUILD=ROOT`` a build's demo folder, and the shards two
builds share byte for byte are recorded. The network's data key (``data`` in its
``policy.pt``) is recorded beside it, so a reader sees which demos it trained on.

Usage: python scripts/diagnostics/data_build.py OUT.json --run committed:0=DIR ...
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path


def _wilson(k: int, n: int) -> list[float]:
    from statsmodels.stats.proportion import proportion_confint

    return [float(x) for x in proportion_confint(k, n, alpha=0.05, method="wilson")]


def _network(folder: Path) -> dict:
    import torch

    from progal.config import REPO_ROOT

    suites = sorted(folder.glob("*.json"))
    suites = [p for p in suites if not p.name.endswith(".timing.json")]
    if not suites:
        raise SystemExit(f"{folder}: no <suite>.json rollout files")
    docs = [json.loads(p.read_text()) for p in suites]
    shas = {d["checkpoint_sha256"] for d in docs}
    if len(shas) != 1:
        raise SystemExit(f"{folder}: suite files of {len(shas)} different checkpoints")
    ckpt = Path(docs[0]["checkpoint"])
    ckpt = ckpt if ckpt.is_absolute() else REPO_ROOT / ckpt
    # the data key: from the suite files (rollouts record it) or the network itself; a
    # network not kept (a scratch run's) whose files predate the record leaves it None, and
    # the rollouts' checkpoint sha256 still names the network
    from progal.training.data import data_key_of

    meta = torch.load(ckpt, weights_only=False) if ckpt.exists() else {}
    data = meta.get("data")
    data = json.loads(data) if isinstance(data, str) else dict(data or {})
    keys = {d["data_key"] for d in docs if d.get("data_key")}
    if len(keys) > 1:
        raise SystemExit(f"{folder}: suite files name {len(keys)} demo builds")
    key = keys.pop() if keys else data_key_of(data)
    outcomes = {(e["suite"], e["seed"]): bool(e["success"]) for d in docs for e in d["episodes"]}
    k, n = sum(outcomes.values()), len(outcomes)
    return {
        "checkpoint_sha256": shas.pop(),
        "data_key": key,
        "recorded_demos": data.get("recorded_demos"),
        "successes": k,
        "n": n,
        "rate": k / n,
        "wilson95": _wilson(k, n),
        "per_suite": {
            p.stem: f"{d['successes']}/{d['n']}" for p, d in zip(suites, docs, strict=True)
        },
        "_outcomes": outcomes,
    }


def _shard_digests(root: Path) -> dict[str, dict[str, str]]:
    """{suite: {shard .h5 name: sha256}} of a demo folder, hashed from the files (an index
    written before shards carried a sha256 has none)."""
    from progal.utils.io import file_digest

    return {
        d.name: {p.name: file_digest(p) for p in sorted(d.glob("shard_*.h5"))}
        for d in sorted(root.iterdir())
        if (d / "index.json").exists()
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--run", action="append", required=True, help="BUILD:SEED=DIR")
    ap.add_argument("--variant", default="progal")
    ap.add_argument(
        "--demos",
        action="append",
        default=[],
        help="BUILD=ROOT: a build's demo folder (one sub-folder per suite); the shards two "
        "builds share are recorded",
    )
    args = ap.parse_args()

    from statsmodels.stats.proportion import confint_proportions_2indep

    nets = {}
    for spec in args.run:
        label, _, folder = spec.partition("=")
        build, _, seed = label.partition(":")
        nets[(build, int(seed))] = _network(Path(folder))
    scenes = {frozenset(v["_outcomes"]) for v in nets.values()}
    if len(scenes) != 1:
        raise SystemExit("the networks were not rolled out on the same validation scenes")
    builds = {}
    for build in dict.fromkeys(b for b, _ in nets):
        mine = [v for (b, _), v in nets.items() if b == build]
        k, n = sum(v["successes"] for v in mine), sum(v["n"] for v in mine)
        keys = sorted({str(v["data_key"]) for v in mine})
        builds[build] = {"seeds": len(mine), "successes": k, "n": n, "rate": k / n,
                         "wilson95": _wilson(k, n), "data_keys": keys}  # fmt: skip
    pairs = []
    for a, b in itertools.combinations(builds, 2):
        A, B = builds[a], builds[b]
        lo, hi = confint_proportions_2indep(
            B["successes"], B["n"], A["successes"], A["n"], method="newcomb"
        )
        same = {}
        for (build, seed), v in nets.items():
            if build == a and (b, seed) in nets:
                w = nets[(b, seed)]["_outcomes"]
                same[str(seed)] = sum(v["_outcomes"][s] == w[s] for s in w) / len(w)
        pairs.append({"builds": [a, b], "difference": B["rate"] - A["rate"],
                      "newcombe95": [float(lo), float(hi)],
                      "same_outcome_share_by_seed": same})  # fmt: skip
    demos = {}
    for spec in args.demos:
        build, _, root = spec.partition("=")
        demos[build] = _shard_digests(Path(root))
    shared = []
    for a, b in itertools.combinations(demos, 2):
        same = {
            suite: [h5 for h5, d in demos[a][suite].items() if demos[b].get(suite, {}).get(h5) == d]
            for suite in sorted(demos[a])
        }
        total = sum(len(v) for v in demos[a].values())
        shared.append({"builds": [a, b], "shards": total, "identical": same,
                       "identical_count": sum(len(v) for v in same.values())})  # fmt: skip
    doc = {
        "variant": args.variant,
        "demo_shards_shared": shared,
        "scenes": len(next(iter(scenes))),
        "networks": [
            {"build": b, "seed": s, **{k: v for k, v in net.items() if not k.startswith("_")}}
            for (b, s), net in nets.items()
        ],
        "builds": builds,
        "differences": pairs,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    for name, v in builds.items():
        lo, hi = v["wilson95"]
        print(f"{name}: {v['successes']}/{v['n']} = {v['rate']:.3f} [{lo:.3f}, {hi:.3f}]")
    for p in pairs:
        print(f"{p['builds'][1]} - {p['builds'][0]}: {p['difference']:+.3f} {p['newcombe95']}")


if __name__ == "__main__":
    main()
