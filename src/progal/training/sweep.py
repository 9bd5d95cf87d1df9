"""The recorded tuning of the trained variants on validation scenes: hyperparameters and budget.

Fair baselines (and a fair full model) are tuned, each on its own, on validation scenes only
(:data:`progal.seeds.VALIDATION_SEED_BASE`), never on the evaluation scenes the
reported numbers come from. A profile's ``sweep`` section (:class:`progal.config.SweepConfig`)
names the swept variants and the values of the learning rate, the width (image baselines:
``MonolithicConfig.dim``) and the action-chunk length (Base VLA: 1 is OpenVLA's own), varied
one axis at a time around the first value of each (:func:`grid`). Each point trains the sweep
seed once, to the cap (the last step count of ``curve``); its snapshots at every ``curve``
step are rolled out on the validation scenes: the point's learning curve. So every comparison
is at equal steps, and the budget is where validation success stops improving.

``sweep-select`` scores every (point, steps) and writes ``best.json``: the highest validation
success; ties go to the lower *validation loss* (the variant's own objective on expert
demonstrations of those same validation scenes, ``sweep-validation``), then to fewer steps,
the lower learning rate, the smaller width and the shorter chunk. (The loss tie-break exists
because every point of the first Base OFT sweep scored 0/20: a fixed order alone would have
picked a point that had learned nothing.) Each point records its snapshots' validation losses
(``validation_loss.json``, with the content hash of each network scored), so the selection
reads records only; a point recorded before that is scored from its snapshots, and only when
it ties at the highest success (the one place the loss decides), which a clone without the
``.pt`` files gets back with ``sweep-point --restore``. ``progal train`` then trains every seed
of the variant with the selected lr, width and chunk for the selected number of steps; a
variant that is not swept itself trains with the selection of the variant it is tuned as
(:func:`progal.models.configuration.tuned_as`): the full model's budget for its ablations, Base
OFT's lr, steps and width for its oracle-perception control.

Layout: ``results/<profile>/sweep/validation_demos/<suite>/`` the validation demos and
``results/<profile>/sweep/validation_arrays.pt`` their arrays;
``results/<profile>/sweep/<variant>/<point>/`` holds the point's checkpoint and snapshots
(``policy_s<N>.pt``), ``train.json``, ``losses.jsonl`` (the training losses every
``train.log_every`` steps), ``run.json``, the validation rollouts of each snapshot
(``s<N>/<suite>.json``), ``validation_loss.json`` and ``point.json`` (the curve);
``results/<profile>/sweep/<variant>/best.json`` the selection with the whole table. The
points' training seconds live in timing files beside them (``train.timing.json``,
``point.timing.json``, ``best.timing.json``), so every record is the same bytes for the same
seed and config.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
from pathlib import Path
from typing import NamedTuple

from progal.command_registry import command
from progal.config import ConfigError, Profile, load_profile, repo_relative
from progal.utils.io import read_json, read_record, timing_path, write_record
from progal.utils.tables import Count, print_table

POINT_RE = re.compile(
    r"^lr(?P<lr>[0-9.e+-]+)_w(?P<width>\d+)_c(?P<chunk>\d+)(?:_d(?P<dropout>[0-9.e+-]+))?$"
)


class Point(NamedTuple):
    """A sweep grid point: learning rate, width, chunk and residual dropout (the last three
    are overrides of the baselines' ``MonolithicConfig``; the full model sweeps lr only)."""

    lr: float
    width: int
    chunk: int
    dropout: float = 0.0

    @property
    def name(self) -> str:
        return point_name(*self)


def point_name(lr: float, width: int, chunk: int, dropout: float = 0.0) -> str:
    """``lr{lr}_w{width}_c{chunk}``, and ``_d{dropout}`` when the dropout is not 0 (so the
    points recorded before dropout was an axis keep their names)."""
    return f"lr{lr:g}_w{width}_c{chunk}" + (f"_d{dropout:g}" if dropout else "")


def axes(profile: Profile, variant: str) -> dict[str, tuple]:
    """The axes swept for ``variant``: lr always, and its config's ``sweep_axes`` (width and
    dropout for the baselines; chunk for Base VLA). An axis a variant does not sweep holds its
    registered value."""
    from progal.models.configuration import variant_config

    sw, cfg = profile.sweep, variant_config(variant)
    swept = cfg.sweep_axes
    return {
        "lr": sw.lr,
        "width": sw.width if "width" in swept else (cfg.width,),
        "chunk": sw.chunk if "chunk" in swept else (cfg.chunk,),
        "dropout": sw.dropout if "dropout" in swept else (getattr(cfg, "dropout", 0.0),),
    }


def curve(profile: Profile) -> tuple[int, ...]:
    """The learning curve's snapshot steps; the last is the cap."""
    return profile.sweep.curve or (profile.train.steps,)


def grid(profile: Profile, variant: str) -> list[str]:
    """The point names of ``variant``: a one-factor-at-a-time ("star") design around the
    base point (the first value of each axis), in a fixed order. A product grid would cost
    more for the same questions (is the variant limited by its learning rate, its width, its
    chunk, its regularisation?); the number of epochs is answered by every point's learning
    curve."""
    ax = axes(profile, variant)
    base = tuple(v[0] for v in ax.values())
    points = [base]
    for i, values in enumerate(ax.values()):
        points += [(*base[:i], v, *base[i + 1 :]) for v in values[1:]]
    return [point_name(*p) for p in points]


def parse_point(profile: Profile, variant: str, name: str) -> Point:
    """The :class:`Point` of a grid point's name; an error naming the grid when it is not one."""
    m = POINT_RE.match(name)
    if not m or name not in grid(profile, variant):
        raise ConfigError(
            f"{name!r} is not a point of profile {profile.name!r}'s sweep of {variant}; its "
            f"points are: {', '.join(grid(profile, variant))}"
        )
    return Point(float(m["lr"]), int(m["width"]), int(m["chunk"]), float(m["dropout"] or 0.0))


def point_overrides(variant: str, pt: Point) -> dict:
    """The config overrides of a point (baselines: width, chunk and dropout)."""
    from progal.models.configuration import variant_config

    return variant_config(variant).point_overrides(pt.width, pt.chunk, pt.dropout)


def sweep_dir(profile: Profile, variant: str) -> Path:
    return profile.results_dir / "sweep" / variant


def selection_source(variant: str, swept) -> str | None:
    """The swept variant whose ``best.json`` ``variant`` trains with: itself when swept, else
    the variant it is tuned as (:func:`progal.models.configuration.tuned_as`); None when that
    is not swept either. :func:`selected` and the workflow's ``train_policy`` input read it."""
    from progal.models.configuration import tuned_as

    source = variant if variant in swept else tuned_as(variant)
    return source if source in swept else None


def selected(profile: Profile, variant: str) -> dict | None:
    """What ``variant`` trains with: ``{"lr", "steps", "overrides"}`` from its own sweep, or,
    when it is not swept, from the sweep of the variant it is tuned as
    (:func:`progal.models.configuration.tuned_as`: the full model for its ablations, whose
    point overrides are none; Base OFT for its oracle-perception control, whose width comes
    with it); None when nothing is swept for it (then the profile's ``train`` section applies).
    A clear error when the sweep should have run and has not."""
    source = selection_source(variant, profile.sweep.variants)
    if source is None:
        return None
    path = sweep_dir(profile, source) / "best.json"
    if not path.exists():
        raise ConfigError(
            f"profile {profile.name!r} sweeps {source} but {path} does not exist: run the "
            f"sweep first ('./reproduce.sh --profile {profile.name}' runs it before training, "
            f"or 'progal sweep-select --variant {source} --profile {profile.name}')"
        )
    best = read_json(path)
    return {
        "lr": float(best["lr"]),
        "steps": int(best["steps"]),
        "overrides": point_overrides(
            variant,
            Point(
                float(best["lr"]),
                int(best["width"]),
                int(best["chunk"]),
                float(best.get("dropout", 0.0)),
            ),
        ),
        "from": repo_relative(path),
    }


def _configure_point(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", required=True, help="a swept variant (the profile's sweep)")
    p.add_argument("--point", required=True, help="a grid point, e.g. lr0.001_w128_c1")
    p.add_argument(
        "--restore",
        action="store_true",
        help="retrain a recorded point's checkpoints (not committed; sweep-select reads them) "
        "and keep them only if each is the network its recorded rollouts ran; no rollout reruns",
    )


#: What a final run copies from the sweep point it repeats (:func:`start_from_sweep`).
SWEEP_RUN_FILES = (
    "train_state.pt",
    "losses.jsonl",
    "train_state.timing.json",
    "losses.timing.jsonl",
)


def start_from_sweep(
    profile: Profile, variant: str, seed: int, steps: int, out: Path
) -> Path | None:
    """Start the final run of ``(variant, seed)`` from the sweep run it would repeat.

    The sweep trains its point at the sweep seed to the cap (:func:`learning_curve`), and
    ``progal train`` of that seed, at the selected point, for the cap's number of steps is the
    same run: the same config, data, learning-rate schedule, seed and batch order (a resumed
    run equals an unbroken one, so the snapshots change nothing; the policies are
    byte-identical, tested). Rather than spend the training again (about an hour of CPU for a
    Base OFT point), the final run directory starts from a copy of the point's
    ``train_state.pt`` and ``losses.jsonl``, and training resumes at its last step: it trains
    nothing and writes ``policy.pt`` and ``train.json`` (``resumed_from`` = the cap,
    ``started_from`` = the point). The resume still compares the config, training settings
    and data (:func:`progal.training.trainer.train`): a point trained on anything else is
    refused there, and the caller then trains from scratch.

    Returns the point directory copied from, or None when the final run is not the sweep's
    (another seed, a budget below the cap, no sweep) or ``out`` already holds a run."""
    import shutil

    if variant not in profile.sweep.variants or seed != profile.sweep.seed:
        return None
    best_path = sweep_dir(profile, variant) / "best.json"
    if not best_path.exists():
        return None
    best = read_json(best_path)
    if not (int(best["steps"]) == steps == curve(profile)[-1]) or "point" not in best:
        return None
    src = sweep_dir(profile, variant) / str(best["point"])
    if not (src / SWEEP_RUN_FILES[0]).exists():
        return None
    if any((out / name).exists() for name in (*SWEEP_RUN_FILES, "policy.pt")):
        return None
    out.mkdir(parents=True, exist_ok=True)
    for name in SWEEP_RUN_FILES:
        if (src / name).exists():
            part = out / f".{name}.part"
            shutil.copyfile(src / name, part)
            part.replace(out / name)
    return src


def discard_sweep_start(out: Path) -> None:
    """Undo :func:`start_from_sweep` (its copies refused by the resume check)."""
    for name in SWEEP_RUN_FILES:
        (out / name).unlink(missing_ok=True)


@command(
    "sweep-point",
    "train one sweep point to the cap and score its learning-curve snapshots on validation scenes",
    _configure_point,
    table=True,
    profile=True,
)
def sweep_point_cmd(args: argparse.Namespace) -> int:
    profile = load_profile(args.profile)
    if args.variant not in profile.sweep.variants:
        raise ConfigError(f"profile {profile.name!r} does not sweep {args.variant!r}")
    pt = parse_point(profile, args.variant, args.point)
    out = sweep_dir(profile, args.variant) / args.point
    if args.restore:
        rows = restore_point(profile, args.variant, pt, out)
        print_table(rows, as_json=args.json, title=f"{args.variant} {args.point}: restored")
        return 0
    rows = learning_curve(profile, args.variant, args.point, pt, out, score=True)
    print_table(
        rows,
        as_json=args.json,
        title=f"{args.variant} {args.point}, validation scenes: success % [Wilson 95%]",
    )
    return 0


def _train_point(
    profile: Profile,
    variant: str,
    pt: Point,
    out: Path,
    steps: tuple[int, ...],
    demos_fraction: float = 1.0,
    overrides: dict | None = None,
) -> dict:
    """Train a point once to the cap (``steps[-1]``) with a snapshot at every other step
    count: the training of :func:`learning_curve` and :func:`restore_point`. ``overrides``:
    config fields set on top of the point's (a diagnostic run; the sweep sets none)."""
    from progal.training.runs import train_variant

    tcfg = dataclasses.replace(
        profile.train,
        lr=pt.lr,
        steps=steps[-1],
        warmup_steps=min(profile.train.warmup_steps, steps[-1]),
    )
    return train_variant(
        profile,
        variant,
        profile.sweep.seed,
        out,
        tcfg,
        snapshots=steps[:-1],
        demos_fraction=demos_fraction,
        **{**point_overrides(variant, pt), **(overrides or {})},
    )


def restore_point(profile: Profile, variant: str, pt: Point, out: Path) -> list[dict]:
    """Retrain a recorded point's checkpoints, which are not committed (``.pt`` files are
    git-ignored) and which ``sweep-select`` scores again: the point's training is deterministic,
    so the retrained snapshots are the networks its recorded rollouts ran. Each is checked
    against the ``checkpoint_sha256`` (the content hash of config and weights) that every
    suite file of its snapshot recorded; only then are they moved into ``out``. The
    committed records (``point.json``, ``train.json``, ``losses.jsonl``, the rollouts) are
    left as they are. A mismatch is an error, and nothing is kept: then the point has to be
    rerun whole (``sweep-point`` without ``--restore``, after moving its folder away)."""
    import shutil

    from progal.errors import CheckpointError
    from progal.models.checkpoint import load_checkpoint

    steps = curve(profile)
    if not (out / "point.json").exists():
        raise ConfigError(f"{out}/point.json does not exist: there is no recorded point to restore")
    recorded = recorded_networks(out, steps)
    work = out / ".restore"  # an interrupted restore resumes there
    _train_point(profile, variant, pt, work, steps)
    rows = []
    for n in steps:
        path = snapshot_path(work, n, steps[-1])
        got = load_checkpoint(path, variant=variant)[1].get("sha256")
        rows.append({"steps": n, "recorded": recorded[n][:12], "retrained": str(got)[:12]})
        if got != recorded[n]:
            raise CheckpointError(
                f"{out}: the retrained {path.name} ({got}) is not the network its rollouts ran "
                f"({recorded[n]}): the training is not reproducible here; rerun the point whole "
                f"(move {out} away, then progal sweep-point)"
            )
    for n in steps:
        path = snapshot_path(work, n, steps[-1])
        path.replace(out / path.name)
    for name in ("train_state.pt", timing_path("train_state.pt").name):
        if (work / name).exists():
            (work / name).replace(out / name)
    shutil.rmtree(work)
    losses = score_point(profile, variant, out, steps)
    return [{**r, "kept": "yes", "validation loss": round(losses[r["steps"]], 4)} for r in rows]


def recorded_networks(out: Path, steps: tuple[int, ...]) -> dict[int, str]:
    """``{steps: checkpoint_sha256}``: the network each snapshot's validation rollouts ran, as
    every suite file of ``out/s<steps>/`` recorded it (the content hash of config and
    weights, :func:`progal.models.checkpoint.save_checkpoint`)."""
    from progal.envs.episode import SUITE_NAMES
    from progal.errors import CheckpointError

    recorded = {}
    for n in steps:
        hashes = {read_json(out / f"s{n}" / f"{s}.json")["checkpoint_sha256"] for s in SUITE_NAMES}
        if len(hashes) != 1:
            raise CheckpointError(f"{out}/s{n}: its suite files ran different checkpoints")
        recorded[n] = hashes.pop()
    return recorded


#: A point's validation losses, one per snapshot (:func:`score_point`); a record, committed.
LOSSES_FILE = "validation_loss.json"


def score_point(
    profile: Profile, variant: str, out: Path, steps: tuple[int, ...], varrays: dict | None = None
) -> dict[int, float]:
    """Score every snapshot of the point in ``out`` on the validation demos
    (:func:`validation_loss`) and record the losses in ``out/validation_loss.json``, each with
    the content hash of the network it scored and the validation arrays' source.

    ``sweep-select`` ranks the points by validation success, then by this loss; with it on
    record the selection reads records only, so a clone (which has no ``.pt`` file) reruns the
    selection without retraining a point. A snapshot that is not the network its rollouts ran
    is an error: a score must belong to the rolled-out policy."""
    from progal.errors import CheckpointError
    from progal.models.checkpoint import load_checkpoint

    varrays = variant_validation_arrays(profile, variant) if varrays is None else varrays
    ran = recorded_networks(out, steps)
    losses = {}
    for n in steps:
        policy, meta = load_checkpoint(snapshot_path(out, n, steps[-1]), variant=variant)
        if meta.get("sha256") != ran[n]:
            raise CheckpointError(
                f"{out}: the snapshot at {n} steps ({meta.get('sha256')}) is not the network "
                f"its validation rollouts ran ({ran[n]}): restore it with 'progal sweep-point "
                f"--restore' or rerun the point"
            )
        losses[n] = validation_loss(policy, varrays)
    write_record(
        out / LOSSES_FILE,
        {
            "variant": variant,
            "validation_arrays": str(varrays.get("source")),
            "curve": [
                {"steps": n, "validation_loss": losses[n], "checkpoint_sha256": ran[n]}
                for n in steps
            ],
        },
    )
    return losses


def recorded_losses(
    out: Path, steps: tuple[int, ...], source: str | None
) -> dict[int, float] | None:
    """The validation losses :func:`score_point` recorded for the point in ``out``, or None
    when there are none, or they scored other networks than its rollouts ran, or other
    validation arrays than those whose ``source`` is given (None: not checked). Then
    ``sweep-select`` needs the snapshots to score the point again."""
    path = out / LOSSES_FILE
    if not path.exists():
        return None
    rec = read_json(path)
    ran = recorded_networks(out, steps)
    rows = {int(r["steps"]): r for r in rec["curve"]}
    if set(rows) != set(steps) or any(rows[n]["checkpoint_sha256"] != ran[n] for n in steps):
        return None
    if source is not None and source != rec["validation_arrays"]:
        return None
    return {n: float(rows[n]["validation_loss"]) for n in steps}


def learning_curve(
    profile: Profile,
    variant: str,
    point: str,
    pt: Point,
    out: Path,
    steps: tuple[int, ...] | None = None,
    demos_fraction: float = 1.0,
    score: bool = False,
    overrides: dict | None = None,
) -> list[dict]:
    """Train ``variant`` once to the cap with snapshots at every ``curve`` step, roll each
    snapshot out on the validation scenes, write ``out/point.json``; return the rows.
    ``steps`` replaces the profile's curve and ``demos_fraction`` trains on a subset of the
    demo episodes (both for ``progal plateau-curve``; the sweep uses neither); ``overrides``
    sets config fields on top of the point's (:func:`_train_point`). ``score``
    (``sweep-point``) also records each snapshot's validation loss (:func:`score_point`),
    before ``point.json``, so that a finished point always has the selection's tie-break."""
    from progal.envs.episode import SUITE_NAMES
    from progal.evaluation.nominal import rollout_suites

    seed, steps = profile.sweep.seed, steps or curve(profile)
    summary = _train_point(profile, variant, pt, out, steps, demos_fraction, overrides)
    rows, results = [], []
    for n in steps:
        rows += [
            {"steps": n, **r}
            for r in rollout_suites(
                profile,
                variant,
                seed,
                snapshot_path(out, n, steps[-1]),
                SUITE_NAMES,
                profile.sweep.episodes_per_suite,
                out=out / f"s{n}",
            )
        ]  # validation scenes (rollout_suites' default split)
        files = [read_json(out / f"s{n}" / f"{s}.json") for s in SUITE_NAMES]
        successes, total = sum(f["successes"] for f in files), sum(f["n"] for f in files)
        per_suite = {s: f["successes"] for s, f in zip(SUITE_NAMES, files, strict=True)}
        results.append(
            {
                "steps": n,
                "validation_successes": successes,
                "validation_episodes": total,
                "validation_rate": successes / total,
                "per_suite": per_suite,
            }
        )
    if score:
        score_point(profile, variant, out, steps)
    write_record(  # its seconds to point.timing.json
        out / "point.json",
        {
            "variant": variant,
            "point": point,
            "lr": pt.lr,
            "width": pt.width,
            "chunk": pt.chunk,
            "dropout": pt.dropout,
            "seed": seed,
            "batch_size": summary["batch_size"],
            "samples": summary["samples"],
            "demos": summary["demos"],
            "demos_fraction": demos_fraction,
            "train_seconds": summary["train_seconds"],
            "curve": results,
        },
    )
    return rows


def ablation_point(profile: Profile) -> str:
    """The full model's point that its ablations train at: its selection, else its base."""
    best = sweep_dir(profile, "progal") / "best.json"
    if best.exists():
        return str(read_json(best)["point"])
    return grid(profile, "progal")[0]


def _configure_ablation(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", required=True, help="a variant of the full model (ProgalConfig)")
    p.add_argument("--point", help="the full model's grid point (default: its selected one)")


@command(
    "ablation-curve",
    "an ablation's own learning curve on validation scenes, at the full model's hyperparameters",
    _configure_ablation,
    table=True,
    profile=True,
)
def ablation_curve_cmd(args: argparse.Namespace) -> int:
    """Each ablation gets its budget from its own validation curve (the same snapshots as the
    full model's sweep), so that none is judged at a step count tuned for another."""
    from progal.models.configuration import SHARED_NETWORK, variant_config

    profile = load_profile(args.profile)
    if not variant_config(args.variant).of_full_model:
        raise ConfigError(f"{args.variant} is not a variant of the full model: sweep it instead")
    if args.variant in SHARED_NETWORK:
        raise ConfigError(
            f"{args.variant} trains nothing: it rolls out {SHARED_NETWORK[args.variant]}"
        )
    point = args.point or ablation_point(profile)
    pt = parse_point(profile, "progal", point)
    out = profile.results_dir / "ablations" / args.variant / point
    rows = learning_curve(profile, args.variant, point, pt, out)
    print_table(
        rows,
        as_json=args.json,
        title=f"{args.variant} at {point}, validation scenes: success % [Wilson 95%]",
    )
    return 0


def snapshot_path(out: Path, steps: int, cap: int) -> Path:
    """The policy a point had after ``steps`` steps (the final ``policy.pt`` at the cap)."""
    return out / ("policy.pt" if steps == cap else f"policy_s{steps}.pt")


#: The detector of ``validation_arrays.pt``, the arrays ``progal sweep-validation`` writes first
#: (E_t of the oracle); a variant's validation loss and held-out action fit read the arrays of
#: the detector it perceives through (:func:`variant_validation_arrays`).
SWEEP_DETECTOR = "oracle"


def validation_arrays_path(profile: Profile, detector: str = SWEEP_DETECTOR) -> Path:
    """The validation demos' arrays with E_t from ``detector``: ``validation_arrays.pt`` for
    the sweep's own (the oracle's), ``validation_arrays_<detector>.pt`` otherwise (entity
    retrieval reads those of the detector a variant perceives through)."""
    name = "validation_arrays" + ("" if detector == SWEEP_DETECTOR else f"_{detector}")
    return profile.results_dir / "sweep" / f"{name}.pt"


def validation_detector(variant: str) -> str:
    """The detector whose validation arrays ``variant`` is scored on: the one it perceives
    through (the object-token baselines and the GSM-reading variants read E_t; a score on the
    oracle's E_t would grade a learned-detector model on perception it never trained with)."""
    from progal.models.configuration import detector_of, variant_config

    return detector_of(variant_config(variant))


def variant_validation_arrays(profile: Profile, variant: str) -> dict:
    """:func:`load_validation_arrays` of the detector ``variant`` perceives through."""
    return load_validation_arrays(profile, validation_detector(variant))


def load_validation_arrays(profile: Profile, detector: str = SWEEP_DETECTOR) -> dict:
    """The cached arrays of the validation demos, or an error that names the command."""
    import torch

    vpath = validation_arrays_path(profile, detector)
    if not vpath.exists():
        flag = "" if detector == SWEEP_DETECTOR else f" --detector {detector}"
        raise ConfigError(
            f"{vpath} does not exist: run 'progal sweep-validation --profile "
            f"{profile.name}{flag}' (rule sweep_validation) first"
        )
    return torch.load(vpath, weights_only=False)


def validation_demos_dir(profile: Profile) -> Path:
    return profile.results_dir / "sweep" / "validation_demos"


def validation_camera(profile: Profile) -> dict:
    """The nominal camera calibration of the validation demos (``nominal_camera`` of every
    episode's record; the camera is fixed, and an error says so when the records disagree)."""
    import numpy as np

    metas = [
        index.parent / shard["json"]
        for index in sorted(validation_demos_dir(profile).glob("*/index.json"))
        for shard in read_json(index)["shards"]
    ]
    cams = {
        json.dumps(ep["nominal_camera"], sort_keys=True)
        for path in metas
        for ep in read_json(path)["episodes"]
    }
    if len(cams) != 1:
        raise ConfigError(
            f"the validation demos in {validation_demos_dir(profile)} hold {len(cams)} nominal "
            "cameras (one expected): run 'progal sweep-validation --profile "
            f"{profile.name}' to record them"
        )
    return {k: np.asarray(v) for k, v in json.loads(cams.pop()).items()}


def _configure_validation(p: argparse.ArgumentParser) -> None:
    from progal.perception.features import DETECTOR_KINDS

    p.add_argument(
        "--detector",
        choices=DETECTOR_KINDS,
        default=SWEEP_DETECTOR,
        help="what the arrays' GSM perceives through (oracle: the sweep's own arrays; "
        "learned: those entity retrieval reads for the variants that perceive through it)",
    )


@command(
    "sweep-validation",
    "expert demos on the sweep's validation scenes, and their arrays",
    _configure_validation,
    table=True,
    profile=True,
)
def sweep_validation_cmd(args: argparse.Namespace) -> int:
    """Record the scripted expert on exactly the validation scenes the sweep rolls out on
    (``episodes_per_suite`` seeds per suite from VALIDATION_SEED_BASE + 10,000 x sweep seed),
    without executed-action noise, and cache their training arrays (images included), their
    E_t perceived through ``--detector``: the oracle's are the held-out set of
    :func:`validation_loss`, the learned detector's those of entity retrieval. Resumes like
    ``progal demos`` (a second detector reuses the recorded demos)."""
    import torch

    from progal.envs.demos import DemoSettings, collect_demos
    from progal.envs.episode import SUITE_NAMES
    from progal.perception.dataset import build_training_arrays
    from progal.seeds import VALIDATION_SEED_BASE
    from progal.training.data import backbone_path
    from progal.training.runs import CHUNK
    from progal.utils.io import atomic_save

    profile = load_profile(args.profile)
    sw = profile.sweep
    if not sw.variants:
        raise ConfigError(f"profile {profile.name!r} has no sweep section")
    root = validation_demos_dir(profile)
    settings = DemoSettings(resolution=profile.render.resolution, noise_fraction=0.0)
    offset = VALIDATION_SEED_BASE + 10_000 * sw.seed
    rows = []
    for suite in SUITE_NAMES:
        index = collect_demos(suite, sw.episodes_per_suite, root, offset, settings)
        rows.append(
            {
                "suite": suite,
                "episodes": index["episodes"],
                "steps": index["steps"],
                "skipped": index["skipped"],
                "first seed": offset,
            }
        )
    dirs = [root / s for s in SUITE_NAMES]
    arrays = build_training_arrays(
        dirs, chunk=CHUNK, with_images=True, detector=args.detector, backbone=backbone_path(profile)
    )
    arrays["source"] = repr({"demos": [repo_relative(d) for d in dirs], "seed_offset": offset})
    out = validation_arrays_path(profile, args.detector)
    atomic_save(out, lambda p: torch.save(arrays, p))
    print_table(rows, as_json=args.json, title=f"validation demos in {repo_relative(root)}")
    return 0


def validation_loss(policy, arrays: dict, batch: int = 256) -> float:
    """The policy's own training loss (Base OFT: L1 on the chunk; Base VLA: cross-entropy on
    the 256 bins) averaged over every row of the validation demos, in eval mode."""
    import torch

    from progal.training.data import policy_inputs

    policy.eval()
    policy.prepare(arrays, fit_stats=False)  # the checkpoint's own input statistics
    data = policy_inputs(arrays, policy.config)
    n = len(data["actions"])
    total = 0.0
    with torch.no_grad():
        for i in range(0, n, batch):
            loss, _ = policy({k: v[i : i + batch] for k, v in data.items()})
            total += float(loss) * len(data["actions"][i : i + batch])
    return total / n


TABLE_COLUMNS = (
    "point",
    "lr",
    "width",
    "chunk",
    "steps",
    "validation success",
    "validation loss",
    "train s",
    "selected",
)


def recorded_row(row: dict, seconds: dict | None = None) -> dict:
    """A row of ``best.json``'s table as ``sweep-select`` prints it: the columns of
    :data:`TABLE_COLUMNS` (None where the file has none), its ``validation success`` (recorded
    as the text ``5/10``, the format every best.json has) a :class:`Count` again, and its
    ``train s`` from ``seconds`` (the point's, recorded in ``best.timing.json``; a table
    written before timings moved out carries them in its rows)."""
    out = {k: row.get(k) for k in TABLE_COLUMNS}
    if out["train s"] is None and seconds:
        out["train s"] = seconds.get(row.get("point"))
    score = out["validation success"]
    if isinstance(score, str) and score.count("/") == 1:
        successes, n = score.split("/")
        out["validation success"] = Count(int(successes), int(n))
    return out


def _configure_select(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", required=True, help="a swept variant")
    p.add_argument(
        "--show",
        action="store_true",
        help="print the recorded best.json table and write nothing (rewriting "
        "best.json makes the workflow retrain the variant's seeds)",
    )


def select(rows: list[dict], budget: int) -> dict:
    """The best (point, steps) within ``budget`` steps (profiles refuse curves over it; this
    guards hand-made files): highest validation success, ties to the lower validation loss,
    then fewer steps, lower learning rate, smaller width, shorter chunk (a fixed order).
    A row below the highest success needs no loss (None); one at it must have one."""
    eligible = [r for r in rows if r["steps"] <= budget]
    if not eligible:
        raise ConfigError(f"no sweep point fits the training budget of {budget} steps")
    top = max(r["validation_rate"] for r in eligible)
    if any(r["validation_rate"] == top and r["validation_loss"] is None for r in eligible):
        raise ConfigError("a row at the highest validation success has no validation loss")
    return max(
        eligible,
        key=lambda r: (
            r["validation_rate"],
            -(math.inf if r["validation_loss"] is None else r["validation_loss"]),
            -r["steps"],
            -r["lr"],
            -r["width"],
            -r.get("chunk", 1),
            -r.get("dropout", 0.0),
        ),
    )


@command(
    "sweep-select",
    "pick a variant's (point, steps) from its learning curves (best.json)",
    _configure_select,
    table=True,
    profile=True,
)
def sweep_select_cmd(args: argparse.Namespace) -> int:
    """Score every snapshot of every sweep point of ``--variant`` on the validation demos,
    select one (:func:`select`) and write ``best.json`` with the table; ``--show`` only
    prints the table recorded there (the workflow retrains a variant whose best.json is newer
    than its checkpoints, so a look at the table must not rewrite it)."""
    from progal.builds import one_build
    from progal.training.data import demo_count

    profile = load_profile(args.profile)
    root = sweep_dir(profile, args.variant)
    if args.show:
        path = root / "best.json"
        if not path.exists():
            raise ConfigError(
                f"{path} does not exist: run 'progal sweep-select --variant "
                f"{args.variant} --profile {profile.name}' first"
            )
        best = read_record(path)
        seconds = best.get("train_seconds", {})
        rows = [recorded_row(row, seconds) for row in best["table"]]
        print_table(
            rows,
            as_json=args.json,
            title=f"{args.variant} sweep, profile {profile.name}, recorded in "
            f"{repo_relative(path)} (cap {best['budget_steps']} steps)",
        )
        return 0
    names = grid(profile, args.variant)
    missing = [p for p in names if not (root / p / "point.json").exists()]
    if missing:
        raise ConfigError(f"sweep points not run yet for {args.variant}: {', '.join(missing)}")
    one_build(  # the points of one table trained on one demo build (progal.builds)
        {
            name: read_json(root / name / "train.json").get("data_key")
            if (root / name / "train.json").exists()
            else None
            for name in names
        },
        f"the {args.variant} sweep ({repo_relative(root)})",
    )
    steps = curve(profile)
    varrays = variant_validation_arrays(profile, args.variant)
    source = str(varrays.get("source"))
    losses = {name: recorded_losses(root / name, steps, source) for name in names}
    rows = []
    for name in names:
        point = read_record(root / name / "point.json")
        keys = ("point", "lr", "width", "chunk", "samples", "batch_size", "train_seconds")
        rows += [
            {**{k: point[k] for k in keys}, "dropout": point.get("dropout", 0.0), **c}
            for c in point["curve"]
        ]
    # the loss only breaks ties at the top: a point with a row there is scored from its
    # snapshots when it has no recorded losses; the others' losses are shown when recorded
    eligible = [r for r in rows if r["steps"] <= profile.train.steps]
    top = max((r["validation_rate"] for r in eligible), default=None)
    contenders = sorted({r["point"] for r in eligible if r["validation_rate"] == top})
    lost = [
        p
        for p in contenders
        if losses[p] is None
        and any(not snapshot_path(root / p, n, steps[-1]).exists() for n in steps)
    ]
    if lost:
        raise ConfigError(
            f"{args.variant}'s sweep points {', '.join(lost)} tie at the highest validation "
            f"success, have no recorded validation loss ({LOSSES_FILE}) and their checkpoints "
            "are missing (a clone has the points' records, not their .pt files): restore them "
            f"with 'progal sweep-point --variant {args.variant} --point POINT --restore "
            f"--profile {profile.name}' (it retrains them, checks them against the recorded "
            "rollouts and records their validation losses)"
        )
    for name in contenders:
        if losses[name] is None:  # a point recorded before its losses were: score it now
            losses[name] = score_point(profile, args.variant, root / name, steps, varrays)
    for r in rows:
        known = losses[r["point"]]
        r["validation_loss"] = None if known is None else known[int(r["steps"])]
    best = select(rows, profile.train.steps)
    table = [
        {
            "point": r["point"],
            "lr": r["lr"],
            "width": r["width"],
            "chunk": r["chunk"],
            "dropout": r["dropout"],
            "steps": r["steps"],
            "validation success": Count(r["validation_successes"], r["validation_episodes"]),
            "validation loss": None
            if r["validation_loss"] is None
            else round(r["validation_loss"], 4),
            "train s": r["train_seconds"],
            "selected": "yes" if r is best else "",
        }
        for r in rows
    ]
    recorded = [
        {
            **{k: v for k, v in t.items() if k != "train s"},
            "validation success": t["validation success"].text(),
        }
        for t in table
    ]
    write_record(  # the points' seconds to best.timing.json
        root / "best.json",
        {
            "variant": args.variant,
            "point": best["point"],
            "lr": best["lr"],
            "width": best["width"],
            "chunk": best["chunk"],
            "dropout": best["dropout"],
            "steps": best["steps"],
            "budget_steps": steps[-1],
            "table": recorded,
            "train_seconds": {r["point"]: r["train_seconds"] for r in rows},
        },
    )
    print_table(
        table,
        as_json=args.json,
        title=f"{args.variant} sweep, profile {profile.name}: "
        f"{demo_count(profile)} demos ({rows[0]['samples']} frames), batch "
        f"{rows[0]['batch_size']}, seed {profile.sweep.seed}, "
        f"{profile.sweep.episodes_per_suite} validation scenes per suite "
        f"({len(varrays['actions'])} validation demo frames)",
    )
    return 0
