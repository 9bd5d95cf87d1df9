"""Typed run profiles (``configs/<name>.yaml``), validated on construction.

A profile is checked twice: against the JSON schema ``progal/workflow/config.schema.yaml`` (unknown
keys, types, ranges; the same schema the Snakefile validates with) and by the dataclasses'
``__post_init__`` (combinations). The dataclasses hold every default; the schema repeats them
(the Snakefile fills a profile's absent keys from the schema) and :func:`schema_disagreements`
says where the two differ, which a test keeps empty. Every results directory gets the resolved
profile and the git commit beside it (:func:`write_run_record`), so a number can be traced to
its run.

Layering: this module is on the floor (with :mod:`progal.errors` and :mod:`progal.utils`), since
every stage reads its section of a profile. Its one import from above is lazy and one-way: a
profile checks its variant names against the registry :data:`progal.models.configuration.
VARIANTS` when it is constructed, and that registry imports nothing that imports this module
(:class:`~progal.errors.ConfigError` lives in :mod:`progal.errors`, re-exported here).
"""

from __future__ import annotations

import dataclasses
import math
import os
import platform
import re
import subprocess
import sys
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from progal.errors import ConfigError
from progal.utils.io import atomic_write_json

REPO_ROOT = Path(__file__).resolve().parents[2]
CONFIG_DIR = REPO_ROOT / "configs"
#: A profile's name is a directory under results/: one path component, never ``..``.
PROFILE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


@dataclass(frozen=True)
class RenderConfig:
    resolution: int = 128


