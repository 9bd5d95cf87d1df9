"""``progal plan``: run pi_slow on an instruction, or measure its held-out accuracy."""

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
        help="instead: accuracy on N generated held-out instructions per form",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the held-out set")
    p.add_argument("--no-glosses", action="store_true", help="lexicon of training words only")


@command("plan", "pi_slow: instruction -> symbolic sub-goal templates", _configure, table=True)
def plan(args: argparse.Namespace) -> int:
    from progal.planning.heldout import heldout_accuracy
    from progal.planning.planner import Planner, PlannerConfig

    planner = Planner(PlannerConfig(use_glosses=not args.no_glosses))
    if args.heldout:
        print_table(heldout_accuracy(planner.plan, args.heldout, args.seed), as_json=args.json)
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
