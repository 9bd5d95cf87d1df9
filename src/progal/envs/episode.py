"""What one episode contains, decided before any simulation: :class:`EpisodeSpec`.

An :class:`EpisodeSpec` is pure data (no SAPIEN): the suite, the seed, the placed objects and
plates (an :class:`~progal.envs.vocabulary.ObjectSpec` each, with xy position and yaw), the
instruction, its type, the symbolic sub-goals s_1..s_K (paper section 3, "Prospective
Planner") and the target of each sub-goal. :func:`sample_episode` makes one deterministically
from ``(suite, seed)``; the envs in :mod:`progal.envs.tasks` realise any spec given to
``env.reset(seed=s, options={"episode": spec})``. That is how the Layout perturbation
(distractors, target-pose shift) and the Custom Ambiguity Benchmark express their scenes.

Interface (other modules code against these names):

- ``EpisodeSpec.objects``: tuple of :class:`Placed` (graspable objects, index = object index).
- ``EpisodeSpec.receptacles``: tuple of :class:`Placed` (plates, index = receptacle index).
- ``EpisodeSpec.subgoals``: tuple of :class:`~progal.envs.vocabulary.SubGoal`, in order.
- ``EpisodeSpec.targets``: one int per sub-goal: an index into ``objects`` for a ``grasp``
  sub-goal, into ``receptacles`` for a ``place_on`` sub-goal. Appending objects (distractors)
  therefore keeps every target index valid.
- :meth:`EpisodeSpec.replace` (a dataclass copy with changed fields), :meth:`to_dict` /
  :meth:`from_dict` (JSON round trip, stored in every demo's metadata).
- :func:`matching_objects`: Gamma(s_t) over a spec (attributes and spatial relations), the
  ground truth against which the instruction is unambiguous; :func:`relation_holds` is the
  geometric definition of the four relations.

Frames: world = ManiSkill's table frame (table top at z = 0; the robot base at x = -0.615,
facing +x). Relations are in the robot's frame, as a person standing behind the robot would
say them: ``left_of`` = +y, ``right_of`` = -y, ``in_front_of`` = closer to the robot (-x),
``behind`` = farther from the robot (+x). ``a rel b`` holds when a's displacement from b
along the relation's direction is >= :data:`RELATION_MIN_DIST` and exceeds the lateral
displacement (a 90 degree cone).

Suites (LIBERO's four), all pick-and-place:

- ``spatial``: two identical objects; the target is the one in a relation to a unique
  reference object ("pick up the block left of the mug and put it on the plate"). Spatial type.
- ``object``: the target is named by the fewest attributes that single it out among
  distractors that share its category ("pick up the small red mug ..."). Simple type.
- ``goal``: one fixed layout per block of :data:`GOAL_TASKS_PER_LAYOUT` consecutive seeds
  (layout from ``seed // GOAL_TASKS_PER_LAYOUT``), a different (object, plate) goal per seed,
  two plates. Relational type ("put the green mug on the blue plate").
- ``long``: two chained pick-and-places onto two plates, four sub-goals
  (grasp, place_on, grasp, place_on). Relational type.

Instruction types (those of tab:core): ``simple`` = the target by attributes, the only plate as
destination; ``spatial`` = the target by a relation to a reference; ``relational`` = object
to object, both named by attributes ("put X on Y").
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from progal.envs.objects import ALL_OBJECT_SPECS, PLATE_SPECS, geometry
from progal.envs.vocabulary import CATEGORIES, COLOURS, RELATIONS, SIZES, ObjectSpec, SubGoal

SUITE_NAMES: tuple[str, ...] = ("spatial", "object", "goal", "long")


def suite_list(text: str) -> str:
    """``argparse`` type of every ``--suite``: ``all`` or a comma list of suite names.

    Checked when the arguments are parsed, so that a typo is refused in one line before any
    model or environment is built (and before any results file is written)."""
    import argparse

    bad = [s for s in text.split(",") if s not in SUITE_NAMES] if text != "all" else []
    if bad or not text:
        raise argparse.ArgumentTypeError(
            f"unknown suite {','.join(bad) or text!r}: give all or a comma list of "
            f"{', '.join(SUITE_NAMES)}"
        )
    return text


INSTRUCTION_TYPES: tuple[str, ...] = ("simple", "spatial", "relational")
SUITE_INSTRUCTION_TYPE: dict[str, str] = {
    "spatial": "spatial",
    "object": "simple",
    "goal": "relational",
    "long": "relational",
}
# Graspable objects per scene: the allowed range, and the range sampled by default.
OBJECT_COUNT_RANGE: dict[str, tuple[int, int]] = {
    "spatial": (3, 5),
    "object": (2, 6),
    "goal": (2, 6),
    "long": (2, 6),
}
DEFAULT_OBJECT_COUNTS: dict[str, tuple[int, int]] = {
    "spatial": (3, 4),
    "object": (3, 5),
    "goal": (4, 4),
    "long": (4, 4),
}
GOAL_TASKS_PER_LAYOUT = 8
# The region of the table where objects and plates are placed (metres, world frame); the
# Panda reaches all of it from above, and the camera sees all of it.
WORKSPACE_X = (-0.14, 0.14)
WORKSPACE_Y = (-0.22, 0.22)
# Free space kept between footprints, so that the open gripper fits between objects.
CLEARANCE = 0.035
RELATION_MIN_DIST = 0.05
RELATION_DIRECTIONS: dict[str, tuple[float, float]] = {
    "left_of": (0.0, 1.0),
    "right_of": (0.0, -1.0),
    "in_front_of": (-1.0, 0.0),
    "behind": (1.0, 0.0),
}


@dataclass(frozen=True)
class Placed:
    """An object (or plate) and where it stands: xy on the table (m) and yaw about z (rad)."""

    spec: ObjectSpec
    x: float
    y: float
    yaw: float = 0.0

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything an episode's scene and task contain (see the module docstring)."""

    suite: str
    seed: int
    objects: tuple[Placed, ...]
    receptacles: tuple[Placed, ...]
    instruction: str
    instruction_type: str
    subgoals: tuple[SubGoal, ...]
    targets: tuple[int, ...]

    def __post_init__(self) -> None:
        if self.suite not in SUITE_NAMES:
            raise ValueError(f"unknown suite {self.suite!r}: valid are {', '.join(SUITE_NAMES)}")
        if self.instruction_type not in INSTRUCTION_TYPES:
            raise ValueError(
                f"unknown instruction_type {self.instruction_type!r}: "
                f"valid are {', '.join(INSTRUCTION_TYPES)}"
            )
        if len(self.subgoals) != len(self.targets):
            raise ValueError(
                f"{len(self.subgoals)} sub-goals but {len(self.targets)} targets: one each"
            )
        for g, t in zip(self.subgoals, self.targets, strict=True):
            pool = self.objects if g.action == "grasp" else self.receptacles
            if not 0 <= t < len(pool):
                raise ValueError(f"target {t} of sub-goal {g.template!r} is out of range")
        if any(p.spec.category == "plate" for p in self.objects):
            raise ValueError("plates belong in receptacles, not objects")
        if any(p.spec.category != "plate" for p in self.receptacles):
            raise ValueError("receptacles must be plates")

    @property
    def templates(self) -> tuple[str, ...]:
        """The symbolic sub-goal templates, e.g. ``("grasp_green_mug", "place_on_blue_plate")``."""
        return tuple(g.template for g in self.subgoals)

    def target(self, k: int) -> Placed:
        """The object or plate that sub-goal ``k`` acts on."""
        pool = self.objects if self.subgoals[k].action == "grasp" else self.receptacles
        return pool[self.targets[k]]

    def placements(self) -> list[tuple[int, int]]:
        """(object index, receptacle index) for each grasp/place_on pair, in order."""
        return [
            (self.targets[k], self.targets[k + 1])
            for k in range(0, len(self.subgoals) - 1, 2)
            if self.subgoals[k].action == "grasp" and self.subgoals[k + 1].action == "place_on"
        ]

    def replace(self, **changes: Any) -> EpisodeSpec:
        """A copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return {
            "suite": self.suite,
            "seed": self.seed,
            "objects": [_placed_to_dict(p) for p in self.objects],
            "receptacles": [_placed_to_dict(p) for p in self.receptacles],
            "instruction": self.instruction,
            "instruction_type": self.instruction_type,
            "subgoals": [g.template for g in self.subgoals],
            "targets": list(self.targets),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EpisodeSpec:
        from progal.envs.vocabulary import parse_template

        return cls(
            suite=d["suite"],
            seed=int(d["seed"]),
            objects=tuple(_placed_from_dict(p) for p in d["objects"]),
            receptacles=tuple(_placed_from_dict(p) for p in d["receptacles"]),
            instruction=d["instruction"],
            instruction_type=d["instruction_type"],
            subgoals=tuple(parse_template(t) for t in d["subgoals"]),
            targets=tuple(int(t) for t in d["targets"]),
        )


def _placed_to_dict(p: Placed) -> dict[str, Any]:
    s = p.spec
    return {
        "category": s.category,
        "colour": s.colour,
        "size": s.size,
        "x": p.x,
        "y": p.y,
        "yaw": p.yaw,
    }


def _placed_from_dict(d: dict[str, Any]) -> Placed:
    spec = ObjectSpec(d["category"], d["colour"], d["size"])
    return Placed(spec, float(d["x"]), float(d["y"]), float(d.get("yaw", 0.0)))


def relation_holds(relation: str, xy: np.ndarray, ref_xy: np.ndarray) -> bool:
    """Whether an object at ``xy`` is ``relation`` of a reference at ``ref_xy`` (module doc)."""
    if relation not in RELATION_DIRECTIONS:
        raise ValueError(f"unknown relation {relation!r}: valid are {', '.join(RELATIONS)}")
    u = np.asarray(RELATION_DIRECTIONS[relation])
    d = np.asarray(xy, dtype=float)[:2] - np.asarray(ref_xy, dtype=float)[:2]
    along = float(d @ u)
    lateral = abs(float(d @ np.array([-u[1], u[0]])))
    return along >= RELATION_MIN_DIST and lateral < along


def matching_objects(spec: EpisodeSpec, goal: SubGoal) -> list[int]:
    """Gamma(s_t): indices of the entities that satisfy a sub-goal's filter in this scene.

    For ``grasp`` the indices are into ``spec.objects``, for ``place_on`` into
    ``spec.receptacles``. A relation needs exactly one reference match, else nothing matches.
    """
    pool = spec.objects if goal.action == "grasp" else spec.receptacles
    hits = [i for i, p in enumerate(pool) if goal.matches(p.spec)]
    if goal.relation is None or goal.ref is None:
        return hits
    refs = [p for p in spec.objects if goal.ref.matches(p.spec)]
    if len(refs) != 1:
        return []
    return [i for i in hits if relation_holds(goal.relation, pool[i].xy, refs[0].xy)]


def minimal_filter(
    objects: tuple[Placed, ...] | list[Placed],
    index: int,
    action: str,
    rng: np.random.Generator,
    extra_p: float = 0.25,
) -> SubGoal:
    """The fewest attributes that single out ``objects[index]`` (category first, then colour,
    then size); with probability ``extra_p`` one more attribute than needed (variety)."""
    target = objects[index].spec
    options = [
        (None, None),
        (target.colour, None),
        (None, target.size),
        (target.colour, target.size),
    ]
    for k, (colour, size) in enumerate(options):
        goal = SubGoal(action, target.category, colour, size)
        if sum(goal.matches(p.spec) for p in objects) == 1:
            if k < 3 and rng.random() < extra_p:
                colour, size = options[3] if k > 0 else options[1]
                goal = SubGoal(action, target.category, colour, size)
            return goal
    raise ValueError(f"object {target.name} is indistinguishable by attributes in this scene")


class _Placer:
    """Rejection sampling of non-overlapping footprints inside the workspace."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.discs: list[tuple[float, float, float]] = []

    def fits(self, x: float, y: float, r: float) -> bool:
        if not (WORKSPACE_X[0] + r * 0.5 <= x <= WORKSPACE_X[1] - r * 0.5):
            return False
        if not (WORKSPACE_Y[0] + r * 0.5 <= y <= WORKSPACE_Y[1] - r * 0.5):
            return False
        return all(math.hypot(x - a, y - b) >= r + c + CLEARANCE for a, b, c in self.discs)

    def add(self, x: float, y: float, r: float) -> None:
        self.discs.append((x, y, r))

    def place(self, spec: ObjectSpec, tries: int = 200) -> Placed:
        r = geometry(spec).footprint
        for _ in range(tries):
            x = float(self.rng.uniform(*WORKSPACE_X))
            y = float(self.rng.uniform(*WORKSPACE_Y))
            if self.fits(x, y, r):
                self.add(x, y, r)
                return Placed(spec, x, y, self.yaw())
        raise _NoRoom

    def place_at(self, spec: ObjectSpec, x: float, y: float) -> Placed:
        r = geometry(spec).footprint
        if not self.fits(x, y, r):
            raise _NoRoom
        self.add(x, y, r)
        return Placed(spec, float(x), float(y), self.yaw())

    def yaw(self) -> float:
        return float(self.rng.uniform(-math.pi, math.pi))


