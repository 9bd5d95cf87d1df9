"""``progal plan``: run pi_slow on an instruction, or measure its accuracy on unseen wording."""

from __future__ import annotations

import argparse
import json

from progal.cli import command
from progal.utils.tables import print_table


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("instruction", nargs="?", help='e.g. "pick up the crimson cup"')
    p.add_argument(
        "--heldout",
        type=int,
        metavar="N",
        help="instead: accuracy on N episodes per suite, worded with training words, held-out "
        "words and the Language perturbation's rewrites",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the evaluation episodes")


@command("plan", "pi_slow: instruction -> symbolic sub-goal templates", _configure, table=True)
def plan(args: argparse.Namespace) -> int:
    from progal.planning.heldout import planner_accuracy
    from progal.planning.planner import default_planner

    planner = default_planner()
    if args.heldout:
        print_table(planner_accuracy(planner.plan, args.heldout, args.seed), as_json=args.json)
        return 0
    if not args.instruction:
        print("progal plan: give an instruction or --heldout N")
        return 2
    result = planner.plan(args.instruction)
    out = result.to_json()
    if args.json:
        print(json.dumps(out))
    elif result.ok:
        print(json.dumps(out["subgoals"]))
    else:
        print(f"unresolved: {', '.join(out['words']) or out['reason']}")
    return 0 if result.ok else 1
