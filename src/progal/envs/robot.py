"""``panda_lite``: the Panda with its collision meshes as visual meshes (cheap frames).

Departure from the paper (LIBERO renders the Panda's full visual meshes): on the CPU renderer
the Panda's 135k-triangle visual meshes take most of a frame (on the 2-core CPU: 66 ms a frame
with them, 7 ms without). ``panda_lite`` has the same kinematics, dynamics, collision shapes and
controllers as ManiSkill's ``panda`` (it subclasses it); only the URDF's ``<visual>`` meshes
are replaced by the collision meshes (2.3k triangles, the same shapes coarser), coloured
white/grey like the real arm. The arm stays visible (it occludes objects as before), and every
model sees the same frames, so the comparison between models is unaffected.

The URDF is derived at import time from the installed ManiSkill asset (paths made absolute)
and written atomically into a cache directory; nothing is copied into this repository.
"""

from __future__ import annotations

import hashlib
import re
import tempfile
from pathlib import Path

from mani_skill import PACKAGE_ASSET_DIR
from mani_skill.agents.registration import register_agent
from mani_skill.agents.robots.panda.panda import Panda

from progal.utils.io import atomic_write_text

PANDA_DIR = Path(PACKAGE_ASSET_DIR) / "robots" / "panda"
_WHITE = "0.92 0.92 0.92 1"
_DARK = "0.25 0.25 0.27 1"
_DARK_LINKS = ("link7", "hand", "finger", "link0")


def lite_urdf_text(source: str, asset_dir: Path) -> str:
    """Replace each visual ``meshes/visual/X.glb`` by ``meshes/collision/X.stl`` with a colour."""

    def swap(m: re.Match) -> str:
        name = m.group(1)
        rgba = _DARK if name in _DARK_LINKS else _WHITE
        mesh = asset_dir / "franka_description" / "meshes" / "collision" / f"{name}.stl"
        return (
            f'<mesh filename="{mesh}"/>\n      </geometry>\n'
            f'      <material name="lite_{name}"><color rgba="{rgba}"/></material>'
        )

    pattern = r'<mesh filename="franka_description/meshes/visual/(\w+)\.glb"/>\s*</geometry>'
    text, n = re.subn(pattern, swap, source)
    if n == 0:
        raise RuntimeError("panda_v2.urdf has no visual meshes to replace: ManiSkill changed?")
    return text.replace(
        'filename="franka_description/', f'filename="{asset_dir}/franka_description/'
    )


def lite_urdf_path() -> Path:
    """The derived URDF (written once per ManiSkill install)."""
    source = (PANDA_DIR / "panda_v2.urdf").read_text()
    text = lite_urdf_text(source, PANDA_DIR)
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / "progal-assets" / f"panda_lite_{digest}.urdf"
    if not path.exists():
        atomic_write_text(path, text)
    return path


@register_agent()
class PandaLite(Panda):
    """ManiSkill's Panda with collision meshes as visuals (module docstring)."""

    uid = "panda_lite"
    urdf_path = str(lite_urdf_path())
