"""One evaluator over (variant, seed, suite, dimension, sub-dimension, level, episode).

Cells (:class:`Cell`) are planned per benchmark from the profile's sizes, run in worker
processes (one env per (suite, perturbation) task, one agent per worker), and written as one
tidy row per episode to ``<out>/<policy>/seed<k>.jsonl``:

- **resume**: a rerun reads the rows already there and reruns only the tasks with a missing
  cell, each whole (a task's episodes share one env, as in an unbroken run), appending only what is
  missing, so a resumed or extended run writes the rows an unbroken one would; a row is
  appended with one ``write`` of a whole line and flushed, and a torn last line (a killed
  run) is cut off before anything is appended, so a file never half-holds a row and never
  holds a cell twice;
- **one checkpoint and config per file**: every row carries the checkpoint's sha256 and the
  config hash; rows of another checkpoint in the file are refused, never pooled;
- **determinism**: a finished file is rewritten in cell order (atomic rename), so the same
  seed and config give the same bytes whatever the worker count; wall-clock timings go to a
  separate ``seed<k>.timing.jsonl``.

Scene seeds come from the split's block (:mod:`progal.seeds`). The nominal benchmark runs
``episodes_per_cell`` episodes in every suite (the profile's ``eval.episodes_per_cell``, "per
(variant, seed, suite)"), on the scenes and in the order of ``progal rollout``
(:func:`progal.evaluation.rollout.evaluate`: seed ``i`` of each suite in one env), so each suite
holds the same number. Episode ``i`` of every perturbation has the same scene seed, and its
suite rotates with ``i`` and the perturbation's place in the full list, so that few episodes per
cell still reach every suite. The design is
paired by seed, not by scene: one sub-dimension's levels fall on different suites (with 2
episodes per cell, each (sub-dimension, level) holds two of the four suites), so a per-level
comparison within one sub-dimension is confounded with the suite. Pooled over the 24
sub-dimensions every level holds each suite equally often, which is what the per-level
figures read.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from progal.config import ConfigError
from progal.utils.io import atomic_write_text

BENCHMARKS = ("nominal", "perturbations")
ROW_VERSION = 1


@dataclass(frozen=True, order=True)
class Cell:
    """One episode to run: its place in the benchmark and its scene."""

    benchmark: str
    seed: int
    perturbation: str  # "" = nominal; else "dimension/sub:level"
    episode: int
    suite: str
    scene_seed: int

    @property
    def key(self) -> str:
        # a nominal episode index repeats in every suite; a perturbation's names one suite
        where = f"|{self.suite}" if self.benchmark == "nominal" else ""
        return f"{self.benchmark}|{self.seed}|{self.perturbation}|{self.episode}{where}"

    @property
    def task(self) -> tuple[str, str]:
        return (self.suite, self.perturbation)


def plan_cells(
    benchmark: str,
    seeds: Iterable[int],
    episodes_per_cell: int,
    split_base: int,
    *,
    only: str | None = None,
    levels: Iterable[int] | None = None,
) -> list[Cell]:
    """The cells of ``benchmark`` (module docstring); ``only`` keeps perturbations whose name
    starts with it (a dimension, ``camera``, or a sub-dimension, ``camera/viewpoint``);
    ``levels`` keeps those levels of each (the profile's ``eval.perturbation_levels``)."""
    from progal.envs.episode import SUITE_NAMES
    from progal.envs.perturbations import perturbation_names

    if benchmark not in BENCHMARKS:
        raise ConfigError(f"benchmark {benchmark!r}: choose one of {BENCHMARKS}")
    if episodes_per_cell < 1:
        raise ConfigError(f"episodes per cell = {episodes_per_cell}: give at least 1")
    names = [""] if benchmark == "nominal" else perturbation_names()
    # a perturbation's place in the full list spreads its episodes over the suites, so a
    # filtered plan (``only``, ``levels``) holds the full plan's cells, suites and scenes
    # included, and rows of the two may share a file
    place = {name: k for k, name in enumerate(names)}
    if levels is not None and benchmark != "nominal":
        keep = {int(lv) for lv in levels}
        names = [n for n in names if int(n.rsplit(":", 1)[1]) in keep]
    if only:
        names = [n for n in names if n.startswith(only)]
        if not names:
            raise ConfigError(
                f"--only {only!r} matches no perturbation (progal perturbations list)"
            )
    cells = []
    for seed in seeds:
        for name in names:
            for i in range(episodes_per_cell):
                scene = split_base + 10_000 * int(seed) + i
                if benchmark == "nominal":  # every suite, each its episodes_per_cell
                    cells += [Cell(benchmark, int(seed), name, i, s, scene) for s in SUITE_NAMES]
                    continue
                suite = SUITE_NAMES[(i + place[name]) % len(SUITE_NAMES)]
                cells.append(Cell(benchmark, int(seed), name, i, suite, scene))
    return sorted(cells)


def config_hash(config: dict) -> str:
    text = json.dumps(config, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class RowFile:
    """The append-only, resumable row file of one (policy, seed) (module docstring); ``key``:
    the field naming a row (a cell's key here, an instruction's id in CAB's row log)."""

    def __init__(self, path: Path, identity: dict[str, str], key: str = "key") -> None:
        self.path = path
        self.key = key
        self.timing = path.with_suffix(".timing.jsonl")
        self.identity = identity
        self.rows: dict[str, dict] = {}
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.exists():
            self._load()

    def _load(self) -> None:
        data = self.path.read_bytes()
        whole = data[: data.rfind(b"\n") + 1]
        if len(whole) != len(data):  # a torn last line from a killed run
            with open(self.path, "r+b") as f:
                f.truncate(len(whole))
        for n, line in enumerate(whole.decode().splitlines(), 1):
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                raise ConfigError(
                    f"{self.path}:{n} is not a JSON row: the file is corrupt; move it away "
                    "and rerun (completed rows are rerun)"
                ) from None
            for k, v in self.identity.items():
                if row.get(k) != v:
                    raise ConfigError(
                        f"{self.path} holds rows with {k}={row.get(k)!r}, not {v!r}: results of "
                        "another checkpoint or config are never pooled; move the file away "
                        "or pass another --out"
                    )
            self.rows.setdefault(row[self.key], row)

    def append(self, row: dict, timing: dict) -> None:
        line = json.dumps({**row, **self.identity}, sort_keys=True) + "\n"
        with open(self.path, "a") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())
        with open(self.timing, "a") as f:
            f.write(json.dumps({self.key: row[self.key], **timing}, sort_keys=True) + "\n")
        self.rows[row[self.key]] = {**row, **self.identity}

    def canonical(self) -> None:
        """Rewrite the file in cell order (same bytes for any worker count and interruption)."""
        rows = sorted(
            self.rows.values(),
            key=lambda r: (r["perturbation"], r["episode"], r.get("suite", "")),
        )
        atomic_write_text(self.path, "".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))


