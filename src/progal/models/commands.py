"""``progal variants``: every registered model variant, what it changes, the paper's row."""

from __future__ import annotations

import argparse
from typing import Any

from progal.command_registry import command
from progal.utils.tables import print_table


def variant_rows() -> list[dict[str, Any]]:
    """One row per entry of ``VARIANTS``, from the registry and ``VARIANT_INFO``."""
    from progal.models.configuration import (
        VARIANT_INFO,
        VARIANTS,
        config_diff_text,
        reference_of,
    )
    from progal.models.modeling import POLICIES

    rows = []
    for name, factory in VARIANTS.items():
        cfg = factory()
        info = VARIANT_INFO[name]
        rows.append(
            {
                "variant": name,
                "policy": POLICIES[cfg.policy].__name__,
                "against": reference_of(name),
                "config diff": config_diff_text(name),
                "changes": info.changes,
                "paper_row": info.paper_row,
            }
        )
    return rows


@command("variants", "list the model variants, what each changes and its paper row", table=True)
def variants_cmd(args: argparse.Namespace) -> int:
    print_table(variant_rows(), as_json=args.json)
    return 0