class _NoRoom(Exception):
    pass


def _rng(*key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(k) for k in key]))


def _random_spec(rng: np.random.Generator, categories: tuple[str, ...] = CATEGORIES) -> ObjectSpec:
    return ObjectSpec(str(rng.choice(categories)), str(rng.choice(COLOURS)), str(rng.choice(SIZES)))


def _distinct_specs(rng: np.random.Generator, n: int, first: ObjectSpec | None = None) -> list:
    """``n`` distinct specs; after ``first`` about half share its category (so that colour or
    size must be named)."""
    specs = [first] if first is not None else []
    while len(specs) < n:
        if first is not None and rng.random() < 0.5:
            cand = ObjectSpec(first.category, str(rng.choice(COLOURS)), str(rng.choice(SIZES)))
        else:
            cand = ALL_OBJECT_SPECS[int(rng.integers(len(ALL_OBJECT_SPECS)))]
        if cand not in specs:
            specs.append(cand)
    return specs


def _plates(rng: np.random.Generator, n: int) -> list[ObjectSpec]:
    idx = rng.choice(len(PLATE_SPECS), size=n, replace=False)
    return [PLATE_SPECS[int(i)] for i in idx]


def _object_count(suite: str, rng: np.random.Generator, n_objects: int | None) -> int:
    lo, hi = OBJECT_COUNT_RANGE[suite]
    if n_objects is None:
        dlo, dhi = DEFAULT_OBJECT_COUNTS[suite]
        return int(rng.integers(dlo, dhi + 1))
    if not isinstance(n_objects, int) or not lo <= n_objects <= hi:
        raise ValueError(
            f"n_objects={n_objects!r} is out of range for suite {suite!r}: "
            f"choose an integer in [{lo}, {hi}]"
        )
    return n_objects


