"""``progal theory CHECK``: the synthetic validations behind the paper's section 4.

* ``validate``: every MI estimator and independence test against a known truth
  (:mod:`progal.theory.validation`).
* ``infonce``: Thm. 1's bound ``log N - L_GAC <= I(S; E)`` with the optimal critic, for
  marginal and hard negatives (:mod:`progal.theory.infonce`).
"""

from __future__ import annotations

import argparse

from progal.cli import command
from progal.utils.tables import print_table

CHECKS = ("validate", "infonce")


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("check", choices=CHECKS, help="which check to run")
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic draws")
    p.add_argument(
        "--n",
        type=int,
        nargs="+",
        default=None,
        metavar="N",
        help="validate: sample sizes (default 500 2000); infonce: candidate-set sizes "
        "(default 2 4 8 16 32)",
    )
    p.add_argument("--replicates", type=int, default=30, help="validate: independent draws per row")
    p.add_argument(
        "--estimator",
        nargs="+",
        default=None,
        metavar="NAME",
        help="validate: only these estimators (plugin-mm, plugin-raw, ksg, ksg-cmi, "
        "mixed-ennemi, mixed-cmi-ennemi, g-test, permutation, and the interval-coverage "
        "rows 'plugin-mm bootstrap-ci', 'ksg half-sample-ci', 'mixed-ennemi half-sample-ci')",
    )
    p.add_argument("--trials", type=int, default=20000, help="infonce: queries per row")


@command(
    "theory",
    "synthetic checks of the MI estimators (validate) and of Thm. 1's InfoNCE bound (infonce)",
    _configure,
    table=True,
)
def theory(args: argparse.Namespace) -> int:
    if args.check == "validate":
        from progal.theory.validation import validate

        rows = validate(
            ns=args.n or (500, 2000),
            replicates=args.replicates,
            seed=args.seed,
            only=args.estimator,
        )
        print_table([r.to_json() for r in rows], as_json=args.json)
        return 0 if all(r.passes for r in rows) else 1
    from progal.theory.infonce import NS, check_bound

    rows = check_bound(ns=args.n or NS, trials=args.trials, seed=args.seed)
    print_table([r.to_json() for r in rows], as_json=args.json)
    return 0
