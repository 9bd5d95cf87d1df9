"""The Custom Ambiguity Benchmark (CAB): scenes with attribute collisions (paper, tab:cab-stats).

As the paper's table: 32 / 8 / 8 scenes (train / val / test); 3-6 objects a
scene (mean about 4.8); categories block, mug, bottle, fruit; 4 colours (about 25% each) and
2 sizes (about 50% each); 2,400 instructions, 1,200 unambiguous and 1,200 ambiguous (50 a
scene, 25 of each). Ambiguity rule: start from a target's full description (size, colour,
category) and drop attributes, in a random order, until >= 2 entities match.

Scenes. Each scene holds a collision core, the paper's "two red blocks, one blue block, one
red apple": two objects of one category and colour that differ in size, one of that category
in another colour, one of that colour in another category (as many of the four as the object
count allows), then distinct random objects. No two objects are identical, so every object
has an unambiguous full description. One plate, as in the Object suite. Objects and plate are
placed by the episode sampler's placer (no overlap, clearance for the gripper, inside the
reachable workspace), so every scene is a valid :class:`~progal.envs.episode.EpisodeSpec`
(:func:`episode_spec`) that the ProGAL envs realise with ``options={"episode": spec}``.

Instructions. Unambiguous: a target and a random subset of its attributes that still names it
alone, always with its category, in training words ("pick up the blue block and put it on the
plate"; the pick-and-place form of the training instructions, :mod:`progal.envs.instructions`).
Ambiguous: the ambiguity rule above; when the category is dropped the text says "one" ("pick
up the red one and ..."). Expected outcome: the target's object index, or ``"clarify"``.
Unambiguous success = correct pick, no clarify; ambiguous success = clarify before any pick.

Departure: the paper's examples are pick-only ("pick up the blue block"); ours add the
Object suite's "... and put it on the plate" so that CAB episodes run in the same envs, with
the same success labels, as the training demonstrations. The pick is what CAB scores.

The benchmark is a versioned data file (``results/cab/cab_v1.json``: schema version,
generator seed), regenerated bit-identically from the seed by :func:`build_cab`.
"""

from __future__ import annotations

import itertools
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from progal.config import REPO_ROOT
from progal.envs.episode import EpisodeSpec, Placed, _NoRoom, _Placer, _plates
from progal.envs.instructions import TRAIN_LEXICON, realise_instruction
from progal.envs.objects import ALL_OBJECT_SPECS
from progal.envs.vocabulary import CATEGORIES, COLOURS, SIZES, ObjectSpec, SubGoal

SCHEMA_VERSION = 1
GENERATOR_SEED = 20240531
CAB_PATH = REPO_ROOT / "results" / "cab" / f"cab_v{SCHEMA_VERSION}.json"
SPLITS: dict[str, int] = {"train": 32, "val": 8, "test": 8}
# P(3, 4, 5, 6 objects): mean 4.8, as the paper's table.
OBJECT_COUNT_P: dict[int, float] = {3: 0.10, 4: 0.25, 5: 0.40, 6: 0.25}
INSTRUCTIONS_PER_SCENE = 50  # 25 unambiguous + 25 ambiguous; 48 scenes -> 2,400
ATTRIBUTES: tuple[str, ...] = ("size", "colour", "category")
MAX_ATTEMPTS = 100


@dataclass(frozen=True)
class Description:
    """A referring expression: the attributes it names (None = dropped)."""

    category: str | None
    colour: str | None
    size: str | None

    def matches(self, spec: ObjectSpec) -> bool:
        return all(
            want is None or want == have
            for want, have in (
                (self.category, spec.category),
                (self.colour, spec.colour),
                (self.size, spec.size),
            )
        )

    @classmethod
    def full(cls, spec: ObjectSpec) -> Description:
        return cls(spec.category, spec.colour, spec.size)

    def drop(self, attribute: str) -> Description:
        return Description(**{**self.as_dict(), attribute: None})

    def as_dict(self) -> dict[str, str | None]:
        return {"category": self.category, "colour": self.colour, "size": self.size}


