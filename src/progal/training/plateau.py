"""Where a variant's validation success plateaus: against training steps beyond the stated
cap, and against the number of demonstrations.

The sweep (:mod:`progal.training.sweep`) tunes every variant *within* the profile's cap
(``train.steps``). A variant that scores nothing anywhere on its curve (the image baselines
on the default profile) leaves two explanations open: it is under-trained (the cap is too
short for it), or it is data-limited (more steps cannot help, more demos might). This
diagnostic answers both on the same validation scenes as the sweep, never the evaluation
seeds:

- ``--cap N`` trains one run (cosine schedule to N) and scores snapshots at the sweep's
  curve steps below N and at every doubling of the sweep's cap up to N
  (:func:`plateau_steps`): success against steps past the cap;
- ``--snapshots`` names the snapshot steps instead (fewer rollouts when the early part of the
  curve is on record already);
- ``--demos-fraction F`` trains on a seeded, nested subset of the demo episodes
  (:func:`progal.training.data.episode_subset`): success against demos (25 / 50 / 100%).

Its outputs are records, not selections: nothing here feeds ``sweep-select`` or ``progal
train``. If a longer run succeeds where the capped one did not, the cap is what limits the
variant, and the report must say so (or the profile's cap must grow for every variant).

Layout: ``results/<profile>/plateau/<variant>/<point>_d<percent>_cap<N>/``, as a sweep
point's folder (``point.json`` with the curve and the number of demos trained on).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from progal.command_registry import command, variant_name
from progal.config import ConfigError, Profile, load_profile
from progal.utils.tables import print_table


def plateau_steps(profile: Profile, cap: int) -> tuple[int, ...]:
    """The snapshot steps of a run to ``cap``: the sweep's curve below it, then doublings of
    the sweep's cap up to ``cap`` (which always ends the curve)."""
    from progal.training.sweep import curve

    base = curve(profile)
    steps = [s for s in base if s < cap]
    n = base[-1] * 2
    while n < cap:
        steps.append(n)
        n *= 2
    return (*steps, cap)


def plateau_dir(profile: Profile, variant: str, point: str, fraction: float, cap: int) -> Path:
    return profile.results_dir / "plateau" / variant / f"{point}_d{round(100 * fraction)}_cap{cap}"


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--variant", type=variant_name, required=True, help="a swept variant (the profile's sweep)"
    )
    p.add_argument("--point", help="a grid point (default: the selected one, else the base)")
    p.add_argument(
        "--demos-fraction",
        type=float,
        default=1.0,
        help="train on this seeded fraction of the demo episodes, in (0, 1]",
    )
    p.add_argument(
        "--cap", type=int, help="train to this many steps (default: the profile's cap, train.steps)"
    )
    p.add_argument(
        "--snapshots",
        help="comma-separated steps whose snapshots are rolled out, increasing, the last the "
        "cap (default: the sweep's curve below the cap, then doublings of its cap: "
        "plateau_steps); fewer snapshots cost fewer validation rollouts",
    )


def snapshot_steps(profile: Profile, cap: int, raw: str | None) -> tuple[int, ...]:
    """``--snapshots`` parsed and checked against ``cap``, or :func:`plateau_steps`."""
    if raw is None:
        return plateau_steps(profile, cap)
    try:
        steps = tuple(int(x) for x in raw.split(",") if x.strip())
    except ValueError:
        raise ConfigError(f"--snapshots {raw!r}: give whole step counts, e.g. 6000,8000") from None
    if not steps or list(steps) != sorted(set(steps)) or steps[0] < 1 or steps[-1] != cap:
        raise ConfigError(
            f"--snapshots {raw!r}: increasing step counts >= 1 that end with the cap ({cap})"
        )
    return steps


@command(
    "plateau-curve",
    "a swept variant's validation success against steps past the cap "
    "and against demos (a record, never a selection)",
    _configure,
    table=True,
    profile=True,
)
def plateau_curve_cmd(args: argparse.Namespace) -> int:
    from progal.training.sweep import grid, learning_curve, parse_point, sweep_dir
    from progal.utils.io import read_json

    profile = load_profile(args.profile)
    if args.variant not in profile.sweep.variants:
        swept = ", ".join(profile.sweep.variants)
        raise ConfigError(
            f"profile {profile.name!r} does not sweep {args.variant!r}: its "
            f"swept variants are {swept}"
        )
    if not 0 < args.demos_fraction <= 1:
        raise ConfigError(f"--demos-fraction {args.demos_fraction}: choose a value in (0, 1]")
    cap = args.cap or profile.train.steps
    if cap < 1:
        raise ConfigError(f"--cap {cap}: train for at least 1 step")
    best = sweep_dir(profile, args.variant) / "best.json"
    point = args.point or (
        str(read_json(best)["point"]) if best.exists() else grid(profile, args.variant)[0]
    )
    pt = parse_point(profile, args.variant, point)
    steps = snapshot_steps(profile, cap, args.snapshots)
    out = plateau_dir(profile, args.variant, point, args.demos_fraction, cap)
    rows = learning_curve(
        profile,
        args.variant,
        point,
        pt,
        out,
        steps=steps,
        demos_fraction=args.demos_fraction,
    )
    title = (
        f"{args.variant} {point}, {args.demos_fraction:.0%} of the demos, cap {cap}, "
        f"validation scenes: success % [Wilson 95%]"
    )
    print_table(rows, as_json=args.json, title=title)
    return 0
