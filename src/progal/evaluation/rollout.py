"""Closed-loop rollouts of any policy in the ManiSkill suites, nominal or perturbed.

An :class:`Agent` wraps a trained policy for one episode at a time: ``reset(env)`` reads what a
deployed robot would have (the instruction ``env.unwrapped.instruction`` and the *nominal* camera
calibration ``env.unwrapped.policy_camera_params()``), ``act(obs)`` maps one image observation to a
chunk of actions. The loop renders only when the agent needs a new frame (the env runs in state mode
and ``env.unwrapped.observe()`` renders on demand, pixel-identical to an image-mode env; about 3x
fewer rendering milliseconds a step with 8-action chunks), executes the chunk open-loop, and stops
at success or at the suite's step limit. The outcome label (success / grounding / grasp / planning
fail) is the env's own (``env.unwrapped.outcome()``).

Scene seeds come from the blocks of :mod:`progal.seeds`: validation scenes for every
choice made during development, the evaluation block only for the final evaluation
(``final=True``), both disjoint from the demonstration seeds, so no evaluated scene was seen in
training (the Goal suite's layouts included).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np
from tqdm.auto import tqdm

from progal.seeds import (
    EVAL_SEED_BASE,
    VALIDATION_SEED_BASE,
    block_of,
    check_scene_seeds,
)

__all__ = ["EVAL_SEED_BASE", "VALIDATION_SEED_BASE", "evaluate", "run_episode"]


@dataclass
class AgentStep:
    """What an agent decides on one frame."""

    actions: np.ndarray  # (K, 7) in the controller's [-1, 1]
    entropy: float | None = None  # the ambiguity score on this frame (SACA H_t, or token entropy)
    clarify: bool = False  # abstain with [CLARIFY] instead of acting
    timing: dict[str, float] = field(default_factory=dict)  # ms per component on this frame


class Agent(Protocol):
    """``reset`` per episode, ``act`` per rendered frame; an agent may also define
    ``observe_step(obs)``, called with the (cheap, state-mode) observation after every
    control step, e.g. to track gripper events from q_t."""

    name: str

    def reset(self, env: Any) -> None: ...

    def act(self, obs: dict[str, Any]) -> AgentStep: ...


@dataclass
class EpisodeResult:
    suite: str
    seed: int
    perturbation: str | None
    success: bool
    outcome: str
    steps: int
    clarified: bool
    first_entropy: float | None
    instruction: str
    instruction_type: str
    frames: int
    wall_s: float
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def result_dict(self) -> dict[str, Any]:
        """The episode without its timings (wall clock, latency): the same seed and config
        give the same dict; timings are written apart."""
        d = {k: v for k, v in asdict(self).items() if k != "wall_s"}
        d["extra"] = {k: v for k, v in d["extra"].items() if k != "latency_ms"}
        return d


def make_eval_env(
    suite: str,
    resolution: int,
    perturbation: Any = None,
    render: str = "cpu",
    max_steps: int = 0,
):
    """A state-mode env that renders on demand (``observe``), with an optional perturbation.

    ``max_steps`` > 0 truncates every episode at that many env steps (``eval.max_steps``,
    :class:`progal.config.EvalConfig`; the smoke profile's cap), else at the suite's limit."""
    import gymnasium as gym

    import progal.envs.tasks  # noqa: F401  (registers the suites)
    from progal.envs.tasks import env_id
    from progal.utils.render import freeze_heap, keep_render_context, setup_render_env

    setup_render_env()
    keep_render_context(render)  # the next task's env reuses the compiled shaders
    freeze_heap()  # ManiSkill's gc.collect on each reconfigure and close skips what is loaded
    cap = {"max_episode_steps": min(max_steps, episode_limit(suite))} if max_steps else {}
    return gym.make(
        env_id(suite),
        obs_mode="state_dict",
        render_backend=render,
        camera_resolution=resolution,
        perturbation=perturbation,
        **cap,
    )


def executable(actions: np.ndarray, closed: bool, execute: int | None) -> np.ndarray:
    """The part of a predicted chunk that runs before the next frame, for every model alike.

    The gripper command is binarised (the expert's commands are -1 / +1; a regressed value
    near 0 would half-close the fingers), and the chunk stops right after the first gripper
    event (close when open, open when closed): the event ends the sub-goal, so the next
    action needs a new observation (and, for ProGAL, the next s_t).
    """
    acts = np.asarray(actions, dtype=np.float32)[:execute].copy()
    acts[:, 6] = np.where(acts[:, 6] < 0, -1.0, 1.0)
    flips = np.flatnonzero((acts[:, 6] < 0) != closed)
    return acts[: flips[0] + 1] if len(flips) else acts


def episode_limit(suite: str) -> int:
    """The suite's step limit (Long: 400, the others: 200), the one the demos were recorded
    under. Read from the task table, not from ``env.spec``: ManiSkill's ``TimeLimitWrapper``
    leaves ``spec`` None, and an earlier fallback to 200 cut Long episodes at half their time
    (every result made before that fix was rerun)."""
    from progal.envs.tasks import MAX_EPISODE_STEPS

    return MAX_EPISODE_STEPS[suite]


def run_episode(
    env: Any,
    agent: Agent,
    seed: int,
    options: dict | None = None,
    execute: int | None = None,
    until: Any = None,
) -> EpisodeResult:
    """One closed-loop episode; the agent sees only rendered observations and q_t.

    ``execute``: how many actions of each predicted chunk run before the next frame
    (None: the whole chunk, open-loop). ``until(env) -> bool``: stop early once it holds
    (CAB scores the pick, so its episodes end at the first grasp).
    """
    u = env.unwrapped
    t0 = time.perf_counter()
    obs, _ = env.reset(seed=seed, options=options or {})
    agent.reset(env)
    observe_step = getattr(agent, "observe_step", None)
    if observe_step:
        observe_step(obs)
    limit = episode_limit(u.SUITE)
    steps, frames, clarified, first_entropy = 0, 0, False, None
    latency: dict[str, list[float]] = {}
    done, closed = False, False  # the gripper starts open
    while steps < limit and not done:
        t_render = time.perf_counter()
        frame = u.observe()
        t_agent = time.perf_counter()
        decision = agent.act(frame)
        t_done = time.perf_counter()
        frames += 1
        stamp = {"render_ms": 1e3 * (t_agent - t_render), "agent_ms": 1e3 * (t_done - t_agent)}
        for k, v in {**decision.timing, **stamp}.items():
            latency.setdefault(k, []).append(float(v))
        if first_entropy is None and decision.entropy is not None:
            first_entropy = float(decision.entropy)
        if decision.clarify:
            clarified = True
            break
        for action in executable(decision.actions, closed, execute):
            closed = bool(action[6] < 0)
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            if observe_step:
                observe_step(obs)
            if bool(terminated) or bool(truncated) or steps >= limit:
                done = True
                break
            if until is not None and until(env):
                done = True
                break
    info = u.get_info()
    return EpisodeResult(
        suite=u.SUITE,
        seed=int(seed),
        perturbation=getattr(u.hooks, "name", None) if u.hooks else None,
        success=bool(info["success"]) and not clarified,
        outcome="clarify" if clarified else u.outcome(),
        steps=steps,
        clarified=clarified,
        first_entropy=first_entropy,
        instruction=u.instruction,
        instruction_type=u.episode.instruction_type,
        frames=frames,
        wall_s=time.perf_counter() - t0,
        extra={
            "latency_ms": {k: float(np.mean(v)) for k, v in latency.items()},
            **_agent_extra(agent),
        },
    )


def _agent_extra(agent: Any) -> dict[str, Any]:
    """The agent's own additions to the record: its ``episode_extra()`` where it has one
    (the self-calibration's: which calibration the GSM used and why)."""
    extra = getattr(agent, "episode_extra", None)
    return dict(extra()) if callable(extra) else {}


def evaluate(
    agent: Agent,
    suite: str,
    episodes: int,
    *,
    seed: int = 0,
    resolution: int = 128,
    perturbation: Any = None,
    progress: bool = True,
    execute: int | None = None,
    seed_base: int = VALIDATION_SEED_BASE,
    final: bool = False,
    max_steps: int = 0,
) -> list[EpisodeResult]:
    """``episodes`` rollouts on seeds ``seed_base + 10_000 * seed + i``: validation scenes by
    default; :data:`EVAL_SEED_BASE` only with ``final=True``, the final evaluation's call
    (:func:`progal.seeds.check_scene_seeds`). ``max_steps``: :func:`make_eval_env`'s cap."""
    seeds = [seed_base + 10_000 * seed + i for i in range(episodes)]
    check_scene_seeds(seeds, block_of(seed_base), final=final)
    env = make_eval_env(suite, resolution, perturbation, max_steps=max_steps)
    results = []
    try:
        for s in tqdm(seeds, desc=f"{agent.name} {suite}", disable=not progress, leave=False):
            results.append(run_episode(env, agent, s, execute=execute))
    finally:
        env.close()
    return results
