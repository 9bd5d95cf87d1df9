"""``progal targets``: the tables and figures, and whether each is built yet."""

from __future__ import annotations

import argparse

from progal.cli import command
from progal.config import ConfigError, load_profile
from progal.utils.tables import print_table
from progal.workflow.targets import TARGETS, get_target


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--check",
        nargs=2,
        metavar=("KIND", "ID"),
        help="exit 0 if the table/figure ID is built, else say why and exit 2",
    )


@command("targets", "list the tables and figures the workflow regenerates", _configure, table=True)
def targets(args: argparse.Namespace) -> int:
    if args.check:
        kind, target_id = args.check
        target = get_target(kind, target_id)
        print(target.notebook)
        return 0
    rows = [
        {
            "id": t.id,
            "kind": t.kind,
            "paper": t.paper_ref,
            "content": t.content,
            "built": "yes" if t.built else "not yet",
        }
        for t in TARGETS.values()
    ]
    print_table(rows, as_json=args.json)
    return 0


def _configure_profile(p: argparse.ArgumentParser) -> None:
    p.add_argument("name", help="profile name (configs/<name>.yaml) or a YAML path")
    p.add_argument("--field", help="print one top-level field only (for scripts)")


@command("profile", "validate a profile and print it resolved", _configure_profile, table=True)
def profile(args: argparse.Namespace) -> int:
    prof = load_profile(args.name)
    data = prof.to_dict()
    if args.field:
        if args.field not in data:
            raise ConfigError(f"no field {args.field!r}: fields are {', '.join(data)}")
        print(data[args.field])
        return 0
    rows = [{"key": k, "value": v} for k, v in data.items()]
    print_table(rows, as_json=args.json)
    return 0