@dataclass(frozen=True)
class DemoConfig:
    episodes_per_suite: int = 4
    workers: int = 1
    noise_fraction: float = 0.5
    noise_std: float = 0.06

    def __post_init__(self) -> None:
        if not 0.0 <= self.noise_fraction <= 1.0:
            raise ConfigError(f"demos.noise_fraction={self.noise_fraction!r} is not in [0, 1]")
        if self.noise_fraction > 0 and self.noise_std == 0:
            raise ConfigError(
                f"demos.noise_fraction={self.noise_fraction!r} with noise_std=0: "
                "set noise_fraction to 0 or noise_std > 0"
            )


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation of one (variant, seed): AdamW with linear warm-up (paper, supplement).

    ``log_every``: a row of ``losses.jsonl`` (the loss terms' means over the window) every
    this many steps; it changes what is logged, never the weights.
    """

    steps: int = 10
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    grad_clip: float = 1.0
    checkpoint_every: int = 500
    log_every: int = 50

    def __post_init__(self) -> None:
        if self.steps < 1:  # zero steps would save the untrained initialisation as a policy
            raise ConfigError(f"train.steps={self.steps!r}: train for at least 1 step")
        if self.log_every < 1:
            raise ConfigError(f"train.log_every={self.log_every!r}: log every 1 step or more")
        for key in ("lr", "weight_decay", "grad_clip"):  # inf or NaN trains a network of NaNs
            value = getattr(self, key)
            if not (math.isfinite(value) and value >= 0) or (key == "lr" and value == 0):
                raise ConfigError(f"train.{key}={value!r}: give a finite number > 0")
        if self.warmup_steps > self.steps:
            object.__setattr__(self, "warmup_steps", self.steps)


@dataclass(frozen=True)
class EvalConfig:
    """The evaluation's sizes (every table cell reports its n).

    Args:
        episodes_per_cell: nominal rollouts per (variant, seed, suite).
        perturbation_episodes: rollouts per (variant, seed, sub-dimension, level), spread
            over the four suites.
        breakdown_episodes: the same for the breakdown table's four sub-dimensions.
        retrieval_frames: validation frames (queries) of the retrieval table.
        li_scenes: scenes per instruction type for Lambda.
        li_instructions: probe instructions per scene for Lambda.
        perturbation_levels: the levels (1-5) of every sub-dimension the perturbation
            benchmark rolls out; all five by default (a profile may keep fewer to fit its
            budget, and its tables then average over those levels only).
        latency_episodes: nominal validation episodes the latency table times per variant
            (FPS over 100 episodes, as the paper reports it).
        cab_instructions: CAB instructions per split (evenly spaced over the split, so both
            the unambiguous and the ambiguous halves appear); 0 = every instruction.
        max_steps: a cap on every evaluation episode's env steps; 0 = each suite's own limit
            (Long 400, the others 200: the limit the demos were recorded under), which every
            profile that reports numbers keeps. The smoke profile caps its rollouts: its
            4-step policies fail every episode, so each one ran to the limit, rendering
            each frame, and that was most of the profile's time; a capped episode is cut
            (truncated) like one that reaches the limit.
        workers: worker processes of each perturbation evaluation (``progal eval
            --workers``, the workflow rule's threads). An evaluation task is one env's
            episodes of one suite and perturbation, so its rows do not depend on it; the
            smoke profile's tiny evaluations run one each, two of them side by side, rather
            than each paying for a second worker's start-up.
    """

    episodes_per_cell: int = 2
    perturbation_episodes: int = 2
    breakdown_episodes: int = 10
    retrieval_frames: int = 1000
    li_scenes: int = 50
    li_instructions: int = 4
    perturbation_levels: tuple[int, ...] = (1, 2, 3, 4, 5)
    latency_episodes: int = 100
    cab_instructions: int = 0
    max_steps: int = 0
    workers: int = 2

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ConfigError(f"eval.workers={self.workers}: give 1 or more")
        if self.max_steps < 0:
            raise ConfigError(
                f"eval.max_steps={self.max_steps}: 0 (each suite's limit) or a positive cap"
            )
        levels = tuple(self.perturbation_levels)
        if (
            not levels
            or any(lv not in range(1, 6) for lv in levels)
            or len(set(levels)) < len(levels)
        ):
            raise ConfigError(
                f"eval.perturbation_levels={list(levels)!r}: distinct levels from 1 to 5"
            )
        object.__setattr__(self, "perturbation_levels", levels)


@dataclass(frozen=True)
class BackboneConfig:
    """The shared visual backbone's pretraining (:mod:`progal.perception.backbone`):
    architecture, labels, augmentation and optimisation.

    Args:
        channels: U-Net widths at full, 1/2 and 1/4 resolution.
        steps: gradient steps of pretraining (AdamW, warm-up then cosine).
        batch_size: random crops per step.
        crop: crop side in pixels (the network is fully convolutional: it runs on full frames).
        lr: peak learning rate.
        frame_stride: every ``frame_stride``-th stored demo frame is a training frame.
        max_frames: at most this many training frames (evenly spaced over the demos).
        centre_sigma: the centre heatmap's Gaussian width in pixels.
        min_pixels: instances with fewer visible pixels get no centre peak (too small to
            detect reliably; the detector evaluation counts them apart).
        brightness / contrast / saturation: jitter factors drawn from [1 - x, 1 + x].
        noise_std: the largest Gaussian pixel-noise sigma (on [0, 1] intensities).
        centre_weight: the weight of the centre-heatmap loss against the class loss.
        seed: initialisation, frame sampling and augmentation.
        robot_class: a ``robot`` pixel class (the robot's links, from the demos' segmentation),
            so the learned detector also finds the robot (self-calibration reads it).
        randomise: the fraction of training crops that also get the domain-randomisation
            recipe (:func:`progal.perception.backbone.randomise`: procedural textures over
            the table and floor, exposure, white balance, gamma, blur, stronger noise, RGB
            dropout, scale with consistent depth); 0 is the mild recipe alone.
    """

    channels: tuple[int, int, int] = (16, 32, 64)
    steps: int = 3000
    batch_size: int = 16
    crop: int = 64
    lr: float = 3e-3
    frame_stride: int = 4
    max_frames: int = 6000
    centre_sigma: float = 1.5
    min_pixels: int = 15
    brightness: float = 0.4
    contrast: float = 0.4
    saturation: float = 0.4
    noise_std: float = 0.03
    centre_weight: float = 1.0
    seed: int = 0
    robot_class: bool = False
    randomise: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.randomise <= 1.0:
            raise ConfigError(f"backbone.randomise={self.randomise!r}: a fraction in [0, 1]")
        if not self.centre_weight >= 0:
            raise ConfigError(f"backbone.centre_weight={self.centre_weight!r} must be >= 0")
        if len(self.channels) != 3 or min(self.channels) < 4:
            raise ConfigError(f"backbone.channels={self.channels!r}: three widths, each >= 4")
        for key in ("steps", "batch_size", "frame_stride", "max_frames", "min_pixels"):
            if getattr(self, key) < 1:
                raise ConfigError(f"backbone.{key}={getattr(self, key)!r} must be >= 1")
        if self.crop < 16 or self.crop % 4:
            raise ConfigError(f"backbone.crop={self.crop!r}: a multiple of 4, at least 16")
        for key in ("brightness", "contrast", "saturation"):
            if not 0.0 <= getattr(self, key) < 1.0:
                raise ConfigError(f"backbone.{key}={getattr(self, key)!r} must be in [0, 1)")
        if not 0.0 <= self.noise_std <= 0.5:
            raise ConfigError(f"backbone.noise_std={self.noise_std!r} must be in [0, 0.5]")
        if not self.centre_sigma > 0 or not self.lr > 0:
            raise ConfigError("backbone.centre_sigma and backbone.lr must be > 0")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class TheoryConfig:
    """The sizes of the theory checks the workflow runs (:mod:`progal.theory`; section 4 and
    the supplement), each written to ``results/<profile>/theory/<check>.json``.

    Args:
        sample_sizes: ``validate``: the sample sizes the estimators are validated at (those
            of the checks on trained models).
        replicates: ``validate``: independent draws per (estimator, data set, n).
        infonce_trials: ``infonce``: queries per row of the synthetic InfoNCE check.
        bound_trials: ``bound``: negative-set draws per validation frame.
        power_replicates: ``bottleneck``: synthetic-control replicates per effect size (the
            conditional-independence test's power).
        lipschitz_scenes: ``lipschitz``: validation scenes under each camera shift.
        boot: ``selective``: bootstrap resamples of the records.
    """

    sample_sizes: tuple[int, ...] = (500, 2000)
    replicates: int = 30
    infonce_trials: int = 20000
    bound_trials: int = 20
    power_replicates: int = 200
    lipschitz_scenes: int = 10
    boot: int = 2000

    def __post_init__(self) -> None:
        sizes = tuple(self.sample_sizes)
        if not sizes or any(int(n) < 10 for n in sizes):
            raise ConfigError(f"theory.sample_sizes={list(sizes)!r}: sizes of 10 or more")
        object.__setattr__(self, "sample_sizes", sizes)
        for name in (
            "replicates",
            "infonce_trials",
            "bound_trials",
            "power_replicates",
            "lipschitz_scenes",
            "boot",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(f"theory.{name}={getattr(self, name)!r}: give 1 or more")


@dataclass(frozen=True)
class ReportConfig:
    """What the notebooks compute from the results (:mod:`progal.reporting`), passed to each
    notebook that declares the parameter (:func:`progal.workflow.commands.notebook_parameters`).

    Args:
        boot: bootstrap replicates of each claim's interval (the claims notebook,
            :func:`progal.reporting.ours.ours_from_results`); seeded, so the same files give
            the same intervals.
    """

    boot: int = 2000

    def __post_init__(self) -> None:
        if self.boot < 1:
            raise ConfigError(f"report.boot={self.boot!r}: give 1 or more")


@dataclass(frozen=True)
class SweepConfig:
    """The recorded tuning of the trained variants on validation scenes: hyperparameters and
    the training budget (:mod:`progal.training.sweep`).

    Points vary one axis at a time around the first value of each axis (a "star" design,
    :func:`progal.training.sweep.grid`): ``lr`` for every swept variant, ``width`` (the
    baselines' ``MonolithicConfig.dim``) for the image baselines, ``chunk`` (the action-chunk
    length; OpenVLA's own is 1) for Base VLA only, ``dropout`` (the baselines' residual dropout)
    for both baselines. Each point trains ``seed`` once to the cap
    ``curve[-1]`` (<= ``train.steps``) and its snapshot at every step count in ``curve`` is
    rolled out on ``episodes_per_suite`` *validation* scenes per suite: a learning curve, so
    points are compared at equal steps and the budget is where validation success stops
    improving. The selected (point, steps) trains every seed of that variant. Ablations of the
    full model that are not swept themselves train for the full model's selected budget (they
    differ from it in exactly what their names say). An empty ``curve`` means
    ``(train.steps,)``.
    """

    variants: tuple[str, ...] = ()
    seed: int = 0
    lr: tuple[float, ...] = (1e-3,)
    width: tuple[int, ...] = (128,)
    chunk: tuple[int, ...] = (1,)
    dropout: tuple[float, ...] = (0.0,)
    curve: tuple[int, ...] = ()
    episodes_per_suite: int = 5

    def __post_init__(self) -> None:
        from progal.models.configuration import VARIANTS, trained_as

        for v in self.variants:
            if v not in VARIANTS or trained_as(v) != v:
                raise ConfigError(
                    f"sweep.variants: {v!r} is not a variant that trains its own network "
                    f"(registered: {', '.join(VARIANTS)})"
                )
        if list(self.curve) != sorted(set(self.curve)):
            raise ConfigError(f"sweep.curve={list(self.curve)!r}: increasing step counts")
        if any(not 0.0 <= d < 1.0 for d in self.dropout):
            raise ConfigError(f"sweep.dropout={list(self.dropout)!r}: rates in [0, 1)")


#: Where results go instead of results/ (a path inside the repository, relative to it):
#: ``./reproduce.sh`` sets it to ``runs`` on a profile whose results are committed, so that a
#: reproduction never writes over them (``progal agreement`` then compares the two).
RESULTS_ROOT_ENV = "PROGAL_RESULTS_ROOT"


def results_root() -> Path:
    """``results/``, or ``$PROGAL_RESULTS_ROOT`` (relative to the repository, inside it)."""
    raw = os.environ.get(RESULTS_ROOT_ENV, "").strip()
    if not raw:
        return REPO_ROOT / "results"
    rel = Path(raw)
    if rel.is_absolute() or ".." in rel.parts or not rel.parts:
        raise ConfigError(
            f"{RESULTS_ROOT_ENV}={raw!r}: give a folder inside the repository, relative to it "
            f"(e.g. runs), with no '..'"
        )
    return REPO_ROOT / rel


@dataclass(frozen=True)
class Profile:
    """The sizes of one run of the whole pipeline (a profile: smoke, default or paper)."""

    name: str
    seeds: tuple[int, ...]
    cores: int
    device: str
    description: str = ""
    variants: tuple[str, ...] = ("progal",)
    render: RenderConfig = field(default_factory=RenderConfig)
    demos: DemoConfig = field(default_factory=DemoConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    sweep: SweepConfig = field(default_factory=SweepConfig)
    backbone: BackboneConfig = field(default_factory=BackboneConfig)
    theory: TheoryConfig = field(default_factory=TheoryConfig)
    report: ReportConfig = field(default_factory=ReportConfig)

    def __post_init__(self) -> None:
        from progal.models.configuration import VARIANTS

        if not isinstance(self.name, str) or not PROFILE_NAME.fullmatch(self.name):
            raise ConfigError(
                f"profile name {self.name!r} is not a plain name: results go to "
                f"results/<name>/, so use letters, digits, '_', '-' and '.' only, starting "
                f"with a letter or digit (no '/', no '..')"
            )
        unknown = [v for v in self.variants if v not in VARIANTS]
        if unknown:
            raise ConfigError(f"unknown variant(s) {unknown}: registered are {', '.join(VARIANTS)}")
        absent = [v for v in self.sweep.variants if v not in self.variants]
        if absent:
            raise ConfigError(f"sweep.variants {absent} are not in the profile's variants")
        over = [s for s in self.sweep.curve if s > self.train.steps]
        if over:
            raise ConfigError(
                f"sweep.curve {over} exceeds train.steps={self.train.steps}, the stated cap: "
                f"a variant is tuned within it, never beyond"
            )
        if self.train.batch_size > 4096:
            raise ConfigError(f"train.batch_size={self.train.batch_size} is larger than 4096")

    @property
    def results_dir(self) -> Path:
        """``<results root>/<name>``: ``results/`` (the committed results), or the run
        directory ``./reproduce.sh`` chooses (:func:`results_root`)."""
        return results_root() / self.name

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@cache
def profile_schema() -> dict[str, Any]:
    text = resources.files("progal.workflow").joinpath("config.schema.yaml").read_text()
    import yaml

    return yaml.safe_load(text)


@cache
def _jsonschema() -> Any:
    """``jsonschema``, imported without its optional IRI ``format`` checker.

    That checker's package (``rfc3987_syntax``) builds a parser grammar when it is imported,
    about 1 s of every command that reads a profile, for a ``format`` this schema never uses
    (nor is a format checker ever passed). Blocked for this import only: later imports of the
    package elsewhere in the process still work.
    """
    blocked = "rfc3987_syntax" not in sys.modules
    if blocked:
        sys.modules["rfc3987_syntax"] = None  # type: ignore[assignment]  # import -> ImportError
    try:
        import jsonschema
    finally:
        if blocked and sys.modules.get("rfc3987_syntax", 0) is None:
            del sys.modules["rfc3987_syntax"]
    return jsonschema


def schema_disagreements(schema: dict[str, Any] | None = None) -> list[str]:
    """Where the profile schema and the dataclasses disagree; empty when they agree.

    The dataclasses are the source of truth for every default: the schema repeats them
    because the Snakefile's ``validate`` fills a profile's absent keys from the schema's
    ``default``s, so its rules read the same values as the Python commands. Walked from
    :class:`Profile` down (``schema`` defaults to the committed one), one line for each:

    * a key in the schema's ``properties`` that is no field, or a field with no key;
    * a field without a default that is not ``required`` (or the other way round);
    * a field with a default whose schema ``default`` is absent or differs (compared as
      JSON, so ``1`` for ``1.0`` or ``"1e-3"`` for ``0.001`` counts);
    * a section (a dataclass field) whose ``default`` is not ``{}``: its own keys'
      defaults fill it, as :class:`Profile` fills an absent section.
    """
    import json

    schema = profile_schema() if schema is None else schema
    problems: list[str] = []

    def walk(cls: type, node: dict[str, Any], where: str) -> None:
        props = node.get("properties", {})
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for key in sorted(props.keys() - fields.keys()):
            problems.append(f"{where}{key}: in the schema, not a field of {cls.__name__}")
        for key in sorted(fields.keys() - props.keys()):
            problems.append(f"{where}{key}: a field of {cls.__name__}, not in the schema")
        required = {
            name
            for name, f in fields.items()
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        }
        if set(node.get("required", [])) != required:
            problems.append(
                f"{where or '(top level)'}: schema requires {sorted(node.get('required', []))}, "
                f"{cls.__name__} has no default for {sorted(required)}"
            )
        for name in sorted(fields.keys() & props.keys()):
            f, sub, path = fields[name], props[name], f"{where}{name}"
            if name in required:
                if "default" in sub:
                    problems.append(f"{path}: a schema default for a required field")
                continue
            value = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
            if dataclasses.is_dataclass(value):
                if sub.get("default") != {}:
                    problems.append(
                        f"{path}: schema default {json.dumps(sub.get('default'))}, a "
                        "section's is {} (its keys' defaults fill it)"
                    )
                walk(type(value), sub, f"{path}.")
                continue
            expected = json.dumps(list(value) if isinstance(value, tuple) else value)
            if "default" not in sub:
                problems.append(f"{path}: no schema default ({cls.__name__} has {expected})")
            elif json.dumps(sub["default"]) != expected:
                problems.append(
                    f"{path}: schema default {json.dumps(sub['default'])}, "
                    f"{cls.__name__} has {expected}"
                )

    walk(Profile, schema, "")
    return problems


def read_profile_yaml(path: Path) -> Any:
    """The YAML document of a profile file, read strictly: a folder, a file that is not UTF-8
    text, invalid YAML or a key given twice in one mapping (YAML keeps the last copy silently)
    is a :class:`ConfigError` naming the file."""
    import yaml

    class StrictLoader(yaml.SafeLoader):
        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            seen: set[Any] = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                if key in seen:
                    raise ConfigError(
                        f"{path}: key {key!r} is given twice (line {key_node.start_mark.line + 1}"
                        f"): YAML would keep the last one silently; keep one"
                    )
                seen.add(key)
            return super().construct_mapping(node, deep=deep)

    if not path.is_file():
        raise ConfigError(f"{path} is not a file: give the path of a profile's YAML file")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"{path} is not UTF-8 text ({err.reason} at byte {err.start}): save it as UTF-8"
        ) from err
    except OSError as err:
        raise ConfigError(f"{path} cannot be read ({err.strerror}): give a readable file") from err
    try:
        return yaml.load(text, Loader=StrictLoader)  # a SafeLoader
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {' '.join(str(err).split())}") from err


def _non_finite(data: Any, where: str = "") -> str | None:
    """The dotted key of the first infinite or NaN number in ``data``, or None. JSON Schema's
    bounds let ``.inf`` through (it exceeds any exclusive minimum) and YAML's ``.nan``
    compares false, so a learning rate of ``.inf`` trained a network of NaNs and exited 0."""
    if isinstance(data, float) and not math.isfinite(data):
        return where or "(top level)"
    items = (
        data.items()
        if isinstance(data, dict)
        else enumerate(data)
        if isinstance(data, list)
        else ()
    )
    for key, value in items:
        found = _non_finite(value, f"{where}.{key}" if where else str(key))
        if found:
            return found
    return None


def validate_profile_dict(data: Any, source: str = "<profile>") -> None:
    """Raise :class:`ConfigError` naming the first bad key, with the valid ones."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: a profile is a mapping of keys, got {type(data).__name__}")
    bad = _non_finite(data)
    if bad is not None:
        raise ConfigError(f"{source}: {bad}: not a finite number: give a finite value")
    validator = _jsonschema().Draft202012Validator(profile_schema())
    errors = sorted(validator.iter_errors(data), key=lambda e: list(e.absolute_path))
    if not errors:
        return
    err = errors[0]
    where = ".".join(str(p) for p in err.absolute_path) or "(top level)"
    schema = err.schema if isinstance(err.schema, dict) else {}
    hint = ""
    if err.validator == "additionalProperties":
        hint = f" Valid keys here: {', '.join(sorted(schema.get('properties', {})))}."
    elif where == "name" and err.validator == "pattern":
        hint = " Results go to results/<name>/: give a plain name (letters, digits, _ - .)."
    raise ConfigError(f"{source}: {where}: {err.message}.{hint}")


