"""Does a CAB row depend on what its env ran before? The rows of N instructions of CAB's val
split (evenly spaced, half of each class, as ``--instructions N``) in one env, as an unbroken
``progal cab-eval`` runs them, then the rows from instruction K on again in a fresh env, as a
resumed run runs them (:func:`progal.evaluation.cab_eval.evaluate_cab`). Prints and writes,
per instruction from K on, whether the two rows are equal and the fields that differ.

Validation instructions only: the test split is read by the final evaluation alone.

Usage: python scripts/diagnostics/cab_env_history.py OUT.json --variant progal --seed 0
"""

from __future__ import annotations

import argparse
import json
import time


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--variant", default="progal")
    ap.add_argument("--seed", type=int, default=0, help="the training seed's checkpoint")
    ap.add_argument("--profile", default="default")
    ap.add_argument("--instructions", type=int, default=40)
    ap.add_argument("--fresh-from", type=int, default=20, help="K: where the fresh env starts")
    args = ap.parse_args()

    from progal.config import git_commit, load_profile
    from progal.evaluation.cab_eval import cab_items, cab_row, limited
    from progal.evaluation.eval_commands import _variant_spec
    from progal.evaluation.evaluator import build_agent
    from progal.evaluation.rollout import make_eval_env
    from progal.utils.io import atomic_write_json

    profile = load_profile(args.profile)
    spec, identity = _variant_spec(profile, args.variant, args.seed, False)
    agent = build_agent(spec)
    items = limited(cab_items("val"), args.instructions)

    def rows(sub: list) -> list[dict]:
        env = make_eval_env("object", profile.render.resolution, max_steps=profile.eval.max_steps)
        try:
            return [cab_row(env, agent, s, i, True, seed=int(s["index"])) for s, i in sub]
        finally:
            env.close()

    start = time.perf_counter()
    unbroken = rows(items)[args.fresh_from :]
    fresh = rows(items[args.fresh_from :])
    compared = [
        {
            "id": a["id"],
            "ambiguous": a["ambiguous"],
            "equal": a == b,
            "differ": {k: [a[k], b[k]] for k in a if a[k] != b[k]},
        }
        for a, b in zip(unbroken, fresh, strict=True)
    ]
    doc = {
        **identity,
        **git_commit(),
        "profile": profile.name,
        "instructions": args.instructions,
        "fresh_from": args.fresh_from,
        "equal": sum(c["equal"] for c in compared),
        "compared": len(compared),
        "rows": compared,
        "seconds": round(time.perf_counter() - start, 1),
    }
    atomic_write_json(args.out, doc)
    for c in compared:
        print(c["id"], "equal" if c["equal"] else f"differs: {c['differ']}")
    print(f"{doc['equal']} of {doc['compared']} rows equal ({doc['seconds']} s)")
    print(json.dumps({k: v for k, v in doc.items() if k != "rows"}))


if __name__ == "__main__":
    main()