def episode_row(cell: Cell, result: Any, privileged: bool) -> tuple[dict, dict]:
    """A result as (tidy row, timing row)."""
    dim, _, rest = cell.perturbation.partition("/")
    sub, _, level = rest.partition(":")
    row = {
        "version": ROW_VERSION,
        "key": cell.key,
        **{k: v for k, v in asdict(cell).items()},
        "dimension": dim or "nominal",
        "sub": sub or "",
        "level": int(level) if level else 0,
        "success": bool(result.success),
        "outcome": result.outcome,
        "steps": int(result.steps),
        "frames": int(result.frames),
        "clarified": bool(result.clarified),
        "first_entropy": result.first_entropy,
        "instruction": result.instruction,
        "instruction_type": result.instruction_type,
        "privileged": privileged,
    }
    return row, {"wall_s": result.wall_s, "latency_ms": result.extra.get("latency_ms", {})}


# --- workers -------------------------------------------------------------------------------

_AGENTS: dict[tuple, Any] = {}


@dataclass(frozen=True)
class AgentSpec:
    """How a worker builds the agent: a checkpoint of a variant, or a protocol class."""

    name: str
    checkpoint: str | None = None
    policy: str | None = None
    backbone: str | None = None
    recalibrated: bool = False


def build_agent(spec: AgentSpec) -> Any:
    key = (spec.name, spec.checkpoint, spec.policy, spec.recalibrated)
    if key not in _AGENTS:
        import torch

        torch.set_num_threads(1)
        if spec.policy:
            from progal.evaluation.protocol import ProtocolAgent, load_policy

            _AGENTS[key] = ProtocolAgent(load_policy(spec.policy), spec.name)
        else:
            from progal.evaluation.agents import make_agent
            from progal.models.checkpoint import load_checkpoint

            policy, _ = load_checkpoint(spec.checkpoint)
            _AGENTS[key] = make_agent(policy, spec.name, spec.recalibrated, spec.backbone)
    return _AGENTS[key]


def run_task(args: tuple[AgentSpec, list[Cell], int, bool, int]) -> list[tuple[Cell, Any, bool]]:
    """Run the cells of one (suite, perturbation) task in one env; return their results."""
    from progal.envs.perturbations import make_perturbation
    from progal.evaluation.rollout import make_eval_env, run_episode
    from progal.seeds import block_of, check_scene_seeds

    spec, cells, resolution, final, max_steps = args
    suite, name = cells[0].task
    check_scene_seeds([c.scene_seed for c in cells], block_of(cells[0].scene_seed), final=final)
    agent = build_agent(spec)
    perturbation = make_perturbation(name, recalibrated=spec.recalibrated) if name else None
    env = make_eval_env(suite, resolution, perturbation, max_steps=max_steps)
    try:
        privileged = bool(getattr(agent, "privileged", False))
        return [(c, run_episode(env, agent, c.scene_seed), privileged) for c in cells]
    finally:
        env.close()


