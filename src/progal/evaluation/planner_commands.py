"""``progal lexicon`` and ``progal plan-eval``: pi_slow on words nobody wrote into it.

``progal lexicon`` builds the sealed lexicon (:mod:`progal.evaluation.lexicon`) and writes it
as JSON. ``progal plan-eval`` scores the planner on one half of it (correct / refused / wrong per
slot and per instruction form), or with ``--heldout`` on the Language perturbation's word lists
and rewrites. The sealed half is read once, for the reported number: it needs ``--final``, as
the evaluation seed block does.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from progal.command_registry import command, non_negative_int
from progal.config import ConfigError
from progal.utils.tables import print_table

DEFAULT_LEXICON = Path("results/lexicon/sealed_v1.json")


def _configure_lexicon(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the tune/sealed split")
    p.add_argument("--out", type=Path, default=DEFAULT_LEXICON, help="where to write the JSON")
    p.add_argument("--force", action="store_true", help="overwrite an existing lexicon file")


@command(
    "lexicon",
    "build the sealed lexicon of fresh words (WordNet rule, seeded halves)",
    _configure_lexicon,
    table=True,
)
def lexicon(args: argparse.Namespace) -> int:
    from progal.evaluation.lexicon import build
    from progal.utils.io import atomic_write_json

    if args.out.exists() and not args.force:
        raise ConfigError(f"{args.out} exists: it may be the committed lexicon; pass --force")
    lex = build(args.seed)
    atomic_write_json(args.out, lex.to_json())
    rows = [
        {"slot": slot, "value": value, "tune": len(h["tune"]), "sealed": len(h["sealed"])}
        for slot, table in lex.words.items()
        for value, h in table.items()
    ]
    print_table(rows, as_json=args.json)
    return 0


def _configure_eval(p: argparse.ArgumentParser) -> None:
    p.add_argument("--lexicon", type=Path, default=DEFAULT_LEXICON, help="a `progal lexicon` file")
    p.add_argument("--half", choices=("tune", "sealed"), default="tune", help="which half")
    p.add_argument("--final", action="store_true", help="required to read the sealed half")
    p.add_argument("--n", type=int, default=100, help="instructions per slot and per form")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the instructions")
    p.add_argument(
        "--heldout",
        action="store_true",
        help="instead: the Language perturbation's held-out words and rewrites (n per suite)",
    )
    p.add_argument("--out", type=Path, help="also write the rows (and their provenance) here")


def load_lexicon(path: Path):
    from progal.evaluation.lexicon import SealedLexicon

    if not path.is_file():
        raise ConfigError(f"{path}: no lexicon file; build one with `progal lexicon --out {path}`")
    try:
        return SealedLexicon.from_json(json.loads(path.read_text()))
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(
            f"{path}: not a sealed lexicon ({exc}); rebuild it with `progal lexicon`"
        ) from None


@command(
    "plan-eval",
    "pi_slow's accuracy on unseen words: correct / refused / wrong per slot and form",
    _configure_eval,
    table=True,
)
def plan_eval(args: argparse.Namespace) -> int:
    from progal.config import git_commit
    from progal.evaluation.planner_eval import planner_accuracy, sealed_accuracy
    from progal.planning.planner import default_planner
    from progal.utils.io import atomic_write_json

    if args.n < 1:
        raise ConfigError(f"--n {args.n}: give at least 1 instruction per slot and form")
    planner = default_planner()
    if args.heldout:
        rows = planner_accuracy(planner.plan, args.n, args.seed)
        source = {"set": "heldout lists and rewrites"}
    else:
        if args.half == "sealed" and not args.final:
            raise ConfigError(
                "the sealed half is read once, for the reported number: tune on --half tune, "
                "then pass --half sealed --final"
            )
        lex = load_lexicon(args.lexicon)
        rows = sealed_accuracy(planner.plan, lex, args.half, args.n, args.seed)
        source = {"lexicon": str(args.lexicon), "lexicon_seed": lex.seed, "half": args.half}
    print_table(rows, as_json=args.json)
    if args.out:
        meta = {"n": args.n, "seed": args.seed, **source, **git_commit()}
        meta["planner"] = repr(planner.config)
        atomic_write_json(args.out, {"provenance": meta, "rows": rows})
    return 0