def _sample_spatial(rng: np.random.Generator, n: int) -> tuple:
    target = _random_spec(rng)
    ref = _random_spec(rng, tuple(c for c in CATEGORIES if c != target.category))
    relation = str(rng.choice(RELATIONS))
    u = np.asarray(RELATION_DIRECTIONS[relation])
    perp = np.array([-u[1], u[0]])
    others = tuple(c for c in CATEGORIES if c not in (target.category, ref.category))
    placer = _Placer(rng)
    plate = placer.place(_plates(rng, 1)[0])
    ref_p = placer.place(ref)
    along = rng.uniform(0.10, 0.14)
    xy = ref_p.xy + u * along + perp * rng.uniform(-0.03, 0.03)
    tgt_p = placer.place_at(target, *xy)
    twin_p = placer.place(target)  # identical to the target: only the relation tells them apart
    objects = [tgt_p, twin_p, ref_p] + [
        placer.place(_random_spec(rng, others)) for _ in range(n - 3)
    ]
    grasp = SubGoal("grasp", target.category, relation=relation, ref=SubGoal("grasp", ref.category))
    order = rng.permutation(len(objects))
    objects = [objects[i] for i in order]
    t = int(np.argmax(order == 0))
    return objects, [plate], [grasp, SubGoal("place_on", "plate")], [t, 0]


