"""The render environment SAPIEN needs, and a check that it can render.

SAPIEN 3 renders through Vulkan. On a machine without a GPU it needs Mesa's lavapipe with
``VK_KHR_external_semaphore_fd`` (Mesa >= 24.3; Debian 12's own 22.3 lacks it). ManiSkill builds
render materials for every actor even with ``render_backend="none"``, so without a device even
state-only environments fail; :func:`check_render_device` turns that into one clear line.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

FIX_HINT = (
    "no Vulkan render device: run './reproduce.sh doctor' as root to install Mesa's lavapipe "
    "(Debian 12: apt-get install -t bookworm-backports mesa-vulkan-drivers libvulkan1; "
    "Debian 13: apt-get install mesa-vulkan-drivers libvulkan1)"
)


class NoRenderDeviceError(RuntimeError):
    """SAPIEN found no Vulkan device that it can render with."""


@dataclass(frozen=True)
class RenderDevice:
    name: str
    kind: str  # "cpu" (lavapipe) or "cuda"
    summary: str


def setup_render_env() -> None:
    """Give the Vulkan loader a private XDG_RUNTIME_DIR (mode 700) and one LP thread default."""
    if not os.environ.get("XDG_RUNTIME_DIR") or not Path(os.environ["XDG_RUNTIME_DIR"]).is_dir():
        path = Path(tempfile.gettempdir()) / f"progal-xdg-{os.getuid()}"
        path.mkdir(mode=0o700, exist_ok=True)
        path.chmod(0o700)
        os.environ["XDG_RUNTIME_DIR"] = str(path)


#: The render systems :func:`keep_render_context` holds, one per render backend.
_KEPT: dict[str, object] = {}


def keep_render_context(backend: str) -> None:
    """Hold one SAPIEN render system for the life of the process, so that compiled shaders
    outlive each environment.

    SAPIEN frees its Vulkan context, and with it every compiled shader pipeline, when its last
    render system dies. A process that closes one env before it makes the next (every
    evaluation task does: one env per (suite, perturbation)) then compiles them all again for
    the next env's first picture: measured on lavapipe at 6.5-6.8 s, against 0.01-0.02 s with
    a render system kept. The image baselines' perturbation jobs spent most of their CPU time
    there (ProGAL's did not: its agent holds the previous env until the next reset). The kept
    system holds no scene, and pictures are the same bytes with it or without it (tested).
    ``backend`` "none" renders nothing and keeps nothing."""
    if backend == "none" or backend in _KEPT:
        return
    import sapien
    from mani_skill.envs.utils.system.backend import parse_sim_and_render_backend

    device = parse_sim_and_render_backend("physx_cpu", backend).render_device
    _KEPT[backend] = sapien.render.RenderSystem(device)


_ENVS_MADE = [0]


def freeze_heap() -> None:
    """Spare ManiSkill's garbage collections the process's long-lived objects (``gc.freeze``).

    ManiSkill runs a full ``gc.collect()`` whenever an env reconfigures or closes
    (``BaseEnv._clear``). With torch, the planner's sentence encoder and a policy loaded, each
    took 0.56 s on the 2-core CPU: 27 of the 98 s of the smoke profile's ProGAL perturbation
    job went there (48 calls, one env per task; cProfile). Frozen objects are never scanned.

    Called as each env is made, this freezes once: as the process makes its second env. By then
    its first task has loaded what loads lazily (the sentence encoder, the detector), and one
    collection has freed the garbage. What else it freezes is the first env, which an agent
    holds until its next reset, so that env is never freed: one env, once. Freezing at every
    env instead froze each previous env in turn, and the smoke job's peak memory grew by
    130 MB over 24 tasks. Nothing computed depends on it: rows and pictures are the same
    bytes."""
    import gc

    _ENVS_MADE[0] += 1
    if _ENVS_MADE[0] == 2:
        gc.collect()
        gc.freeze()


def check_render_device(prefer: str = "auto") -> RenderDevice:
    """Return the device SAPIEN renders with, or raise :class:`NoRenderDeviceError`.

    ``prefer``: "auto" (a CUDA device when SAPIEN finds one, else the CPU), "cpu" or "cuda".
    """
    setup_render_env()
    import sapien

    try:
        summary = sapien.render.get_device_summary()
    except RuntimeError as err:
        raise NoRenderDeviceError(f"{FIX_HINT}. SAPIEN said: {err}") from err
    order = {"auto": ["cuda", "cpu"], "cpu": ["cpu"], "cuda": ["cuda"]}[prefer]
    errors = []
    for kind in order:
        try:
            device = sapien.Device(kind)
            sapien.render.RenderSystem(device)
            return RenderDevice(name=device.name, kind=kind, summary=summary.strip())
        except Exception as err:  # SAPIEN raises RuntimeError with varying text
            errors.append(f"{kind}: {err}")
    raise NoRenderDeviceError(f"{FIX_HINT}. SAPIEN said: {'; '.join(errors)}")
