"""``progal plan``: run pi_slow on an instruction (its accuracy: ``progal plan-eval``)."""

from __future__ import annotations

import argparse
import json

from progal.command_registry import command


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("instruction", nargs="?", help='e.g. "pick up the vermilion mug"')


@command("plan", "pi_slow: instruction -> symbolic sub-goal templates", _configure, table=True)
def plan(args: argparse.Namespace) -> int:
    from progal.planning.planner import default_planner

    planner = default_planner()
    if not args.instruction:
        print("progal plan: give an instruction (accuracy on unseen words: progal plan-eval)")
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
