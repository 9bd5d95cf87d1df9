"""``progal theory CHECK``: the synthetic validations behind the paper's section 4.

* ``validate``: every MI estimator and independence test against a known truth
  (:mod:`progal.theory.validation`).
* ``infonce``: Thm. 1's bound ``log N - L_GAC <= I(S; E)`` with the optimal critic, for
  marginal and hard negatives (:mod:`progal.theory.infonce`).

On trained checkpoints (validation frames; each writes ``results/default/theory/<check>.json``
with its provenance, or ``--out``):

* ``bound``: Thm. 1 with the model's own critic (:mod:`progal.theory.bound`).
* ``bottleneck``: Prop. 1's assumption ``I(L; a | g, C) = 0`` (:mod:`progal.theory.bottleneck`).
* ``lipschitz``: Prop. 2's Lipschitz grounding under camera motions, rendered
  (:mod:`progal.theory.lipschitz`).

On evaluation rows (CAB instructions, nominal rollout episodes):

* ``selective``: the risk-coverage curve of abstaining where H_t is highest, against the
  oracle and random abstention (:mod:`progal.theory.selective`); writes
  ``<results>/theory/selective.json`` and the curves as ``selective_curves.csv``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from progal.command_registry import command, non_negative_int
from progal.utils.tables import print_table

CHECKS = ("validate", "infonce", "bound", "bottleneck", "lipschitz", "selective")
TRAINED = ("bound", "bottleneck", "lipschitz")


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("check", choices=CHECKS, help="which check to run")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the synthetic draws")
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
    p.add_argument(
        "--trials",
        type=int,
        default=None,
        help="infonce: queries per row (20000); bound: negative draws per frame (20)",
    )
    p.add_argument(
        "--checkpoint",
        nargs="+",
        default=None,
        metavar="VARIANT=PATH",
        help="bound/bottleneck/lipschitz: checkpoints (default: the workflow's "
        "progal, no_gac, lang_to_fast; missing ones are listed, not run)",
    )
    p.add_argument(
        "--arrays",
        type=Path,
        default=None,
        help="bound/bottleneck: validation arrays (default: the learned detector's, "
        "progal sweep-validation --detector learned)",
    )
    p.add_argument(
        "--backbone",
        type=Path,
        default=None,
        help="lipschitz: the pretrained backbone (default: the profile's)",
    )
    p.add_argument(
        "--results",
        type=Path,
        default=None,
        help="results root whose sweep/, ablations/, checkpoints/ hold the inputs "
        "(default: results/default of this checkout)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="where the JSON goes (default: results/default/theory/<check>.json; selective: "
        "<results>/theory/selective.json)",
    )
    p.add_argument(
        "--score",
        default="entropy",
        choices=("entropy", "score", "margin"),
        help="selective: abstain where this is highest (entropy: H_t on the first frame; "
        "score: the agent's own first-frame score, CAB rows only; margin: where the "
        "attention margin is lowest, CAB rows only)",
    )
    p.add_argument(
        "--variant",
        nargs="+",
        default=["progal"],
        metavar="NAME",
        help="selective: the variants whose rows are read ('all': every one found)",
    )
    p.add_argument(
        "--boot", type=int, default=2000, help="selective: bootstrap resamples of the records"
    )
    p.add_argument(
        "--oracle-tol",
        type=float,
        default=0.01,
        help="selective: the E-AURC at or below which the score reaches the oracle",
    )
    p.add_argument(
        "--replicates-power",
        type=int,
        default=200,
        help="bottleneck: synthetic-control replicates per effect size",
    )
    p.add_argument("--scenes", type=int, default=10, help="lipschitz: validation scenes")
    p.add_argument(
        "--report-only",
        action="store_true",
        help="exit 0 whatever the verdicts (the workflow: a check that fails is a result, "
        "recorded in its file); without it a failed verdict exits 1",
    )
    p.add_argument(
        "--sub",
        default="viewpoint",
        choices=("viewpoint", "distance", "rotation", "fov"),
        help="lipschitz: the camera sub-dimension",
    )


@command(
    "theory",
    "the checks of section 4: synthetic (validate, infonce), on trained checkpoints (bound, "
    "bottleneck, lipschitz) and on evaluation rows (selective)",
    _configure,
    table=True,
)
def theory(args: argparse.Namespace) -> int:
    status = _theory(args)
    return 0 if args.report_only else status


def _theory(args: argparse.Namespace) -> int:
    if args.check == "validate":
        from progal.theory.validation import validate

        rows = validate(
            ns=args.n or (500, 2000),
            replicates=args.replicates,
            seed=args.seed,
            only=args.estimator,
        )
        print_table([r.to_json() for r in rows], as_json=args.json)
        _save(args, "validate", [r.to_json() for r in rows])
        return 0 if all(r.passes for r in rows) else 1
    if args.check in TRAINED:
        return _trained(args)
    if args.check == "selective":
        return _selective(args)
    from progal.theory.infonce import NS, check_bound

    rows = check_bound(ns=args.n or NS, trials=args.trials or 20000, seed=args.seed)
    print_table([r.to_json() for r in rows], as_json=args.json)
    _save(args, "infonce", [r.to_json() for r in rows])
    return 0


def _save(args: argparse.Namespace, check: str, rows: list[dict]) -> None:
    """With ``--out``, the synthetic check's rows and their provenance (seed, commit)."""
    if not getattr(args, "out", None):
        return
    from progal.config import git_commit
    from progal.utils.io import atomic_write_json

    atomic_write_json(args.out, {"check": check, "seed": args.seed, **git_commit(), "rows": rows})


