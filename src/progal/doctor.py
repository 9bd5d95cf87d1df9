"""``progal doctor``: what this machine can run, and a one-line fix when it cannot render."""

from __future__ import annotations

import argparse
import os
import platform
import sys
from importlib import metadata

from progal.command_registry import command
from progal.utils.render import NoRenderDeviceError, check_render_device
from progal.utils.tables import print_table


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


def diagnose() -> tuple[list[dict[str, str | int | None]], str | None]:
    """Return (rows of name/value, the fix to apply or None when everything works)."""
    import torch

    rows = [
        {"check": "python", "value": platform.python_version()},
        {"check": "torch", "value": torch.__version__},
        {"check": "mani-skill", "value": _version("mani-skill")},
        {"check": "sapien", "value": _version("sapien")},
        {"check": "numpy", "value": _version("numpy")},
        {"check": "cpu threads", "value": os.cpu_count()},
        {"check": "torch threads", "value": torch.get_num_threads()},
        {
            "check": "cuda",
            "value": (
                f"yes: {torch.cuda.get_device_name(0)}" if torch.cuda.is_available() else "no"
            ),
        },
    ]
    fix = None
    try:
        dev = check_render_device()
        kind = "CPU (lavapipe)" if dev.kind == "cpu" else "GPU (CUDA)"
        rows.append({"check": "render device", "value": f"{kind}: {dev.name}"})
        rows.append({"check": "vulkan device", "value": dev.summary.splitlines()[0]})
    except NoRenderDeviceError as err:
        rows.append({"check": "render device", "value": "none"})
        fix = str(err)
    # the planner reads WordNet 3.0 (progal.planning.wordnet): checked here, not at first plan
    from progal.planning.wordnet import DATA_FILES, INSTALL_HINT, source_dir

    src = source_dir()
    missing = [f for f in DATA_FILES if not (src / f).is_file()]
    rows.append(
        {"check": "wordnet", "value": f"missing {missing[0]} in {src}" if missing else str(src)}
    )
    if missing:
        fix = "; ".join(x for x in (fix, f"WordNet 3.0 not found in {src}: {INSTALL_HINT}") if x)
    return rows, fix


@command("doctor", "versions, the render device SAPIEN finds, CPU threads, CUDA", table=True)
def doctor(args: argparse.Namespace) -> int:
    rows, fix = diagnose()
    print_table(rows, as_json=args.json)
    if fix:
        print(f"doctor: {fix}", file=sys.stderr)
        return 1
    return 0