def matches(objects: list[Placed] | tuple[Placed, ...], desc: Description) -> list[int]:
    """Indices of the objects a description fits."""
    return [i for i, p in enumerate(objects) if desc.matches(p.spec)]


def drop_until_ambiguous(
    objects: list[Placed] | tuple[Placed, ...], target: int, order: tuple[str, ...]
) -> tuple[Description, list[str]] | None:
    """The ambiguity rule: drop attributes of ``objects[target]`` in ``order`` until >= 2
    objects match; None when only the empty description would (nothing left to say)."""
    desc = Description.full(objects[target].spec)
    dropped: list[str] = []
    for attribute in order[:-1]:  # dropping all three leaves no description
        desc = desc.drop(attribute)
        dropped.append(attribute)
        if len(matches(objects, desc)) >= 2:
            return desc, dropped
    return None


def text(desc: Description, rng: np.random.Generator) -> str:
    """The instruction for a description, in training words (plus "one" without a category)."""
    if desc.category is not None:
        grasp = SubGoal("grasp", desc.category, desc.colour, desc.size)
        return realise_instruction([grasp, SubGoal("place_on", "plate")], "simple", rng)
    words = [str(rng.choice(TRAIN_LEXICON.sizes[desc.size])) if desc.size else None]
    words.append(str(rng.choice(TRAIN_LEXICON.colours[desc.colour])) if desc.colour else None)
    noun = " ".join(w for w in words if w) + " one"
    grasp_verb = str(rng.choice(TRAIN_LEXICON.grasp_verbs))
    place_verb = str(rng.choice(TRAIN_LEXICON.place_verbs))
    return f"{grasp_verb} the {noun} and {place_verb} it on the plate"


