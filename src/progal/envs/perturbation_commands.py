"""``progal perturbations list|gallery`` and ``progal cab stats|build``."""

from __future__ import annotations

import argparse

from progal.command_registry import command, non_negative_int
from progal.config import REPO_ROOT
from progal.utils.tables import print_table

GALLERY_PATH = REPO_ROOT / "results" / "figures" / "perturbations.png"


def _configure_perturbations(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", choices=("list", "gallery"), help="list the registry or draw it")
    p.add_argument("--out", default=str(GALLERY_PATH), help="gallery PNG path")
    p.add_argument("--suite", default="object", help="suite of the gallery's episode")
    p.add_argument("--seed", type=non_negative_int, default=0, help="episode seed of the gallery")
    p.add_argument("--resolution", type=int, default=128, help="camera resolution (px)")


@command(
    "perturbations",
    "the perturbation registry: every sub-dimension and level (list), or a gallery PNG",
    _configure_perturbations,
    table=True,
)
def perturbations(args: argparse.Namespace) -> int:
    from progal.envs.perturbations import registry_rows

    if args.action == "list":
        rows = [{k: r[k] for k in ("name", "magnitude", "changes")} for r in registry_rows()]
        print_table(rows, as_json=args.json)
        return 0
    from progal.config import output_file
    from progal.envs.perturbations.gallery import render_gallery

    output_file(args.out, suffix=".png")  # before any scene is built
    path = render_gallery(args.out, args.suite, args.seed, args.resolution)
    print(path)
    return 0


def _configure_cab(p: argparse.ArgumentParser) -> None:
    from progal.envs.cab import CAB_PATH, GENERATOR_SEED

    p.add_argument("action", choices=("stats", "build"), help="print tab:cab-stats, or build")
    p.add_argument("--file", default=str(CAB_PATH), help="the benchmark file")
    p.add_argument(
        "--seed", type=non_negative_int, default=GENERATOR_SEED, help="generator seed (build)"
    )
    p.add_argument(
        "--check", action="store_true", help="build: exit 2 unless the file is bit-identical"
    )


@command(
    "cab",
    "the Custom Ambiguity Benchmark: its statistics (paper tab:cab-stats), or rebuild it",
    _configure_cab,
    table=True,
)
def cab(args: argparse.Namespace) -> int:
    from pathlib import Path

    from progal.envs.cab import build_cab, dumps, load_cab, stats
    from progal.utils.io import atomic_write_text

    if args.action == "stats":
        print_table(stats(load_cab(args.file)), as_json=args.json)
        return 0
    text = dumps(build_cab(args.seed))
    path = Path(args.file)
    if args.check:
        same = path.exists() and path.read_text() == text
        print(f"{path}: {'bit-identical to' if same else 'DIFFERS from'} seed {args.seed}")
        return 0 if same else 2
    atomic_write_text(path, text)
    print(path)
    return 0
