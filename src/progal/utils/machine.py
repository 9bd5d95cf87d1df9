"""The machine a timing comes from, in words (latency and bench results record it)."""

from __future__ import annotations

from pathlib import Path


def machine() -> str:
    """The machine the timings come from, in words."""
    import os
    import platform

    model = platform.processor() or "cpu"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} logical CPUs, {platform.system()} {platform.release()}"
