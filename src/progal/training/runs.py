"""One training run of a (variant, seed): the checkpoint directory and the training itself.

Layout: ``results/<profile>/checkpoints/<variant>/seed<S>/`` (:func:`run_dir`) holds
``policy.pt`` (the final policy with its resolved config and commit), ``train_state.pt`` (for
resume), ``train.json`` (last losses, steps, number of samples; its training and wall seconds
in ``train.timing.json``), ``losses.jsonl`` (the loss curve: a row every ``train.log_every``
steps, :class:`progal.training.trainer.LossLog`) and ``run.json`` (profile, config, machine).

Shared by ``progal train`` (:mod:`progal.training.commands`) and the sweep
(:mod:`progal.training.sweep`), which both sit above it in the import layers: neither imports the
other for it. Heavy imports (torch, the models) stay inside :func:`train_variant`, so that the
command line imports this module without them.
"""

from __future__ import annotations

import time
from pathlib import Path

from progal.config import write_run_record
from progal.utils.io import read_record, write_record
from progal.utils.lock import folder_lock

CHUNK = 8  # action-chunk length stored in the arrays (>= every variant's chunk)

#: Torch intra-op threads of every policy training (the sweep's, the final runs', the
#: plateau records') and of the backbone's pretraining and batched passes over the demos
#: (``progal arrays``: the tokens, the GSM and the instruction embeddings). Fixed here, not
#: taken from the cores
#: Snakemake grants a job (``OMP_NUM_THREADS``): the float reductions, and so the weights'
#: bits, depend on the thread count, and a run on one core must give the checkpoints a run
#: on two does. One thread per training lets two trainings share the two cores; the
#: pretraining is one job on the critical path, so it takes two. (The rollouts, the demos and
#: the theory checks run single-threaded already.)
TRAIN_THREADS = 1
BACKBONE_THREADS = 2


def run_dir(profile, variant: str, seed: int) -> Path:
    return profile.results_dir / "checkpoints" / variant / f"seed{seed}"


def train_variant(
    profile,
    variant: str,
    seed: int,
    out: Path,
    tcfg=None,
    snapshots: tuple[int, ...] = (),
    demos_fraction: float = 1.0,
    origin: Path | None = None,
    **overrides,
) -> dict:
    """Train ``variant`` (with config ``overrides``) on the profile's arrays into ``out``:
    ``policy.pt``, ``train_state.pt`` (resume), ``train.json`` and ``run.json``, and a
    ``policy_s<N>.pt`` at every step count N of ``snapshots`` (a learning curve along one run).
    ``demos_fraction`` < 1 trains on a seeded subset of the demo episodes
    (:func:`progal.training.data.episode_subset`, the data axis of ``progal plateau-curve``).
    ``origin``: the sweep point whose finished run ``out`` started from
    (:func:`progal.training.sweep.start_from_sweep`), recorded in train.json as
    ``started_from``. Returns the train.json summary. Shared by ``progal train`` and the sweep."""
    import dataclasses

    import torch

    from progal.models.checkpoint import save_checkpoint
    from progal.models.configuration import detector_of, variant_config
    from progal.models.modeling import make_policy
    from progal.training.data import (
        data_key_of,
        episode_subset,
        policy_inputs,
        training_arrays,
    )
    from progal.training.trainer import seed_everything, train

    cfg = variant_config(variant, **overrides)
    tcfg = tcfg or profile.train
    torch.set_num_threads(TRAIN_THREADS)  # fixed, whatever the job's cores: same bits
    arrays = training_arrays(profile, chunk=CHUNK, detector=detector_of(cfg))
    arrays = episode_subset(arrays, demos_fraction)
    if cfg.encoder == "backbone" and "tokens" in arrays:  # the profile's backbone's width
        overrides = {**overrides, "token_dim": int(arrays["tokens"].shape[-1])}
        cfg = variant_config(variant, **overrides)
    data = policy_inputs(arrays, cfg)
    # one writer per run folder: two trainings into it would both resume from one state and
    # append every loss row twice (progal.utils.lock)
    with folder_lock(out, "training run"):
        seed_everything(seed)
        policy = make_policy(cfg)
        policy.prepare(arrays, fit_stats=True)  # statistics saved with the weights (rollouts)
        meta = {
            "config": cfg.to_dict(),
            "name": f"{variant}/seed{seed}",
            "train": dataclasses.asdict(tcfg),
            "data": arrays["source"],
        }
        t0 = time.perf_counter()
        provenance = {
            "seed": seed,
            "profile": profile.name,
            "train": dataclasses.asdict(tcfg),
            "data": arrays["source"],
        }
        for n in sorted(x for x in snapshots if x < tcfg.steps):
            snap = out / f"policy_s{n}.pt"
            if snap.exists():
                continue
            train(policy, data, tcfg, seed, out / "train_state.pt", meta, stop_at=n)
            save_checkpoint(snap, policy, variant=variant, **provenance, steps=n)
        result = train(policy, data, tcfg, seed, out / "train_state.pt", meta)
        done = [out / "policy.pt", out / "train.json"]
        if result.resumed_from == result.steps and origin is None and all(map(Path.exists, done)):
            # a finished run, rerun: nothing trained, so its record is kept as it is (it used
            # to be rewritten with resumed_from = the last step)
            print(f"[progal] {variant} seed {seed}: already trained to {result.steps} steps")
            return read_record(out / "train.json")
        save_checkpoint(out / "policy.pt", policy, variant=variant, **provenance)
        n = len(data["actions"])
        summary = {
            "variant": variant,
            "seed": seed,
            "steps": result.steps,
            "resumed_from": result.resumed_from,
            "samples": n,
            "demos": int(torch.unique(arrays["episode"]).numel()),
            "data_key": data_key_of(arrays.get("source")),
            "lr": tcfg.lr,
            "batch_size": tcfg.batch_size,
            "final_losses": result.final_losses,
            "overrides": overrides,
            "train_seconds": round(result.seconds, 1),
            "wall_seconds": round(time.perf_counter() - t0, 1),
        }
        if origin is not None:
            from progal.config import repo_relative

            summary["started_from"] = repo_relative(origin)
        write_record(out / "train.json", summary)  # the seconds to train.timing.json
        write_run_record(out, cfg, profile=profile.to_dict(), seed=seed)
        print(
            f"[progal] {variant} seed {seed}: {result.steps} steps on {n} samples in "
            f"{result.seconds:.0f} s; losses {result.final_losses}"
        )
        return summary