def profile_from_dict(data: dict[str, Any], source: str = "<profile>") -> Profile:
    import dacite

    validate_profile_dict(data, source)
    try:
        return dacite.from_dict(Profile, data, config=dacite.Config(strict=True, cast=[tuple]))
    except dacite.DaciteError as err:
        raise ConfigError(f"{source}: {err}") from err


def available_profiles() -> list[str]:
    return sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))


def load_profile(name_or_path: str | Path) -> Profile:
    """Load ``configs/<name>.yaml`` or a YAML file path; raise a clear error when it is wrong."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.exists():
        raise ConfigError(
            f"unknown profile {str(name_or_path)!r}: choose one of "
            f"{', '.join(available_profiles())} or give the path of a YAML file"
        )
    data = read_profile_yaml(path)
    profile = profile_from_dict(data, source=str(path))
    committed = CONFIG_DIR / f"{profile.name}.yaml"
    if committed.exists() and path.resolve() != committed.resolve():
        # a copied profile that kept its name would write into (and mix with) the
        # committed profile's results tree, results/<name>/
        raise ConfigError(
            f"{path}: name {profile.name!r} is the name of the committed profile "
            f"{repo_relative(committed)}, whose results are results/{profile.name}/: give this "
            f"file its own name (name: my-{profile.name}) or pass --profile {profile.name}"
        )
    return profile


#: Set (``./reproduce.sh --update-committed`` does) to let a run write over committed results.
UPDATE_COMMITTED_ENV = "PROGAL_UPDATE_COMMITTED"


def committed_files(path: str | Path) -> list[str]:
    """The files git tracks at or under ``path`` (none outside this checkout, or without git)."""
    try:
        done = subprocess.run(
            ["git", "ls-files", "--", str(Path(path).resolve())],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired):
        return []
    return done.stdout.split() if done.returncode == 0 else []


def _refuse_committed(path: Path, flag: str) -> None:
    if os.environ.get(UPDATE_COMMITTED_ENV):
        return
    tracked = committed_files(path)
    if tracked:
        more = f" and {len(tracked) - 1} more" if len(tracked) > 1 else ""
        raise ConfigError(
            f"{flag} {path} holds committed results ({tracked[0]}{more}): write your run "
            f"elsewhere (runs/<name>/ or a profile of its own name), or set "
            f"{UPDATE_COMMITTED_ENV}=1 (./reproduce.sh --update-committed) to write over them"
        )


def output_folder(path: str | Path, flag: str = "--out", *, committed: bool = False) -> Path:
    """``path`` as a folder a command may write into, checked before any work: not an existing
    file (which used to fail only once the work was done, with a traceback), not a folder of
    committed results (which a run used to overwrite) unless ``committed`` (the command's own
    default place) or :data:`UPDATE_COMMITTED_ENV`."""
    path = Path(path)
    for above in (path, *path.parents):
        if above.exists() and not above.is_dir():
            raise ConfigError(
                f"{flag} {path}: {above} is a file, not a folder: give a folder (made if absent)"
            )
    if not committed:
        _refuse_committed(path, flag)
    return path


def output_file(path: str | Path, flag: str = "--out", suffix: str | None = None) -> Path:
    """``path`` as a file a command may write, checked before any work: not a folder, not
    under a file, with ``suffix`` when one is required (a file's own command rewrites it)."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{flag} {path} is a folder: give the path of a file to write")
    if suffix is not None and path.suffix.lower() != suffix:
        raise ConfigError(f"{flag} {path}: give a path ending in {suffix}")
    output_folder(path.parent, flag, committed=True)
    return path


def repo_relative(path: str | Path) -> str:
    """``path`` relative to the repository when it lies inside it (results carry no machine
    paths), else as given. Judged on the path as named (made absolute, ``..`` folded, symlinks
    kept) before the resolved one, so a results folder that is a symlink into a cache outside
    the checkout is still named by its place in the repository."""
    named = Path(os.path.abspath(path))
    for p in (named, Path(path).resolve()):
        if p.is_relative_to(REPO_ROOT):
            return str(p.relative_to(REPO_ROOT))
    return str(path)


def git_commit() -> dict[str, Any]:
    """The commit the code ran at, and whether the tree had uncommitted changes."""

    def run(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=REPO_ROOT, capture_output=True, text=True, check=False
        ).stdout.strip()

    commit = run("rev-parse", "HEAD") or "unknown"
    dirty = bool(run("status", "--porcelain", "--untracked-files=no"))
    return {"commit": commit, "dirty": dirty}


def write_run_record(out_dir: str | Path, config: Any, **extra: Any) -> Path:
    """Write ``run.json`` beside a result: the resolved config, the commit, the machine.

    Kept apart from the results file itself, so that the same seed and config give a
    byte-identical results file while the record says when and where it was made. When the
    tree had uncommitted changes, their patch (``git diff HEAD``) is written beside it as
    ``run.diff`` and its SHA-256 recorded, so that commit + patch still name the code exactly.
    """
    cfg = config.to_dict() if hasattr(config, "to_dict") else dataclasses.asdict(config)
    git = git_commit()
    if git["dirty"]:
        import hashlib

        from progal.utils.io import atomic_write_text

        patch = subprocess.run(
            ["git", "diff", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True, check=False
        ).stdout
        atomic_write_text(Path(out_dir) / "run.diff", patch)
        git["diff_sha256"] = hashlib.sha256(patch.encode()).hexdigest()
    record = {
        "config": cfg,
        "git": git,
        "machine": {
            "python": platform.python_version(),
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
        },
        **extra,
    }
    return atomic_write_json(Path(out_dir) / "run.json", record)