def _checkpoints(args: argparse.Namespace, root: Path) -> dict[str, Path]:
    from progal.theory import trained

    if args.checkpoint:
        out = {}
        for item in args.checkpoint:
            name, sep, path = item.partition("=")
            if not sep:
                raise SystemExit(f"--checkpoint {item!r}: write VARIANT=PATH")
            out[name] = Path(path)
        return out
    defaults = trained.VARIANT_CHECKPOINTS
    return {k: root / v.relative_to(trained.RESULTS) for k, v in defaults.items()}


def _trained(args: argparse.Namespace) -> int:
    from progal.config import repo_relative
    from progal.theory import trained
    from progal.utils.io import atomic_write_json

    root = args.results or trained.RESULTS
    checkpoints = _checkpoints(args, root)
    arrays = args.arrays or root / trained.VALIDATION_ARRAYS.relative_to(trained.RESULTS)
    if args.check == "bound":
        from progal.theory.bound import NS, run

        doc = run(
            checkpoints, arrays, ns=tuple(args.n or NS), trials=args.trials or 20, seed=args.seed
        )
        rows = doc["rows"]
    elif args.check == "bottleneck":
        from progal.theory.bottleneck import run

        doc = run(checkpoints, arrays, replicates=args.replicates_power, seed=args.seed)
        rows = [r for r in doc["rows"] if r["row"] != "power"] + [
            r for r in doc["rows"] if r["row"] == "power"
        ]
    else:
        doc = _lipschitz(args, root, checkpoints)
        rows = doc["rows"]
    out = args.out or trained.RESULTS / "theory" / f"{args.check}.json"
    atomic_write_json(out, doc)
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        if args.check == "bottleneck":
            for kind in ("G-test", "exact", "power"):
                print_table([r for r in rows if r["row"] == kind], title=kind)
        else:
            print_table(rows)
        if args.check == "lipschitz":
            print_table([doc["summary"]], title="fit")
        for m in doc.get("missing_checkpoints", []):
            print(f"[theory {args.check}] no checkpoint for {m['variant']} at {m['path']}: skipped")
        print(f"[theory {args.check}] wrote {repo_relative(out)}")
    return (
        0 if all(r.get("verdict") != "fails" or r.get("expected") == "fails" for r in rows) else 1
    )


def _lipschitz(args: argparse.Namespace, root: Path, checkpoints: dict[str, Path]) -> dict:
    import torch

    from progal.models.checkpoint import load_checkpoint
    from progal.theory import trained
    from progal.theory.lipschitz import check_lipschitz

    torch.set_num_threads(1)
    name = "progal" if "progal" in checkpoints else next(iter(checkpoints))
    path = checkpoints[name]
    backbone = args.backbone or root / trained.BACKBONE.relative_to(trained.RESULTS)
    policy, _ = load_checkpoint(path)
    res = check_lipschitz(policy, backbone, sub=args.sub, scenes=args.scenes, seed=args.seed)
    return trained.record(
        "lipschitz",
        res.pop("rows"),
        variant=name,
        checkpoints={name: trained.provenance(path)},
        backbone=trained.provenance(backbone),
        n=len(res["scenes"]),
        seed=args.seed,
        **res,
    )


def _selective(args: argparse.Namespace) -> int:
    from progal.config import repo_relative
    from progal.theory import selective, trained
    from progal.utils.io import atomic_write_json, atomic_write_text, csv_text

    root = args.results or trained.RESULTS
    variants = None if "all" in args.variant else tuple(args.variant)
    doc = selective.run(
        root,
        variants=variants,
        score=args.score,
        n_boot=args.boot,
        seed=args.seed,
        oracle_tol=args.oracle_tol,
    )
    out = args.out or root / "theory" / "selective.json"
    atomic_write_json(out, doc)
    table = out.with_name(f"{out.stem}_curves.csv")
    atomic_write_text(table, csv_text(selective.curve_rows(doc), selective.CURVE_FIELDS))
    if args.json:
        print(json.dumps({k: v for k, v in doc.items() if k != "curves"}, indent=2))
    else:
        print_table(doc["rows"], title=f"selective prediction, score {args.score}")
        for s in doc["skipped"]:
            print(f"[theory selective] {s['records']}: {s['why']}")
        print(f"[theory selective] wrote {repo_relative(out)} and {repo_relative(table)}")
    if not doc["rows"]:
        print(f"[theory selective] no CAB rows or rollout episodes under {repo_relative(root)}")
        return 1
    return 0 if all(r["verdict"] != selective.FAILS for r in doc["rows"]) else 1
