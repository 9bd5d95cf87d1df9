"""The recorded hyperparameter sweep of the monolithic baselines (SPEC section 4).

The Base VLA and Base OFT must be fair baselines: the same demos and training budget as the
full model, "tuned until [their] nominal success is reported and reasonable". A profile's
``sweep`` section (:class:`progal.config.SweepConfig`) names values of the learning rate, the
width (``MonolithicConfig.dim``) and the gradient steps, swept one axis at a time around the
first value of each (:func:`grid`); each point trains on the sweep seed and is scored
by nominal success on *validation* scenes (:data:`progal.evaluation.rollout.VALIDATION_SEED_BASE`,
never the evaluation scenes the reported numbers come from). ``sweep-select`` picks the best
point (ties go to the fewer steps, then the lower learning rate, then the smaller width) and
writes ``best.json``; ``progal train`` applies its learning rate and width to every seed of
that variant, for the shared budget ``train.steps`` (the steps axis is diagnostic: is the
baseline still improving with more epochs?).

Layout: ``results/<profile>/sweep/<variant>/<point>/`` holds the point's checkpoint,
``train.json``, ``run.json``, the validation ``<suite>.json`` files and ``point.json``;
``results/<profile>/sweep/<variant>/best.json`` the selection with the whole table.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
from pathlib import Path

from progal.cli import command
from progal.config import ConfigError, Profile, load_profile
from progal.utils.io import atomic_write_json, read_json
from progal.utils.tables import print_table

POINT_RE = re.compile(r"^lr(?P<lr>[0-9.e+-]+)_w(?P<width>\d+)_s(?P<steps>\d+)$")


def point_name(lr: float, width: int, steps: int) -> str:
    return f"lr{lr:g}_w{width}_s{steps}"


def grid(profile: Profile) -> list[str]:
    """The sweep's point names: a one-factor-at-a-time ("star") design around the base point
    (the first value of each axis), varying one axis at a time, in a fixed order. A product
    grid of 2 x 2 x 2 would cost twice as much for the same three questions (is the baseline
    limited by its learning rate, its width, its number of epochs?)."""
    sw = profile.sweep
    steps = sw.steps or (profile.train.steps,)
    base = (sw.lr[0], sw.width[0], steps[0])
    points = [base]
    points += [(lr, base[1], base[2]) for lr in sw.lr[1:]]
    points += [(base[0], w, base[2]) for w in sw.width[1:]]
    points += [(base[0], base[1], s) for s in steps[1:]]
    return [point_name(*p) for p in points]


def parse_point(profile: Profile, name: str) -> tuple[float, int, int]:
    """(lr, width, steps) of a grid point; an error naming the grid when it is not one."""
    m = POINT_RE.match(name)
    if not m or name not in grid(profile):
        raise ConfigError(
            f"{name!r} is not a point of profile {profile.name!r}'s sweep; its points are: "
            f"{', '.join(grid(profile)) or '(none: the profile has no sweep section)'}"
        )
    return float(m["lr"]), int(m["width"]), int(m["steps"])


def sweep_dir(profile: Profile, variant: str) -> Path:
    return profile.results_dir / "sweep" / variant


def selected_setting(profile: Profile, variant: str) -> tuple[float, int]:
    """The (lr, width) the sweep selected for ``variant``; a clear error before the sweep ran."""
    path = sweep_dir(profile, variant) / "best.json"
    if not path.exists():
        raise ConfigError(
            f"profile {profile.name!r} sweeps {variant} but {path} does not exist: run the "
            f"sweep first ('./reproduce.sh --profile {profile.name}' runs it before training, "
            f"or 'progal sweep-select --variant {variant} --profile {profile.name}')"
        )
    best = read_json(path)
    return float(best["lr"]), int(best["width"])


def _configure_point(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", required=True, help="a swept baseline (base_vla or base_oft)")
    p.add_argument("--point", required=True, help="a grid point, e.g. lr0.001_w128_s3000")
    p.add_argument("--profile", default="default")


@command("sweep-point", "train one sweep point of a baseline and score it on validation scenes",
         _configure_point, table=True)  # fmt: skip
def sweep_point_cmd(args: argparse.Namespace) -> int:
    from progal.envs.episode import SUITE_NAMES
    from progal.evaluation.rollout import VALIDATION_SEED_BASE
    from progal.training.commands import rollout_suites, train_variant

    profile = load_profile(args.profile)
    if args.variant not in profile.sweep.variants:
        raise ConfigError(f"profile {profile.name!r} does not sweep {args.variant!r}")
    lr, width, steps = parse_point(profile, args.point)
    out = sweep_dir(profile, args.variant) / args.point
    seed = profile.sweep.seed
    tcfg = dataclasses.replace(profile.train, lr=lr, steps=steps,
                               warmup_steps=min(profile.train.warmup_steps, steps))  # fmt: skip
    summary = train_variant(profile, args.variant, seed, out, tcfg, dim=width)
    rows = rollout_suites(profile, args.variant, seed, out / "policy.pt", SUITE_NAMES,
                          profile.sweep.episodes_per_suite, out=out,
                          seed_base=VALIDATION_SEED_BASE)  # fmt: skip
    files = [read_json(out / f"{s}.json") for s in SUITE_NAMES]
    successes, n = sum(f["successes"] for f in files), sum(f["n"] for f in files)
    atomic_write_json(out / "point.json", {
        "variant": args.variant, "point": args.point, "lr": lr, "width": width, "steps": steps,
        "seed": seed, "batch_size": tcfg.batch_size, "samples": summary["samples"],
        "validation_successes": successes, "validation_episodes": n,
        "validation_rate": successes / n, "train_seconds": summary["train_seconds"],
        "per_suite": {s: f["successes"] for s, f in zip(SUITE_NAMES, files, strict=True)},
    })  # fmt: skip
    print_table(rows, as_json=args.json, title=f"{args.variant} {args.point}, validation scenes")
    return 0


def _configure_select(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", required=True)
    p.add_argument("--profile", default="default")


def select(points: list[dict], budget: int) -> dict:
    """The best point within ``budget`` steps (profiles refuse points over it; this guards
    hand-made files): highest validation success, ties to fewer steps, lower learning rate,
    smaller width (a fixed, documented order)."""
    eligible = [p for p in points if p["steps"] <= budget]
    if not eligible:
        raise ConfigError(f"no sweep point fits the training budget of {budget} steps")
    return max(eligible, key=lambda p: (p["validation_rate"], -p["steps"], -p["lr"], -p["width"]))


@command("sweep-select", "pick a baseline's sweep point within the shared budget (best.json)",
         _configure_select, table=True)  # fmt: skip
def sweep_select_cmd(args: argparse.Namespace) -> int:
    from progal.training.data import demo_count

    profile = load_profile(args.profile)
    root = sweep_dir(profile, args.variant)
    missing = [p for p in grid(profile) if not (root / p / "point.json").exists()]
    if missing:
        raise ConfigError(f"sweep points not run yet for {args.variant}: {', '.join(missing)}")
    points = [read_json(root / p / "point.json") for p in grid(profile)]
    best = select(points, profile.train.steps)

    def mark(p: dict) -> str:
        if p["point"] == best["point"]:
            return "yes"
        return "over budget" if p["steps"] > profile.train.steps else ""

    rows = [{"point": p["point"], "lr": p["lr"], "width": p["width"], "steps": p["steps"],
             "validation success": f"{p['validation_successes']}/{p['validation_episodes']}",
             "train s": p["train_seconds"], "selected": mark(p)} for p in points]  # fmt: skip
    atomic_write_json(root / "best.json", {
        "variant": args.variant, "point": best["point"], "lr": best["lr"],
        "width": best["width"], "budget_steps": profile.train.steps, "table": rows})  # fmt: skip
    print_table(rows, as_json=args.json, title=f"{args.variant} sweep, profile {profile.name}: "
                f"{demo_count(profile)} demos ({points[0]['samples']} frames), batch "
                f"{points[0]['batch_size']}, seed {profile.sweep.seed}, "
                f"{profile.sweep.episodes_per_suite} validation scenes per suite")  # fmt: skip
    return 0
