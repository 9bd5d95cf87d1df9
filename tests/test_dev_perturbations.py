"""The development perturbation set stays apart from the evaluation's, and the self-calibration
recovers a moved camera (issue 39, items 1 and 3).

The evaluation's perturbation generators (:mod:`progal.envs.perturbations`) are read by the
canonical run only. Perception, training, model, planning and tuning code, the development set
(:mod:`progal.evaluation.dev_perturbations`) and the calibration's evaluation must neither
import that package nor read a perturbation's parameters (``params``, ``applied``,
``schedule``, the registry). The stage modules that register commands (``COMMAND_MODULES``)
wire a named perturbation into an env for an evaluation and are not tuning code.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from progal.cli import COMMAND_MODULES

SRC = Path(__file__).resolve().parents[1] / "src"
GUARDED_PACKAGES = ("progal.perception", "progal.training", "progal.models", "progal.planning")
GUARDED_MODULES = (
    "progal.evaluation.dev_perturbations",
    "progal.evaluation.calib_eval",
    "progal.training.sweep",
    "progal.training.plateau",
)
FORBIDDEN_MODULE = "progal.envs.perturbations"
FORBIDDEN_NAMES = {"PERTURBATIONS", "make_perturbation", "resolve_hooks", "registry_rows"}
PARAMETER_ATTRIBUTES = {"params", "applied", "schedule"}


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted((SRC / "progal").rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def guarded() -> dict[str, Path]:
    """The modules the guard reads: the guarded packages (command modules aside) and modules."""
    return {
        name: path
        for name, path in _modules().items()
        if name in GUARDED_MODULES
        or (name.startswith(GUARDED_PACKAGES) and name not in COMMAND_MODULES)
    }


def _imported(tree: ast.AST, module: str) -> set[str]:
    """Every module an ``import`` anywhere in ``tree`` names (lazy imports included)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against the importing package
                pkg = module.rsplit(".", node.level)[0]
                base = f"{pkg}.{base}" if base else pkg
            out.add(base)
            out |= {f"{base}.{a.name}" for a in node.names}
    return out


def violations(name: str, source: str) -> list[str]:
    """What in one module's source breaks the guard (module docstring)."""
    tree = ast.parse(source)
    bad = [
        f"imports {m}"
        for m in sorted(_imported(tree, name))
        if m == FORBIDDEN_MODULE or m.startswith(FORBIDDEN_MODULE + ".")
    ]
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and node.id in FORBIDDEN_NAMES:
            bad.append(f"line {node.lineno}: names {node.id}")
        if (
            isinstance(node, ast.Attribute)
            and node.attr in PARAMETER_ATTRIBUTES
            and name.startswith(GUARDED_PACKAGES)
        ):
            bad.append(f"line {node.lineno}: reads .{node.attr}")
    return bad


def test_perception_training_tuning_never_import_evaluation_perturbations() -> None:
    mods = guarded()
    assert "progal.perception.self_calibration" in mods and "progal.perception.gsm" in mods
    assert "progal.evaluation.dev_perturbations" in mods
    found = {n: v for n, p in mods.items() if (v := violations(n, p.read_text()))}
    assert not found, f"the evaluation's perturbations reached: {found}"


def test_the_guard_catches_an_import_and_a_parameter_read() -> None:
    assert violations("progal.perception.x", "from progal.envs.perturbations import camera")
    assert violations("progal.perception.x", "import progal.envs.perturbations.camera as c")
    assert violations("progal.perception.x", "def f(p):\n    return p.params['azimuth_deg']")
    assert violations("progal.training.x", "from progal.envs import perturbations")
    assert not violations("progal.perception.x", "from progal.envs.hooks import IdentityHooks")


@pytest.mark.slow
def test_dev_names_parse_and_differ_from_the_evaluation() -> None:
    from progal.envs.perturbations import perturbation_names
    from progal.evaluation.dev_perturbations import (
        DevPerturbationError,
        dev_perturbation_names,
        make_dev_perturbation,
    )

    names = dev_perturbation_names()
    assert not set(names) & set(perturbation_names())
    for n in names:
        assert make_dev_perturbation(n).name == n
    with pytest.raises(DevPerturbationError):
        make_dev_perturbation("dev/camera:sideways")
    with pytest.raises(DevPerturbationError):
        make_dev_perturbation("dev/light:9")


