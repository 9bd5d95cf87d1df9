"""The points at which a perturbation changes an episode.

The envs of :mod:`progal.envs.tasks` take ``perturbation=`` at ``gym.make`` time: None (the
nominal episode, nothing changes), a string such as ``"camera/viewpoint:3"`` (resolved by
:func:`progal.envs.perturbations.resolve_hooks`), or any object with the hook methods below.
The base env calls them at fixed points, always in this order within one episode:

1. ``on_episode_spec(spec, rng) -> spec``: in ``reset``, after the :class:`EpisodeSpec` is
   sampled (or given through ``options={"episode": spec}``) and before the scene is set up
   from it. Layout perturbations (distractors, target-pose shift) act here.
2. ``on_instruction(text, rng) -> text``: right after, on the spec's instruction; the
   returned text is what ``env.unwrapped.instruction`` reports (Language).
3. ``on_episode(env, rng)``: at the end of ``_initialize_episode``, when objects, robot and
   camera are in their nominal state: camera pose / FOV, lights, materials, robot qpos
   (Camera, Light, Background, Robot init). The nominal calibration was recorded before it
   (``env.unwrapped.policy_camera_params()``). With ``render_backend="none"`` there are no
   sensors or lights: guard such code with ``env.unwrapped.can_render``.
4. ``on_obs(env, obs, rng) -> obs``: on every observation returned by ``reset`` and ``step``
   (sensor noise on rgb/depth, joint jitter on q_t).

``rng`` is one :class:`numpy.random.Generator` per episode, made by :func:`episode_rng` from
the episode seed and the perturbation's name, shared by the four calls in the order above,
so that a perturbed episode replays exactly from its seed. :class:`IdentityHooks` is a base
class whose methods change nothing; a perturbation overrides the hooks it needs.

This module is the protocol only, below the perturbation package that implements it (whose
registry subclasses :class:`IdentityHooks`); turning a name into hooks is the package's own
:func:`~progal.envs.perturbations.resolve_hooks`, so nothing here imports a perturbation.
"""

from __future__ import annotations

import hashlib
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from progal.envs.episode import EpisodeSpec


@runtime_checkable
class EpisodeHooks(Protocol):
    """What a perturbation implements (all four methods; see the module docstring)."""

    name: str

    def on_episode_spec(self, spec: EpisodeSpec, rng: np.random.Generator) -> EpisodeSpec: ...

    def on_instruction(self, text: str, rng: np.random.Generator) -> str: ...

    def on_episode(self, env: Any, rng: np.random.Generator) -> None: ...

    def on_obs(self, env: Any, obs: Any, rng: np.random.Generator) -> Any: ...


class IdentityHooks:
    """Hooks that change nothing; subclass and override what a perturbation changes."""

    name = "identity"

    def on_episode_spec(self, spec: EpisodeSpec, rng: np.random.Generator) -> EpisodeSpec:
        return spec

    def on_instruction(self, text: str, rng: np.random.Generator) -> str:
        return text

    def on_episode(self, env: Any, rng: np.random.Generator) -> None:
        return None

    def on_obs(self, env: Any, obs: Any, rng: np.random.Generator) -> Any:
        return obs


def episode_rng(seed: int, name: str) -> np.random.Generator:
    """The perturbation rng of one episode: from the episode seed and the perturbation name
    (a stable hash, not Python's salted ``hash``)."""
    digest = int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little")
    return np.random.default_rng(np.random.SeedSequence([int(seed), digest]))
