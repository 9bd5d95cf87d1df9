"""The recorded hyperparameter sweep of the monolithic baselines (SPEC section 4).

The Base VLA and Base OFT must be fair baselines: the same demos and training budget as the
full model, "tuned until [their] nominal success is reported and reasonable". A profile's
``sweep`` section (:class:`progal.config.SweepConfig`) names values of the learning rate, the
width (``MonolithicConfig.dim``) and the gradient steps, swept one axis at a time around the
first value of each (:func:`grid`); each point trains on the sweep seed and is scored
by nominal success on *validation* scenes (:data:`progal.evaluation.seeds.VALIDATION_SEED_BASE`,
never the evaluation scenes the reported numbers come from). ``sweep-select`` picks the best
point and writes ``best.json``: the highest validation success; ties go to the lowest
*validation loss* (the baseline's own training objective on expert demonstrations recorded on
those same validation scenes, ``sweep-validation``), then to the fewer steps, the lower
learning rate and the smaller width. The loss tie-break was added after the default profile's
first Base OFT sweep scored 0/20 at every point: the fixed order alone would have chosen lr 3e-4,
the one point that had learned nothing at all (``progal action-fit``: R^2 <= 0.01 on every
action dimension, the gripper included), before any seed had trained on it.
``progal train`` applies its learning rate and width to every seed of
that variant, for the shared budget ``train.steps`` (the steps axis is diagnostic: is the
baseline still improving with more epochs?).

Layout: ``results/<profile>/sweep/validation_demos/<suite>/`` the validation demos and
``results/<profile>/sweep/validation_arrays.pt`` their arrays;
``results/<profile>/sweep/<variant>/<point>/`` holds the point's checkpoint,
``train.json``, ``run.json``, the validation ``<suite>.json`` files and ``point.json``;
``results/<profile>/sweep/<variant>/best.json`` the selection with the whole table.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
from pathlib import Path

from progal.cli import command
from progal.config import ConfigError, Profile, load_profile, repo_relative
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
    rows = rollout_suites(
        profile,
        args.variant,
        seed,
        out / "policy.pt",
        SUITE_NAMES,
        profile.sweep.episodes_per_suite,
        out=out,
    )  # fmt: skip (validation)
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


def validation_arrays_path(profile: Profile) -> Path:
    return profile.results_dir / "sweep" / "validation_arrays.pt"


def load_validation_arrays(profile: Profile) -> dict:
    """The cached arrays of the validation demos, or an error that names the command."""
    import torch

    vpath = validation_arrays_path(profile)
    if not vpath.exists():
        raise ConfigError(f"{vpath} does not exist: run 'progal sweep-validation --profile "
                          f"{profile.name}' (rule sweep_validation) first")  # fmt: skip
    return torch.load(vpath, weights_only=False)


def _configure_validation(p: argparse.ArgumentParser) -> None:
    p.add_argument("--profile", default="default")


@command("sweep-validation", "expert demos on the sweep's validation scenes, and their arrays",
         _configure_validation, table=True)  # fmt: skip
def sweep_validation_cmd(args: argparse.Namespace) -> int:
    """Record the scripted expert on exactly the validation scenes the sweep rolls out on
    (``episodes_per_suite`` seeds per suite from VALIDATION_SEED_BASE + 10,000 x sweep seed),
    without executed-action noise, and cache their training arrays (images included): the
    held-out set of :func:`validation_loss`. Resumes like ``progal demos``."""
    import torch

    from progal.envs.demos import DemoSettings, collect_demos
    from progal.envs.episode import SUITE_NAMES
    from progal.evaluation.seeds import VALIDATION_SEED_BASE
    from progal.perception.dataset import build_training_arrays
    from progal.training.commands import CHUNK
    from progal.training.data import backbone_path
    from progal.utils.io import atomic_save

    profile = load_profile(args.profile)
    sw = profile.sweep
    if not sw.variants:
        raise ConfigError(f"profile {profile.name!r} has no sweep section")
    root = profile.results_dir / "sweep" / "validation_demos"
    settings = DemoSettings(resolution=profile.render.resolution, noise_fraction=0.0)
    offset = VALIDATION_SEED_BASE + 10_000 * sw.seed
    rows = []
    for suite in SUITE_NAMES:
        index = collect_demos(suite, sw.episodes_per_suite, root, offset, settings)
        rows.append({"suite": suite, "episodes": index["episodes"], "steps": index["steps"],
                     "skipped": index["skipped"], "first seed": offset})  # fmt: skip
    dirs = [root / s for s in SUITE_NAMES]
    # the baselines' validation loss reads only the backbone tokens, q_t and actions of these
    # arrays; their E_t (unused by the baselines) comes from the oracle
    arrays = build_training_arrays(
        dirs, chunk=CHUNK, with_images=True, detector="oracle", backbone=backbone_path(profile)
    )  # fmt: skip (the tokens)
    arrays["source"] = repr({"demos": [repo_relative(d) for d in dirs], "seed_offset": offset})
    atomic_save(validation_arrays_path(profile), lambda p: torch.save(arrays, p))
    print_table(rows, as_json=args.json, title=f"validation demos in {repo_relative(root)}")
    return 0


def validation_loss(policy, arrays: dict, batch: int = 256) -> float:
    """The policy's own training loss (Base OFT: L1 on the chunk; Base VLA: cross-entropy on
    the 256 bins) averaged over every row of the validation demos, in eval mode."""
    import torch

    from progal.models.configuration import MonolithicConfig
    from progal.training.data import policy_inputs

    policy.eval()
    if isinstance(policy.config, MonolithicConfig):
        policy.set_instructions(arrays["instructions"])
    data = policy_inputs(arrays, policy.config)
    n = len(data["actions"])
    total = 0.0
    with torch.no_grad():
        for i in range(0, n, batch):
            loss, _ = policy({k: v[i : i + batch] for k, v in data.items()})
            total += float(loss) * len(data["actions"][i : i + batch])
    return total / n


TABLE_COLUMNS = ("point", "lr", "width", "steps", "validation success", "validation loss",
                 "train s", "selected")  # fmt: skip


def _configure_select(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", required=True)
    p.add_argument("--profile", default="default")
    p.add_argument("--show", action="store_true",
                   help="print the recorded best.json table and write nothing (rewriting "
                        "best.json makes the workflow retrain the variant's seeds)")  # fmt: skip


def select(points: list[dict], budget: int) -> dict:
    """The best point within ``budget`` steps (profiles refuse points over it; this guards
    hand-made files): highest validation success, ties to the lower validation loss, then
    fewer steps, lower learning rate, smaller width (a fixed, documented order)."""
    eligible = [p for p in points if p["steps"] <= budget]
    if not eligible:
        raise ConfigError(f"no sweep point fits the training budget of {budget} steps")
    return max(eligible, key=lambda p: (p["validation_rate"], -p["validation_loss"],
                                        -p["steps"], -p["lr"], -p["width"]))  # fmt: skip


@command("sweep-select", "pick a baseline's sweep point within the shared budget (best.json)",
         _configure_select, table=True)  # fmt: skip
def sweep_select_cmd(args: argparse.Namespace) -> int:
    """Score every sweep point of ``--variant`` on the validation demos, select one
    (:func:`select`) and write ``best.json`` with the sweep table; ``--show`` only prints
    the table recorded there (the workflow retrains a baseline whose best.json is newer than
    its checkpoints, so a look at the table must not rewrite it)."""
    from progal.training.data import demo_count

    profile = load_profile(args.profile)
    root = sweep_dir(profile, args.variant)
    if args.show:
        path = root / "best.json"
        if not path.exists():
            raise ConfigError(f"{path} does not exist: run 'progal sweep-select --variant "
                              f"{args.variant} --profile {profile.name}' first")  # fmt: skip
        best = read_json(path)
        rows = [{k: row[k] for k in TABLE_COLUMNS} for row in best["table"]]
        print_table(rows, as_json=args.json,
                    title=f"{args.variant} sweep, profile {profile.name}, recorded in "
                    f"{repo_relative(path)} (budget {best['budget_steps']} steps)")  # fmt: skip
        return 0
    missing = [p for p in grid(profile) if not (root / p / "point.json").exists()]
    if missing:
        raise ConfigError(f"sweep points not run yet for {args.variant}: {', '.join(missing)}")
    from progal.models.checkpoint import load_checkpoint

    varrays = load_validation_arrays(profile)
    points = [read_json(root / p / "point.json") for p in grid(profile)]
    for p in points:  # scored here, from each point's saved policy, for every point alike
        p["validation_loss"] = validation_loss(load_checkpoint(root / p["point"] / "policy.pt")[0],
                                               varrays)  # fmt: skip
    best = select(points, profile.train.steps)

    def mark(p: dict) -> str:
        if p["point"] == best["point"]:
            return "yes"
        return "over budget" if p["steps"] > profile.train.steps else ""

    rows = [{"point": p["point"], "lr": p["lr"], "width": p["width"], "steps": p["steps"],
             "validation success": f"{p['validation_successes']}/{p['validation_episodes']}",
             "validation loss": round(p["validation_loss"], 4),
             "train s": p["train_seconds"], "selected": mark(p)} for p in points]  # fmt: skip
    atomic_write_json(root / "best.json", {
        "variant": args.variant, "point": best["point"], "lr": best["lr"],
        "width": best["width"], "budget_steps": profile.train.steps, "table": rows})  # fmt: skip
    print_table(rows, as_json=args.json, title=f"{args.variant} sweep, profile {profile.name}: "
                f"{demo_count(profile)} demos ({points[0]['samples']} frames), batch "
                f"{points[0]['batch_size']}, seed {profile.sweep.seed}, "
                f"{profile.sweep.episodes_per_suite} validation scenes per suite "
                f"({len(varrays['actions'])} validation demo frames)")  # fmt: skip
    return 0
