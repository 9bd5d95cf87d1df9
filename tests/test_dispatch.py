"""Training and evaluation hold "a policy" without asking which class it is.

What differs between the ProGAL network and the monolithic baselines is answered by the
policies (:class:`progal.models.policy.Policy`) and their configs
(:mod:`progal.models.configuration`); a stage above models/ that branches on the class instead
(``isinstance(cfg, MonolithicConfig)``, ``hasattr(policy, "logits")``) has to be taught every
new policy by hand. The scan below reads ``src/progal/training`` and ``src/progal/evaluation``
with ``ast`` and fails on such a check, unless :data:`ALLOWED` names it with its reason.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "progal"
SCANNED = ("training", "evaluation")

#: (path below src/progal, the check as ``ast.unparse`` writes it) -> why it stays. Empty:
#: every site asks the policy or its config instead.
ALLOWED: dict[tuple[str, str], str] = {}

#: Names of the objects a type check would be about: a policy, its network or its config.
POLICY_NAMES = frozenset({"policy", "net", "model", "cfg", "config", "loaded"})


def model_classes() -> frozenset[str]:
    """Every class defined in models/, and the module-level unions of them
    (``VariantConfig = ProgalConfig | MonolithicConfig``)."""
    names: set[str] = set()
    for path in sorted((SRC / "models").glob("*.py")):
        tree = ast.parse(path.read_text())
        names |= {n.name for n in ast.walk(tree) if isinstance(n, ast.ClassDef)}
        for node in tree.body:
            if isinstance(node, ast.Assign) and isinstance(node.value, ast.BinOp):
                names |= {t.id for t in node.targets if isinstance(t, ast.Name)}
    return frozenset(names)


def _terminal(node: ast.AST) -> str | None:
    """``a.b.C`` -> ``C``, ``C`` -> ``C``; else None."""
    if isinstance(node, ast.Attribute):
        return node.attr
    return node.id if isinstance(node, ast.Name) else None


def _mentions(node: ast.AST, names: frozenset[str]) -> bool:
    return any(_terminal(n) in names for n in ast.walk(node))


def type_checks(tree: ast.AST, classes: frozenset[str]) -> list[ast.AST]:
    """The nodes of ``tree`` that dispatch on a policy or config class: ``isinstance`` /
    ``issubclass`` against a class of models/, ``type(x) is/== C`` with such a class, and
    ``hasattr`` on a policy, network or config."""
    found: list[ast.AST] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.args:
            fn = node.func.id
            if fn in ("isinstance", "issubclass") and len(node.args) == 2:
                if _mentions(node.args[1], classes):
                    found.append(node)
            elif fn == "hasattr" and _terminal(node.args[0]) in POLICY_NAMES:
                found.append(node)
        elif isinstance(node, ast.Compare):
            typed = [
                n
                for n in (node.left, *node.comparators)
                if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "type"
            ]
            if typed and any(_mentions(n, classes) for n in (node.left, *node.comparators)):
                found.append(node)
    return found


def scan() -> dict[tuple[str, str], int]:
    """(path, check) -> line of every type check in the scanned packages."""
    classes = model_classes()
    out = {}
    for package in SCANNED:
        for path in sorted((SRC / package).rglob("*.py")):
            for node in type_checks(ast.parse(path.read_text()), classes):
                out[(str(path.relative_to(SRC)), ast.unparse(node))] = node.lineno
    return out


def test_the_scan_knows_the_policy_and_config_classes() -> None:
    classes = model_classes()
    assert {"ProgalConfig", "MonolithicConfig", "VariantConfig", "ProgalPolicy"} <= classes
    assert {"BaseVLA", "BaseOFT", "Policy"} <= classes


@pytest.mark.parametrize(
    "source",
    [
        "isinstance(cfg, MonolithicConfig)",
        "not isinstance(policy.config, ProgalConfig)",
        "isinstance(p, (BaseVLA, BaseOFT))",
        "isinstance(x, configuration.VariantConfig)",
        "issubclass(type(policy), ProgalPolicy)",
        "type(policy.config) is ProgalConfig",
        "hasattr(policy, 'logits')",
        "hasattr(self.policy, 'set_instructions')",
    ],
)
def test_the_scan_catches_a_reintroduced_dispatch(source: str) -> None:
    assert type_checks(ast.parse(source), model_classes())


@pytest.mark.parametrize(
    "source",
    ["isinstance(value, dict)", "isinstance(out, AgentStep)", "hasattr(u, '_episode_seed')"],
)
def test_the_scan_leaves_other_type_checks_alone(source: str) -> None:
    assert not type_checks(ast.parse(source), model_classes())


def test_training_and_evaluation_do_not_dispatch_on_the_policy_class() -> None:
    found = scan()
    new = {k: line for k, line in found.items() if k not in ALLOWED}
    assert not new, (
        "type dispatch on a policy or config class outside models/ (ask the policy, "
        "progal.models.policy.Policy, or its config instead; or add the site to ALLOWED "
        "with its reason): " + "; ".join(f"{p}:{line}: {c}" for (p, c), line in new.items())
    )
    stale = set(ALLOWED) - set(found)
    assert not stale, f"ALLOWED names checks that no longer exist: {sorted(stale)}"


def test_every_registered_policy_answers_the_interface() -> None:
    from progal.models.configuration import VARIANTS, variant_config
    from progal.models.modeling import POLICIES, make_policy
    from progal.models.policy import Policy

    assert all(issubclass(cls, Policy) for cls in POLICIES.values())
    for name in VARIANTS:
        cfg = variant_config(name)
        assert isinstance(make_policy(cfg), Policy)
        assert cfg.agent in ("progal", "monolithic")
        assert set(cfg.sweep_axes) <= {"width", "chunk", "dropout"}
        assert set(cfg.input_renames) <= set(cfg.input_keys)
