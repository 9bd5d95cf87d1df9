"""README: its "What we found" block is generated from the committed claims and is current,
it stays short, and the paths it names exist."""

from __future__ import annotations

import re

from progal.config import REPO_ROOT

README = REPO_ROOT / "README.md"


def test_what_we_found_is_generated_from_the_committed_claims() -> None:
    """``progal readme`` writes the block from results/default's claims and rollouts: README
    holds exactly what it writes now (a changed claims table, or a typed number, fails)."""
    from progal.reporting.readme import readme_block, with_block

    text = README.read_text()
    assert with_block(text, readme_block(REPO_ROOT / "results" / "default")) == text, (
        "README's 'What we found' is stale: run progal readme"
    )


def test_the_block_counts_every_claim_once() -> None:
    from progal.reporting.claims import CLAIMS, GROUPS, VERDICTS
    from progal.reporting.readme import BEGIN, END

    block = README.read_text().split(BEGIN, 1)[1].split(END, 1)[0]
    rows = [
        ln
        for ln in block.splitlines()
        if ln.startswith("| ") and ln.split(" | ")[0][2:] in VERDICTS
    ]
    total = sum(int(ln.rstrip(" |").split(" | ")[-1]) for ln in rows)
    assert total == len(CLAIMS)
    assert all(len(ln.split(" | ")) == len(GROUPS) + 2 for ln in rows)


def test_readme_is_short_and_its_links_exist() -> None:
    text = README.read_text()
    assert len(text.splitlines()) <= 210, "README is for users: the rest goes to docs/reference.md"
    for target in re.findall(r"\]\(([^)#]+)\)", text):
        if "://" not in target:
            assert (REPO_ROOT / target).exists(), f"README links to {target}, which is not there"
