"""LIBERO-Plus's two language probes, on Goal-suite scenes (one layout, several tasks).

- **blank**: the scene and task of an episode with the instruction replaced by "" (nothing
  to follow). A policy that still succeeds solves the task from the scene alone: language
  ignorance. ProGAL's planner refuses an empty instruction, so it clarifies (counted as no
  success, and reported as clarified).
- **replaced goal**: the same layout with another task of it (another object, another plate):
  success is measured on the *new* task. A policy that does the task it saw in training for
  this layout, whatever it is told, fails here.

Each probe episode is paired with the nominal episode of the same scene (``original``), so the
table reads success(original), success(blank), success(replaced) on the same scenes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

PROBES = ("original", "blank", "replaced")


def probe_episodes(spec: Any, rng: np.random.Generator) -> dict[str, Any]:
    """The three versions of one Goal-suite episode (module docstring)."""
    from progal.envs.episode import _pick_place, matching_objects
    from progal.envs.instructions import realise_instruction

    objects, plates = list(spec.objects), list(spec.receptacles)
    obj = spec.targets[0]
    choices = [(o, p) for o in range(len(objects)) for p in range(len(plates)) if o != obj]
    o2, p2 = choices[int(rng.integers(len(choices)))]
    goals, targets = _pick_place(rng, objects, plates, o2, p2)
    new = spec.replace(
        subgoals=tuple(goals),
        targets=tuple(targets),
        instruction=realise_instruction(goals, spec.instruction_type, rng),
    )
    if not all(matching_objects(new, g) == [new.targets[k]] for k, g in enumerate(goals)):
        new = None
    out = {"original": spec, "blank": spec.replace(instruction="")}
    if new is not None:
        out["replaced"] = new
    return out


def run_probes(
    agent: Any,
    episodes: int,
    *,
    seed_base: int,
    resolution: int = 128,
    final: bool = False,
    max_steps: int = 0,
) -> list[dict]:
    """Rows (scene seed, probe, success, outcome, clarified) over ``episodes`` Goal scenes;
    ``max_steps``: the profile's episode cap (:func:`progal.evaluation.rollout.make_eval_env`)."""
    from progal.envs.episode import sample_episode
    from progal.evaluation.rollout import make_eval_env, run_episode
    from progal.seeds import block_of, check_scene_seeds

    seeds = [seed_base + 600_000 + i for i in range(episodes)]
    check_scene_seeds(seeds, block_of(seed_base), final=final)
    env = make_eval_env("goal", resolution, max_steps=max_steps)
    rows = []
    try:
        for seed in seeds:
            versions = probe_episodes(sample_episode("goal", seed), np.random.default_rng(seed))
            for probe, spec in versions.items():
                r = run_episode(env, agent, seed, options={"episode": spec})
                rows.append(
                    {
                        "scene_seed": seed,
                        "probe": probe,
                        "success": r.success,
                        "outcome": r.outcome,
                        "clarified": r.clarified,
                        "instruction": spec.instruction,
                    }
                )
    finally:
        env.close()
    return rows


def probe_table(rows: list[dict]) -> list[dict]:
    """Success per probe with Wilson intervals (the scenes are shared)."""
    from progal.evaluation.metrics import wilson

    out = []
    for probe in PROBES:
        sel = [r for r in rows if r["probe"] == probe]
        if not sel:
            continue
        rate = wilson(sum(r["success"] for r in sel), len(sel))
        out.append(
            {
                "probe": probe,
                "n": rate.n,
                "success": rate.successes,
                "rate": rate.rate,
                "low": rate.low,
                "high": rate.high,
                "clarified": sum(r["clarified"] for r in sel),
            }
        )
    return out
