"""Layout: confounding objects and target-pose shift (LIBERO-Plus's Layout).

Both act on the pure-data :class:`~progal.envs.episode.EpisodeSpec` before the scene is built
(``on_episode_spec``), so the env realises the changed layout like any other spec.

- ``distractors``: ``level`` extra objects (1..5). Each is confounding: it shares the category
  or the colour of a grasp target, but the instruction still names exactly the entities it
  named (every sub-goal's Gamma(s_t), :func:`~progal.envs.episode.matching_objects`, is
  unchanged). They are appended to ``objects``, so every target index stays valid. They are
  placed without overlap, at least 1 cm apart (not the sampler's 3.5 cm gripper clearance:
  LIBERO-Plus's confounders crowd the scene too) in the workspace grown by 4 cm a side; with
  the sampler's clearance a Long-suite scene (two 7 cm plates) has no room for even two more.
- ``target_shift``: every grasp target moves by a distance of mean 1.3, 2.7, 4.0, 5.3, 6.4 cm
  (LIBERO-Plus's means by level; the distance is the mean x U(0.75, 1.25)) in a random
  direction, to a free, in-workspace spot that keeps the instruction's meaning (a spatial
  relation still holds). Directions are redrawn until one keeps the sampler's clearance;
  in a scene too crowded for that, the drawn spot with the widest gap (>= 1 cm) is used.
"""

from __future__ import annotations

import math

import numpy as np

from progal.envs.episode import (
    WORKSPACE_X,
    WORKSPACE_Y,
    EpisodeSpec,
    Placed,
    _Placer,
    matching_objects,
)
from progal.envs.objects import ALL_OBJECT_SPECS, geometry
from progal.envs.perturbations.registry import Perturbation, register
from progal.envs.vocabulary import ObjectSpec

MAX_TRIES = 400
# A spec may appear at most this many times in one episode (the envs' default pool holds 2).
MAX_COPIES = 2
# Layout changes may keep less than the sampler's gripper clearance, never less than this gap.
MIN_GAP = 0.01
# Distractors may also stand this far outside the task workspace (still on the table, seen).
MARGIN = 0.04


def _grasp_targets(spec: EpisodeSpec) -> list[int]:
    return sorted(
        {t for g, t in zip(spec.subgoals, spec.targets, strict=True) if g.action == "grasp"}
    )


def _meaning_kept(spec: EpisodeSpec, new: EpisodeSpec) -> bool:
    return all(matching_objects(new, g) == matching_objects(spec, g) for g in spec.subgoals)


def _placer(rng: np.random.Generator, placed: list[Placed]) -> _Placer:
    placer = _Placer(rng)
    for p in placed:
        placer.add(p.x, p.y, geometry(p.spec).footprint)
    return placer


class _NoFit(RuntimeError):
    pass


def _gap(x: float, y: float, r: float, discs: list[tuple[float, float, float]]) -> float:
    """The narrowest air gap (m) between a disc of radius ``r`` at (x, y) and ``discs``."""
    return min((math.hypot(x - a, y - b) - r - c for a, b, c in discs), default=math.inf)


@register
class Distractors(Perturbation):
    dimension = "layout"
    sub = "distractors"
    description = "extra confounding objects (share a target's category or colour)"
    schedule = tuple({"count": n} for n in range(1, 6))
    magnitude_format = "+{count} object(s)"

    def _candidates(self, spec: EpisodeSpec, objects: list[Placed]) -> list[ObjectSpec]:
        targets = [spec.objects[i].spec for i in _grasp_targets(spec)]
        counts: dict[ObjectSpec, int] = {}
        for p in objects:
            counts[p.spec] = counts.get(p.spec, 0) + 1
        return [
            s
            for s in ALL_OBJECT_SPECS
            if counts.get(s, 0) < MAX_COPIES
            and any(s.category == t.category or s.colour == t.colour for t in targets)
        ]

    def on_episode_spec(self, spec: EpisodeSpec, rng: np.random.Generator) -> EpisodeSpec:
        objects = list(spec.objects)
        placer = _placer(rng, objects + list(spec.receptacles))
        for _ in range(self.params["count"]):
            candidates = self._candidates(spec, objects)
            for _attempt in range(MAX_TRIES):
                cand = candidates[int(rng.integers(len(candidates)))]
                r = geometry(cand).footprint
                x = rng.uniform(WORKSPACE_X[0] - MARGIN, WORKSPACE_X[1] + MARGIN)
                y = rng.uniform(WORKSPACE_Y[0] - MARGIN, WORKSPACE_Y[1] + MARGIN)
                if _gap(x, y, r, placer.discs) >= MIN_GAP:
                    new = Placed(cand, float(x), float(y), placer.yaw())
                    if _meaning_kept(spec, spec.replace(objects=(*objects, new))):
                        placer.add(new.x, new.y, r)
                        objects.append(new)
                        break
            else:
                raise _NoFit(f"{self.name}: no room for another object in {spec.suite}/{spec.seed}")
        self.applied = {"added": [p.spec.name for p in objects[len(spec.objects) :]]}
        return spec.replace(objects=tuple(objects))


@register
class TargetShift(Perturbation):
    dimension = "layout"
    sub = "target_shift"
    description = "grasp target(s) moved in a random direction"
    schedule = tuple({"mean_cm": m} for m in (1.3, 2.7, 4.0, 5.3, 6.4))
    magnitude_format = "mean shift {mean_cm:g} cm"

    def on_episode_spec(self, spec: EpisodeSpec, rng: np.random.Generator) -> EpisodeSpec:
        objects = list(spec.objects)
        shifts = []
        for t in _grasp_targets(spec):
            others = [p for i, p in enumerate(objects) if i != t] + list(spec.receptacles)
            placer = _placer(rng, others)
            p = objects[t]
            r = geometry(p.spec).footprint
            best: tuple[float, list[Placed], float] | None = None
            for _ in range(MAX_TRIES):
                dist = self.params["mean_cm"] / 100.0 * rng.uniform(0.75, 1.25)
                angle = rng.uniform(-math.pi, math.pi)
                x, y = p.x + dist * math.cos(angle), p.y + dist * math.sin(angle)
                trial = [*objects[:t], Placed(p.spec, float(x), float(y), p.yaw), *objects[t + 1 :]]
                if not _meaning_kept(spec, spec.replace(objects=tuple(trial))):
                    continue
                if placer.fits(x, y, r):
                    best = (math.inf, trial, dist)
                    break
                inside = (
                    WORKSPACE_X[0] <= x <= WORKSPACE_X[1] and WORKSPACE_Y[0] <= y <= WORKSPACE_Y[1]
                )
                gap = _gap(x, y, r, placer.discs)
                if inside and gap >= MIN_GAP and (best is None or gap > best[0]):
                    best = (gap, trial, dist)
            if best is None:
                raise _NoFit(f"{self.name}: no free spot for a target in {spec.suite}/{spec.seed}")
            objects, shifts = best[1], [*shifts, best[2]]
        self.applied = {"shift_m": shifts}
        return spec.replace(objects=tuple(objects))