def test_dev_camera_moves_within_its_ranges() -> None:
    from progal.evaluation.dev_perturbations import CAMERA_RANGES, DevCamera

    m = np.eye(4)
    m[:3, :3] = np.array([[-0.669, 0.0, -0.743], [0.0, -1.0, 0.0], [-0.743, 0.0, 0.669]]).T
    m[:3, :3] = np.linalg.qr(m[:3, :3])[0] * np.sign(np.linalg.det(np.linalg.qr(m[:3, :3])[0]))
    m[:3, 3] = [0.42, 0.0, 0.5]
    rng = np.random.default_rng(0)
    for _ in range(20):
        cam = DevCamera("translate")
        draw = cam.draw(rng)
        moved = cam.move(m, draw, rng)
        shift = np.linalg.norm(moved[:3, 3] - m[:3, 3])
        assert 0.5 * CAMERA_RANGES["translation_m"] - 1e-9 <= shift <= 0.1 + 1e-9
        assert np.allclose(moved[:3, :3], m[:3, :3])
        rot = DevCamera("rotate")
        moved = rot.move(m, rot.draw(rng), rng)
        ang = math.degrees(
            math.acos(np.clip((np.trace(moved[:3, :3].T @ m[:3, :3]) - 1) / 2, -1, 1))
        )
        assert 4.0 - 1e-6 <= ang <= 8.0 + 1e-6


@pytest.mark.slow
def test_self_calibration_recovers_a_moved_camera_from_synthetic_points() -> None:
    """Points on the panda_lite hand (placed by forward kinematics) and on the table, seen by
    a camera 6 cm and 5 degrees off the nominal one with a focal length x1.06: the fit
    recovers the true pose within the issue's targets, and says it used itself."""
    from progal.perception import self_calibration as sc

    base = np.eye(4)
    base[0, 3] = -0.615
    model = sc.panda_lite_model(base)
    k = np.array([[154.5, 0, 64], [0, 154.5, 64], [0, 0, 1.0]])
    nominal_ext = np.array(
        [[0.0, 1.0, 0.0, 0.0], [0.7433, 0.0, -0.6690, 0.0223], [-0.6690, 0.0, -0.7433, 0.6526]]
    )
    r_nom, t_nom = sc._cam_to_world(nominal_ext)
    r_nom = np.linalg.svd(r_nom)[0] @ np.linalg.svd(r_nom)[2]
    r_true = sc.axis_angle(np.array([0.3, 0.2, 1.0]), math.radians(5)) @ r_nom
    t_true = t_nom + np.array([0.04, -0.03, 0.03])
    f_true = 1.06
    rng = np.random.default_rng(1)
    cal = sc.SelfCalibrator(model, None, {"intrinsic_cv": k, "extrinsic_cv": nominal_ext})
    qs = [
        np.array([0.0, 0.39, 0.0, -1.96, 0.0, 2.38, 0.79, 0.04, 0.04]),
        np.array([0.3, 0.6, 0.0, -1.7, 0.0, 2.3, 1.1, 0.02, 0.02]),
    ]
    for q in qs:
        world = model.world_points(q, ["panda_hand", "panda_link7"])
        pts, link = [], []
        for li, name in enumerate(["panda_hand", "panda_link7"]):
            w = world[name][:, :3]
            cam = (w - t_true) @ r_true  # camera frame of the true camera
            front = cam[:, 2] > 0
            pts.append(cam[front][rng.choice(front.sum(), 150, replace=False)])
            link.append(np.full(150, li))
        cam = np.concatenate(pts)
        table = rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 0.0], (2000, 3))
        tcam = (table - t_true) @ r_true

        def pix(c: np.ndarray) -> np.ndarray:
            f = k[0, 0] * f_true
            return np.stack([c[:, 0] / c[:, 2] * f, c[:, 1] / c[:, 2] * f, c[:, 2]], axis=1)

        world_model = model.world_points(q, ["panda_hand", "panda_link7"])
        cal.frames.append(
            sc._Observed(
                pix(cam),
                np.concatenate(link),
                ["panda_hand", "panda_link7"],
                pix(tcam),
                world_model,
            )
        )
    est = cal.fit()
    assert est.used == "self", est.reason
    rot, trans = sc.pose_error(est.extrinsic_cv, sc._rigid_to_extrinsic(r_true, t_true))
    assert rot < 1.0 and trans < 0.015, (rot, trans)
    assert abs(est.focal_scale - f_true) < 0.02
