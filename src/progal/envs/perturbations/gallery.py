"""The perturbation gallery: one frame per sub-dimension and level from one seed.

A grid (``results/figures/perturbations.png``): one row per registered sub-dimension, the
nominal frame then levels 1-5, all from the same episode seed of one suite, at the policy
camera. Rows whose perturbation does not change the image show what it changes instead:
Language rows the rewritten instruction, joint drift/jitter rows the offset of the q_t the
policy reads (rad), the depth row the depth stream.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from progal.envs.perturbations.appearance import restore_nominal
from progal.envs.perturbations.registry import LEVELS, Perturbation, ordered
from progal.utils.io import atomic_save

TEXT_ROWS = ("language",)
READING_ROWS = ("robot/drift", "robot/jitter")


def _frame(env: Any, hooks: Perturbation | None, seed: int) -> tuple[dict, str]:
    restore_nominal(env)
    env.unwrapped.hooks = hooks
    obs, _ = env.reset(seed=seed)
    return obs, env.unwrapped.instruction


def _image(obs: dict, depth: bool) -> np.ndarray:
    cam = obs["sensor_data"]["base_camera"]
    if depth:
        z = cam["depth"][0, ..., 0].cpu().numpy().astype(float)
        return np.clip(z / 1500.0, 0, 1)
    return cam["rgb"][0].cpu().numpy()


def render_gallery(
    out: str | Path, suite: str = "object", seed: int = 0, resolution: int = 128
) -> Path:
    """Render the grid to ``out`` (PNG); return the path."""
    import gymnasium as gym
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import progal.envs.tasks  # noqa: F401  (registers the envs)
    from progal.envs.tasks import SUITES
    from progal.utils.render import setup_render_env

    setup_render_env()
    env = gym.make(
        SUITES[suite],
        obs_mode="rgb+depth+segmentation",
        render_backend="cpu",
        camera_resolution=resolution,
    )
    classes = ordered()
    fig, axes = plt.subplots(
        len(classes), 1 + len(LEVELS), figsize=(2.0 * (1 + len(LEVELS)), 2.0 * len(classes))
    )
    nominal_obs, nominal_text = _frame(env, None, seed)
    q_true = nominal_obs["agent"]["qpos"][0, :7].cpu().numpy()
    for row, cls in enumerate(classes):
        depth = cls.key == "sensor/depth"
        for col, level in enumerate((0, *LEVELS)):
            ax = axes[row, col]
            ax.set_xticks([])
            ax.set_yticks([])
            p = cls(level) if level else None
            obs, instruction = _frame(env, p, seed) if p else (nominal_obs, nominal_text)
            if cls.dimension in TEXT_ROWS:
                wrapped = "\n".join(textwrap.wrap(instruction, 26)[:11])
                ax.text(0.03, 0.97, wrapped, va="top", ha="left", fontsize=5.2, family="serif")
            elif cls.key in READING_ROWS:
                dq = obs["agent"]["qpos"][0, :7].cpu().numpy() - q_true
                ax.imshow(_image(obs, False))
                ax.text(
                    2,
                    resolution - 4,
                    f"|q_read - q| = {np.linalg.norm(dq):.3f} rad",
                    fontsize=5.5,
                    color="white",
                    backgroundcolor="black",
                )
            else:
                ax.imshow(_image(obs, depth), cmap="viridis" if depth else None, vmin=0, vmax=1)
            if row == 0:
                ax.set_title("nominal" if level == 0 else f"level {level}", fontsize=9)
            if col == 0:
                ax.set_ylabel(cls.key, fontsize=8)
            elif p is not None:
                ax.set_xlabel(cls.magnitude(level), fontsize=4.5)
    env.close()
    fig.suptitle(f"Perturbations: {suite} suite, seed {seed}, {resolution} px policy camera")
    fig.tight_layout(rect=(0, 0, 1, 0.985))
    path = atomic_save(out, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return path
