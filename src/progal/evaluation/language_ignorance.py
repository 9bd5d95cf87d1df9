"""Language ignorance, the paper's Lambda (eq. "language-ignorance-index", section 4).

    I_t = I(L; a_t | O_t, q_t),        Lambda = 1 - E[I_t] / log |L|

Lambda near 1: the instruction hardly changes the action (language ignorance); near 0: the
action carries all the information an instruction of the set can give. Lower is better.

The estimator. Per scene (O_t and q_t fixed: the first frame of a validation scene) the policy
is asked K probe instructions of one type (:func:`probe_specs`), each naming a different object
of that scene, so L is uniform over K instructions that all make sense there and
log |L| = log K. a_t is the first predicted chunk, read as where it moves the hand: the
direction of its summed xy displacement in one of :data:`SECTORS` sectors, or ``still`` below
:data:`STILL` (normalised action units), so that continuous actions form classes. Our policies
are deterministic, so p(a | L, O, q) is a point mass and I(L; a | O, q) = H(a | O, q) over the
K instructions exactly: the plug-in entropy of the K classes, with no estimation bias to correct
(a stochastic policy would need a Miller-Madow term, (m - 1) / 2K nats for m classes seen; we
report it as zero and say why). The interval is a percentile bootstrap over scenes.
*Limitation:* two targets in the same direction from the hand fall in one sector, so the
direction classes can only under-state how much the instruction changes the action (Lambda is
biased upwards, towards ignorance, for every policy alike).

Probe types (the paper's columns): ``simple`` (the object's full description, Object-suite
scenes), ``spatial`` (category + a relation to a reference object that singles it out,
Spatial-suite scenes), ``relational`` (the full description and the plate's colour, Goal-suite
scenes with several plates).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from progal.config import ConfigError

TYPES: dict[str, str] = {"simple": "object", "spatial": "spatial", "relational": "goal"}
SECTORS = 8
STILL = 0.05  # summed |xy| of the chunk below this: the hand does not move


def action_class(actions: np.ndarray) -> str:
    """The first chunk as a class: ``still`` or the sector of its summed xy motion."""
    acts = np.asarray(actions, float)
    if acts.size == 0:
        return "clarify"
    xy = acts[:, :2].sum(0)
    if float(np.hypot(*xy)) < STILL:
        return "still"
    angle = math.atan2(xy[1], xy[0]) % (2 * math.pi)
    return f"sector{int(angle // (2 * math.pi / SECTORS)) % SECTORS}"


def probe_specs(spec: Any, kind: str, k: int, rng: np.random.Generator) -> list[Any]:
    """Up to ``k`` episodes of ``spec``'s scene, each instructing a different object."""
    from progal.envs.episode import matching_objects
    from progal.envs.instructions import realise_instruction
    from progal.envs.vocabulary import RELATIONS, SubGoal

    if kind not in TYPES:
        raise ConfigError(f"instruction type {kind!r}: choose one of {tuple(TYPES)}")
    objects, plates = spec.objects, spec.receptacles
    out = []
    for j in rng.permutation(len(objects)):
        o = objects[int(j)].spec
        grasp = SubGoal("grasp", o.category, o.colour, o.size)
        place, plate = SubGoal("place_on", "plate"), 0
        if kind == "relational":
            if len(plates) < 2:
                return []
            plate = int(rng.integers(len(plates)))
            place = SubGoal("place_on", "plate", plates[plate].spec.colour)
        if kind == "spatial":
            grasp = None
            for r in rng.permutation(len(objects)):
                ref = objects[int(r)].spec
                for rel in rng.permutation(RELATIONS):
                    g = SubGoal(
                        "grasp",
                        o.category,
                        None,
                        None,
                        str(rel),
                        SubGoal("grasp", ref.category, ref.colour, ref.size),
                    )
                    if int(r) != int(j) and matching_objects(spec, g) == [int(j)]:
                        grasp = g
                        break
                if grasp is not None:
                    break
            if grasp is None:
                continue
        elif matching_objects(spec, grasp) != [int(j)]:
            continue
        text = realise_instruction([grasp, place], kind, rng)
        out.append(
            spec.replace(
                instruction=text,
                instruction_type=kind,
                subgoals=(grasp, place),
                targets=(int(j), plate),
            )
        )
        if len(out) == k:
            break
    return out


@dataclass(frozen=True)
class SceneProbe:
    """One scene's probe: the instructions and the class of the first chunk under each."""

    kind: str
    scene_seed: int
    instructions: tuple[str, ...]
    classes: tuple[str, ...]

    @property
    def information(self) -> float:
        """I(L; a | O, q) in nats = H of the classes over the K instructions (module doc)."""
        _, counts = np.unique(self.classes, return_counts=True)
        p = counts / counts.sum()
        return float(-(p * np.log(p)).sum())


def probe_scene(env: Any, agent: Any, specs: list[Any], seed: int) -> SceneProbe:
    """Reset the same scene under each instruction and classify the first chunk."""
    classes, texts = [], []
    for spec in specs:
        env.reset(seed=seed, options={"episode": spec})
        agent.reset(env)
        step = agent.act(env.unwrapped.observe())
        classes.append("clarify" if step.clarify else action_class(step.actions))
        texts.append(spec.instruction)
    return SceneProbe(specs[0].instruction_type, seed, tuple(texts), tuple(classes))


def lambda_index(probes: list[SceneProbe], k: int, *, boot: int = 2000, seed: int = 0) -> dict:
    """Lambda = 1 - mean I / log k over scenes, with a percentile bootstrap over scenes."""
    if not probes:
        raise ConfigError("no scene gave a full set of probe instructions")
    info = np.array([p.information for p in probes])
    lam = 1.0 - info / math.log(k)
    rng = np.random.default_rng(seed)
    means = lam[rng.integers(len(lam), size=(boot, len(lam)))].mean(1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return {
        "kind": probes[0].kind,
        "scenes": len(probes),
        "k": k,
        "lambda": float(lam.mean()),
        "low": float(lo),
        "high": float(hi),
        "mean_information_nats": float(info.mean()),
        "bias_correction_nats": 0.0,
    }


def language_ignorance(
    agent: Any,
    kind: str,
    scenes: int,
    k: int,
    *,
    seed_base: int,
    resolution: int = 128,
    final: bool = False,
) -> tuple[dict, list[SceneProbe]]:
    """Lambda of one agent for one instruction type over ``scenes`` scenes of its suite."""
    from progal.envs.episode import sample_episode
    from progal.evaluation.rollout import make_eval_env
    from progal.seeds import block_of, check_scene_seeds

    suite = TYPES[kind]
    env = make_eval_env(suite, resolution)
    probes, i = [], 0
    try:
        while len(probes) < scenes and i < 20 * scenes:
            seed = seed_base + 500_000 + i  # apart from the nominal cells' scene seeds
            check_scene_seeds([seed], block_of(seed_base), final=final)
            i += 1
            specs = probe_specs(
                sample_episode(suite, seed), kind, k, np.random.default_rng([seed, k])
            )
            if len(specs) == k:
                probes.append(probe_scene(env, agent, specs, seed))
    finally:
        env.close()
    return lambda_index(probes, k), probes