def _sample_object(rng: np.random.Generator, n: int) -> tuple:
    specs = _distinct_specs(rng, n, _random_spec(rng))
    placer = _Placer(rng)
    plate = placer.place(_plates(rng, 1)[0])
    objects = [placer.place(s) for s in specs]
    order = rng.permutation(n)
    objects = [objects[i] for i in order]
    t = int(np.argmax(order == 0))
    grasp = minimal_filter(objects, t, "grasp", rng)
    return objects, [plate], [grasp, SubGoal("place_on", "plate")], [t, 0]


def _layout(rng: np.random.Generator, n: int, n_plates: int) -> tuple[list, list]:
    specs = _distinct_specs(rng, n)
    placer = _Placer(rng)
    plates = [placer.place(s) for s in _plates(rng, n_plates)]
    return [placer.place(s) for s in specs], plates


def _pick_place(
    rng: np.random.Generator, objects: list, plates: list, obj: int, plate: int
) -> tuple[list[SubGoal], list[int]]:
    grasp = minimal_filter(objects, obj, "grasp", rng)
    place = SubGoal("place_on", "plate", plates[plate].spec.colour)
    return [grasp, place], [obj, plate]


def _sample_long(rng: np.random.Generator, n: int) -> tuple:
    objects, plates = _layout(rng, n, 2)
    a, b = (int(i) for i in rng.choice(n, size=2, replace=False))
    p = int(rng.integers(2))
    g1, t1 = _pick_place(rng, objects, plates, a, p)
    g2, t2 = _pick_place(rng, objects, plates, b, 1 - p)
    return objects, plates, g1 + g2, t1 + t2