def tasks_of(cells: list[Cell]) -> Iterator[list[Cell]]:
    groups: dict[tuple, list[Cell]] = {}
    for c in cells:
        groups.setdefault((c.seed, *c.task), []).append(c)
    yield from (groups[k] for k in sorted(groups))


def run_cells(spec: AgentSpec, cells: list[Cell], out: Path, identity: dict[str, str], **kw: Any):
    """:func:`_run_cells` holding ``out``'s write lock: a second evaluation into the same
    folder is refused in one line (it used to run every missing cell again beside the first,
    doing the work twice; :mod:`progal.utils.lock`)."""
    from progal.utils.lock import folder_lock

    with folder_lock(out, "evaluation folder"):
        return _run_cells(spec, cells, out, identity, **kw)


def _run_cells(
    spec: AgentSpec,
    cells: list[Cell],
    out: Path,
    identity: dict[str, str],
    *,
    workers: int = 1,
    resolution: int = 128,
    final: bool = False,
    progress: bool = True,
    extra: dict | None = None,
    max_steps: int = 0,
) -> dict[int, RowFile]:
    """Run every missing cell, appending rows as they finish; return the row files per seed.
    ``extra``: fields written into every new row (e.g. the git commit that ran it);
    ``max_steps``: the profile's episode cap (:func:`progal.evaluation.rollout.make_eval_env`)."""
    from tqdm.auto import tqdm

    extra = extra or {}
    files = {s: RowFile(out / f"seed{s}.jsonl", identity) for s in sorted({c.seed for c in cells})}
    # a task with a missing cell reruns whole: its episodes share one env, so a missing
    # episode runs after its task's earlier ones, as in an unbroken run (since every reset
    # builds a new scene, an episode no longer depends on them: this is the second guard);
    # rows already recorded are kept, and a rerun that disagrees with them is reported
    pending = {(c.seed, *c.task) for c in cells if c.key not in files[c.seed].rows}
    groups = [g for g in tasks_of(cells) if (g[0].seed, *g[0].task) in pending]
    jobs = [(spec, group, resolution, final, max_steps) for group in groups]
    bar = tqdm(total=sum(map(len, groups)), desc=spec.name, disable=not progress, leave=False)
    disagree = []
    pool = None
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp

        pool = mp.get_context("spawn").Pool(min(workers, len(jobs)))
    try:
        results = pool.imap_unordered(run_task, jobs) if pool else map(run_task, jobs)
        for batch in results:
            for cell, result, privileged in batch:
                row, timing = episode_row(cell, result, privileged)
                recorded = files[cell.seed].rows.get(cell.key)
                if recorded is None:
                    files[cell.seed].append({**row, **extra}, timing)
                elif any(recorded.get(k) != v for k, v in row.items()):
                    disagree.append(cell.key)
                bar.update(1)
        if pool is not None:
            pool.close()
    finally:
        if pool is not None:
            pool.terminate()  # an interrupted run leaves no orphan worker
            pool.join()
        bar.close()
    for f in files.values():
        f.canonical()
    if disagree:
        import sys

        print(
            f"[progal] warning: {len(disagree)} recorded rows differ from their rerun (the "
            f"recorded ones are kept): {', '.join(disagree[:5])}",
            file=sys.stderr,
        )
    return files


def summarise(rows: list[dict]) -> list[dict]:
    """Success per dimension (Wilson 95%), then the two totals: ``micro`` (every episode
    weighted alike, LIBERO-Plus's total) and ``mean of dimensions`` (each dimension alike)."""
    from progal.evaluation.metrics import wilson

    by_dim: dict[str, list[bool]] = {}
    for r in rows:
        by_dim.setdefault(r["dimension"], []).append(bool(r["success"]))
    out = []
    for dim in sorted(by_dim):
        wins = by_dim[dim]
        rate = wilson(sum(wins), len(wins))
        out.append(
            {
                "dimension": dim,
                "n": rate.n,
                "success": rate.successes,
                "rate": rate.rate,
                "low": rate.low,
                "high": rate.high,
            }
        )
    if len(out) > 1:
        total = wilson(sum(r["success"] for r in out), sum(r["n"] for r in out))
        out.append(
            {
                "dimension": "micro",
                "n": total.n,
                "success": total.successes,
                "rate": total.rate,
                "low": total.low,
                "high": total.high,
            }
        )
        dims = [r for r in out if r["dimension"] not in ("micro", "nominal")]
        if dims:
            mean = sum(r["rate"] for r in dims) / len(dims)
            out.append(
                {
                    "dimension": "mean of dimensions",
                    "n": sum(r["n"] for r in dims),
                    "success": None,
                    "rate": mean,
                    "low": None,
                    "high": None,
                }
            )
    return out