def _core_specs(rng: np.random.Generator, n: int, index: int) -> list[ObjectSpec]:
    """The collision core (module docstring), then distinct random objects, ``n`` in all.

    The core's colour and category cycle with the scene index (each colour is the core colour
    of 12 of the 48 scenes), so that the three same-coloured objects of the core do not skew
    the colour shares away from 25% on a benchmark this small.
    """
    colour = COLOURS[index % len(COLOURS)]
    category = CATEGORIES[(index + index // len(COLOURS)) % len(CATEGORIES)]
    other_colour = str(rng.choice([c for c in COLOURS if c != colour]))
    other_category = str(rng.choice([c for c in CATEGORIES if c != category]))
    core = [
        ObjectSpec(category, colour, "small"),
        ObjectSpec(category, colour, "large"),
        ObjectSpec(category, other_colour, str(rng.choice(SIZES))),
        ObjectSpec(other_category, colour, str(rng.choice(SIZES))),
    ][:n]
    rest = [s for s in ALL_OBJECT_SPECS if s not in core]
    picks = rng.choice(len(rest), size=n - len(core), replace=False)
    return core + [rest[int(i)] for i in picks]


def _scene(rng: np.random.Generator, index: int) -> tuple[list[Placed], list[Placed]]:
    n = int(rng.choice(list(OBJECT_COUNT_P), p=list(OBJECT_COUNT_P.values())))
    for _ in range(MAX_ATTEMPTS):
        specs = _core_specs(rng, n, index)
        order = rng.permutation(n)
        placer = _Placer(rng)
        try:
            plate = placer.place(_plates(rng, 1)[0])
            objects = [placer.place(specs[int(i)]) for i in order]
        except _NoRoom:
            continue
        return objects, [plate]
    raise RuntimeError(f"no room for {n} objects and a plate in {MAX_ATTEMPTS} attempts")


def _draw(rng: np.random.Generator, make: Any, count: int, seen: set[str]) -> list[dict[str, Any]]:
    """``count`` instructions from ``make(rng)``; new texts preferred, repeats once exhausted."""
    out: list[dict[str, Any]] = []
    while len(out) < count:
        for _ in range(20):
            item = make(rng)
            if item is not None and item["text"] not in seen:
                break
        else:
            item = None
            while item is None:
                item = make(rng)
        seen.add(item["text"])
        out.append(item)
    return out


def _instructions(objects: list[Placed], rng: np.random.Generator) -> list[dict[str, Any]]:
    n = len(objects)
    subsets = [
        c for k in (1, 2, 3) for c in itertools.combinations(ATTRIBUTES, k) if "category" in c
    ]

    def unambiguous(r: np.random.Generator) -> dict[str, Any] | None:
        target = int(r.integers(n))
        kept = subsets[int(r.integers(len(subsets)))]
        full = Description.full(objects[target].spec)
        desc = Description(**{a: v if a in kept else None for a, v in full.as_dict().items()})
        if matches(objects, desc) != [target]:
            return None
        return _item(desc, target, target, [a for a in ATTRIBUTES if a not in kept], r)

    def ambiguous(r: np.random.Generator) -> dict[str, Any] | None:
        target = int(r.integers(n))
        order = tuple(ATTRIBUTES[int(i)] for i in r.permutation(3))
        found = drop_until_ambiguous(objects, target, order)
        if found is None:
            return None
        desc, dropped = found
        return _item(desc, "clarify", target, dropped, r)

    def _item(desc, expected, intended, dropped, r) -> dict[str, Any]:
        return {
            "text": text(desc, r),
            "ambiguous": expected == "clarify",
            "description": desc.as_dict(),
            "expected": expected,
            "intended": intended,
            "matches": matches(objects, desc),
            "dropped": dropped,
        }

    seen: set[str] = set()
    half = INSTRUCTIONS_PER_SCENE // 2
    return _draw(rng, unambiguous, half, seen) + _draw(rng, ambiguous, half, seen)


def build_cab(seed: int = GENERATOR_SEED) -> dict[str, Any]:
    """The whole benchmark as a JSON-ready dict, deterministic in ``seed``."""
    scenes = []
    index = 0
    for split, count in SPLITS.items():
        for k in range(count):
            rng = np.random.default_rng(np.random.SeedSequence([seed, index]))
            objects, plates = _scene(rng, index)
            instructions = _instructions(objects, rng)
            scene_id = f"cab-{split}-{k:02d}"
            for j, item in enumerate(instructions):
                item["id"] = f"{scene_id}-{j:02d}"
            scenes.append(
                {
                    "id": scene_id,
                    "split": split,
                    "index": index,
                    "objects": [_placed(p) for p in objects],
                    "receptacles": [_placed(p) for p in plates],
                    "instructions": instructions,
                }
            )
            index += 1
    return {
        "schema_version": SCHEMA_VERSION,
        "generator": "progal.envs.cab.build_cab",
        "generator_seed": seed,
        "splits": SPLITS,
        "scenes": scenes,
    }


def _placed(p: Placed) -> dict[str, Any]:
    return {
        "category": p.spec.category,
        "colour": p.spec.colour,
        "size": p.spec.size,
        "x": round(p.x, 6),
        "y": round(p.y, 6),
        "yaw": round(p.yaw, 6),
    }


def load_cab(path: str | Path = CAB_PATH) -> dict[str, Any]:
    """Read the benchmark file and check its schema version."""
    from progal.utils.io import read_json

    data = read_json(path)
    if data.get("schema_version") != SCHEMA_VERSION:
        raise ValueError(
            f"{path}: schema_version {data.get('schema_version')!r}, this code reads "
            f"{SCHEMA_VERSION}: rebuild it with 'progal cab build'"
        )
    return data


def episode_spec(scene: dict[str, Any], instruction: dict[str, Any]) -> EpisodeSpec:
    """One CAB instruction in its scene as an EpisodeSpec (suite "object", type "simple").

    The sub-goals name the intended object fully (grasp it, place it on the plate): for an
    ambiguous instruction that is the object the description was made from, the ground truth
    an evaluator needs when a model picks instead of asking; CAB's ``expected`` says
    ``"clarify"``.
    """
    objects = tuple(_spec_placed(d) for d in scene["objects"])
    plates = tuple(_spec_placed(d) for d in scene["receptacles"])
    intended = objects[instruction["intended"]].spec
    goals = (
        SubGoal("grasp", intended.category, intended.colour, intended.size),
        SubGoal("place_on", "plate"),
    )
    return EpisodeSpec(
        "object",
        int(scene["index"]),
        objects,
        plates,
        instruction["text"],
        "simple",
        goals,
        (int(instruction["intended"]), 0),
    )


def _spec_placed(d: dict[str, Any]) -> Placed:
    return Placed(ObjectSpec(d["category"], d["colour"], d["size"]), d["x"], d["y"], d["yaw"])


def stats(data: dict[str, Any]) -> list[dict[str, Any]]:
    """The paper's tab:cab-stats, recomputed from the benchmark (one row a quantity)."""
    scenes = data["scenes"]
    per_split = Counter(s["split"] for s in scenes)
    counts = [len(s["objects"]) for s in scenes]
    objects = [o for s in scenes for o in s["objects"]]
    instructions = [i for s in scenes for i in s["instructions"]]
    n_amb = sum(i["ambiguous"] for i in instructions)

    def shares(key: str, values: tuple[str, ...]) -> str:
        c = Counter(o[key] for o in objects)
        return ", ".join(f"{v} {c[v] / len(objects):.1%}" for v in values)

    rule_ok = sum(
        (len(i["matches"]) >= 2) if i["ambiguous"] else (i["matches"] == [i["expected"]])
        for i in instructions
    )
    test = [i for s in scenes if s["split"] == "test" for i in s["instructions"]]
    return [
        {
            "quantity": "Scenes (train/val/test)",
            "value": " / ".join(str(per_split[k]) for k in SPLITS),
            "paper (reported)": "32 / 8 / 8",
        },
        {
            "quantity": "Objects per scene (min/mean/max)",
            "value": f"{min(counts)} / {np.mean(counts):.2f} / {max(counts)}",
            "paper (reported)": "3 / 4.8 / 6",
        },
        {
            "quantity": "Object categories",
            "value": shares("category", CATEGORIES),
            "paper (reported)": "blocks, mugs, bottles, fruit",
        },
        {
            "quantity": "Colours",
            "value": shares("colour", COLOURS),
            "paper (reported)": "4, ~25% each",
        },
        {"quantity": "Sizes", "value": shares("size", SIZES), "paper (reported)": "2, ~50% each"},
        {
            "quantity": "Instructions",
            "value": f"{len(instructions):,} total "
            f"({len({(s['id'], i['text']) for s in scenes for i in s['instructions']}):,} distinct "
            f"within their scene)",
            "paper (reported)": "2,400 total",
        },
        {
            "quantity": "Unambig / Ambig",
            "value": f"{len(instructions) - n_amb:,} / {n_amb:,}",
            "paper (reported)": "1,200 / 1,200",
        },
        {
            "quantity": "Ambiguity rule",
            "value": f"drop attrs until >= 2 entities match "
            f"(holds for {rule_ok:,} / {len(instructions):,})",
            "paper (reported)": "drop attrs until >= 2 entities match",
        },
        {
            "quantity": "Unambig success",
            "value": "correct pick, no clarify",
            "paper (reported)": "correct pick, no clarify",
        },
        {
            "quantity": "Ambig success",
            "value": "clarify issued before pick",
            "paper (reported)": "clarify issued before pick",
        },
        {
            "quantity": "Clarify module",
            "value": "entropy gated [CLARIFY] (progal.evaluation.clarify)",
            "paper (reported)": "entropy gated [CLARIFY]",
        },
        {
            "quantity": "Eval split",
            "value": f"metrics on {per_split['test']} held-out test "
            f"scenes ({len(test)} instructions)",
            "paper (reported)": "metrics on held out test scenes",
        },
    ]


def dumps(data: dict[str, Any]) -> str:
    """The file's exact text: sorted keys, indented, newline-terminated (as atomic_write_json)."""
    import json

    return json.dumps(data, indent=2, sort_keys=True) + "\n"