def sample_episode(suite: str, seed: int, n_objects: int | None = None) -> EpisodeSpec:
    """The episode of ``suite`` for ``seed`` (deterministic; see the module docstring).

    ``n_objects``: the number of graspable objects (default: a per-suite range,
    :data:`DEFAULT_OBJECT_COUNTS`); outside :data:`OBJECT_COUNT_RANGE` it raises ValueError.
    """
    from progal.envs.instructions import TRAIN_LEXICON, realise_instruction

    if suite not in SUITE_NAMES:
        raise ValueError(f"unknown suite {suite!r}: valid are {', '.join(SUITE_NAMES)}")
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed={seed!r}: a non-negative integer is needed")
    suite_key = SUITE_NAMES.index(suite)
    for attempt in range(100):
        rng = _rng(seed, suite_key, attempt)
        n = _object_count(suite, rng, n_objects)
        try:
            if suite == "spatial":
                objects, plates, goals, targets = _sample_spatial(rng, n)
            elif suite == "object":
                objects, plates, goals, targets = _sample_object(rng, n)
            elif suite == "goal":
                layout_rng = _rng(seed // GOAL_TASKS_PER_LAYOUT, suite_key, attempt, 1)
                objects, plates = _layout(layout_rng, n if n_objects else 4, 2)
                obj, plate = int(rng.integers(len(objects))), int(rng.integers(2))
                goals, targets = _pick_place(rng, objects, plates, obj, plate)
            else:
                objects, plates, goals, targets = _sample_long(rng, n)
        except _NoRoom:
            continue
        itype = SUITE_INSTRUCTION_TYPE[suite]
        text = realise_instruction(goals, itype, rng, TRAIN_LEXICON)
        spec = EpisodeSpec(
            suite,
            int(seed),
            tuple(objects),
            tuple(plates),
            text,
            itype,
            tuple(goals),
            tuple(targets),
        )
        # An ambiguous draw (the twin happens to stand in the same relation) is redrawn.
        if all(matching_objects(spec, g) == [spec.targets[k]] for k, g in enumerate(goals)):
            return spec
    raise RuntimeError(f"no unambiguous layout for {suite}/{seed} in 100 attempts")
