"""Seconds per Base OFT training step (batch 128, one thread) with raw and standardised q_t,
on real rows of the profile's training arrays (3 warm-up steps, 20 timed).

Usage: python scripts/diagnostics/oft_step_time.py
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch

from progal.models.configuration import variant_config
from progal.models.modeling import make_policy
from progal.training.trainer import seed_everything


def main() -> None:
    torch.set_num_threads(1)
    path = "results/default/cache/train_arrays_learned.pt"
    a = torch.load(path, mmap=True, weights_only=False)
    idx = torch.randperm(len(a["q"]), generator=torch.Generator().manual_seed(0))[: 128 * 23]
    rows = {"tokens": a["tokens"][idx], "proprio": a["q"][idx], "instr_id": a["instr_id"][idx],
            "actions": a["actions"][idx]}  # fmt: skip
    res = {}
    for norm in (False, True):
        seed_everything(0)
        p = make_policy(variant_config("base_oft", dim=64, chunk=8, token_dim=77))
        p.set_instructions(a["instructions"])
        if norm:
            p.set_input_stats(a["q"][::10])
        opt = torch.optim.AdamW(p.parameters(), lr=1e-3)
        for i in range(23):
            if i == 3:
                t0 = time.perf_counter()
            loss, _ = p({k: v[i * 128 : (i + 1) * 128] for k, v in rows.items()})
            opt.zero_grad()
            loss.backward()
            opt.step()
        res["standardised" if norm else "raw"] = round((time.perf_counter() - t0) / 20, 4)
    load = Path("/proc/loadavg").read_text().split()[:3]
    print(json.dumps({"seconds_per_step_batch128_1thread": res, "load_average": load}))


if __name__ == "__main__":
    main()
