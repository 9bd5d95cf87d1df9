"""``progal bench``: what a step, a frame, a training sample, an episode and a demo cost here.

Every number is measured on this machine with ``time.perf_counter``: a value is the median of
``n`` samples (one sample per env step, per observed frame, per training step), after untimed
warm-up calls (the first render compiles shaders, the first forward pass allocates). Each row
also says how many torch intra-op threads ran (``threads``) and the 1-min load average when it
was taken (``load_1min``): on a machine that other processes load, the timings are upper
bounds, and the document says so (``loaded``, ``warning``).

The rows (``group``, ``metric``, ``value``, ``unit``; ``n`` samples):

``env`` (the profile's camera resolution, the Object suite's scenes, driven by the scripted
expert on validation seeds; the env is built as the rollouts build it, state obs with frames
rendered on demand, and SAPIEN renders on the CPU through lavapipe where there is no GPU):

- ``state_step``: ms of one ``env.step`` without rendering (physics, the success checks, the
  state observation): every control step of a rollout costs this;
- ``physics``: the part of ``state_step`` spent in the controller and the physics substeps
  (ManiSkill's ``_step_action``);
- ``render``: ms to push the poses into the renderer and draw the camera's picture
  (``update_render`` + ``capture``);
- ``transfer``: ms to read the picture back as the observation's tensors (RGB, depth in mm,
  segmentation ids; the camera's ``get_obs``). Where drawing is asynchronous (a GPU), its
  wait lands here instead of in ``render``;
- ``observe``: ms of the whole on-demand frame a rollout takes (``env.unwrapped.observe()``:
  render, transfer, and the info and state parts of the observation dict);
- ``rendered_step``: ms of one ``env.step`` of an image-observation env (every step rendered,
  as the demonstrations record them): the denominator of ``amortised_overhead``;
- ``env_build``: s to build the env (one per suite and worker, before its first episode).

``progal``, ``base_vla``, ``base_oft``: one agent (:func:`progal.evaluation.agents.make_agent`)
acting on one observation, the first frame of a validation scene, ``n`` times. The component
timings are the agents' own (:class:`progal.evaluation.rollout.AgentStep` ``timing``, the
GSM's ``last_timing``, the policies' ``select_action``), as ``progal latency`` reports them:

- progal: ``detector`` (the learned detector: backbone forward and instance post-processing),
  ``gsm`` (lifting, entity memory, E_t), ``saca`` (Embed_sym, Embed_gnd, the reference hop and
  SACA), ``pi_fast``; ``n_entities`` in E_t;
- base_vla / base_oft: ``backbone`` (the frozen backbone's patch tokens of the frame) and
  ``policy`` (the network's forward);
- ``stack``: ms of the agent's whole ``act`` on the frame (the components and the glue
  between them): the model's cost per observed frame;
- ``steps_per_frame``: control steps per observed frame under the execution rule
  (:func:`progal.evaluation.rollout.executable`): the predicted chunk runs open-loop, so a
  frame is observed every ``chunk`` steps; a gripper event cuts a chunk short, so real
  episodes observe a little more often and this is an upper bound;
- ``amortised_overhead``: (``stack`` / ``steps_per_frame``) / ``rendered_step``: the model's
  compute per control step as a fraction of a rendered env step (0.5: acting costs half
  again what simulating and rendering a step costs).

Weights do not change these timings but in one place, so untrained networks of the registered
configs stand in where the profile has no checkpoint (the document's ``weights``: a
checkpoint's path, or ``untrained``). The place: an untrained detector finds arbitrary blobs
(a hundred where a scene holds five), and the GSM's cost grows with the detections. With an
untrained backbone the backbone still runs on the frame, for its cost, and the detector's
post-processing reads the maps a perfectly trained backbone would give (:class:`IdealMaps`):
the GSM then works on the scene's true objects, as with a trained detector.

``train``: samples/s of training steps (forward, backward, AdamW;
:func:`progal.training.trainer.timed_steps`) at the profile's batch size on synthetic rows of
the real input shapes (E_t padded to 16 slots with the scene's entity count, the backbone's
8 x 8 tokens), with the threads ``progal train`` uses.

``eval``: ``workers_1``, ``workers_2``: episodes/s of the evaluator
(:func:`progal.evaluation.evaluator.run_cells`) with 1 and 2 worker processes, the scripted
expert through the policy protocol on nominal validation scenes of two or more suites; a
short run, so the wall time includes starting the workers and building their envs (a long
run amortises those); ``episode``: s of one episode's closed loop alone (the median of the
1-worker run's timing rows).

``demos``: s per demonstration episode (:func:`progal.envs.demos.write_shard`: the scripted
expert with the profile's DART noise, every step rendered, written to .h5).

``memory``: the peak resident set of this process (``resource.getrusage`` ``ru_maxrss``),
in MB.
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

#: The models timed per frame: ProGAL and the two baselines.
MODELS = ("progal", "base_vla", "base_oft")
#: The models whose training throughput is measured.
TRAINED = ("progal", "base_oft")
#: The suite whose scenes the env, model and demo timings use.
SUITE = "object"
#: Untimed calls before each timed series.
WARMUP = 3


@dataclass(frozen=True)
class BenchSettings:
    """How much is measured: samples per component (``repeats``), timed env steps, timed
    training steps per model, evaluation episodes per worker count (>= 2, so two workers
    have two tasks), demonstration episodes."""

    repeats: int
    env_steps: int
    train_steps: int
    eval_episodes: int
    demo_episodes: int


QUICK = BenchSettings(repeats=3, env_steps=10, train_steps=3, eval_episodes=2, demo_episodes=1)
FULL = BenchSettings(repeats=15, env_steps=100, train_steps=20, eval_episodes=8, demo_episodes=4)


class Rows:
    """The typed result rows (module docstring), each stamped with the thread count and the
    1-min load average when it is added."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []

    def add(
        self,
        group: str,
        metric: str,
        value: float,
        unit: str,
        *,
        n: int = 1,
        threads: int | None = None,
        note: str = "",
    ) -> float:
        import torch

        self.rows.append(
            {
                "group": group,
                "metric": metric,
                "value": float(value),
                "unit": unit,
                "n": int(n),
                "threads": int(threads if threads is not None else torch.get_num_threads()),
                "load_1min": round(os.getloadavg()[0], 2),
                "note": note,
            }
        )
        return float(value)

    def value(self, group: str, metric: str) -> float:
        return next(r["value"] for r in self.rows if (r["group"], r["metric"]) == (group, metric))


def _ms(samples: list[float]) -> float:
    """The median of samples in seconds, in milliseconds."""
    return 1e3 * statistics.median(samples)


def _say(text: str) -> None:
    print(f"[bench] {text}", file=sys.stderr, flush=True)


# --- env ------------------------------------------------------------------------------------


def _scene_seeds():
    """Validation scene seeds, one per episode the timed steps run through."""
    from progal.seeds import VALIDATION_SEED_BASE, check_scene_seeds

    seed = VALIDATION_SEED_BASE
    while True:
        check_scene_seeds([seed], "validation")
        yield seed
        seed += 1


def expert_steps(env: Any, steps: int, probe) -> dict[str, list[float]]:
    """Drive ``env`` with the scripted expert through validation scenes (a new scene when one
    ends) for ``WARMUP + steps`` steps; ``probe(env, action) -> (seconds by name, done)``
    takes each step, and the samples after the warm-up are returned by name."""
    from progal.envs.expert import ScriptedExpert

    seeds = _scene_seeds()
    expert = ScriptedExpert(env)
    env.reset(seed=next(seeds))
    out: dict[str, list[float]] = {}
    for i in range(WARMUP + steps):
        sample, done = probe(env, expert.act())
        if i >= WARMUP:
            for k, v in sample.items():
                out.setdefault(k, []).append(v)
        if done:
            env.reset(seed=next(seeds))
    return out


def _timed_step(env: Any, action) -> tuple[dict[str, float], bool]:
    t0 = time.perf_counter()
    _, _, terminated, truncated, _ = env.step(action)
    return {"step": time.perf_counter() - t0}, bool(terminated) or bool(truncated)


def _state_probe(env: Any, action) -> tuple[dict[str, float], bool]:
    """One state-only step with its physics part, then the frame rendered three ways."""
    u = env.unwrapped
    physics: list[float] = []
    inner = u._step_action

    def timed(a):
        t = time.perf_counter()
        out = inner(a)
        physics.append(time.perf_counter() - t)
        return out

    u._step_action = timed  # the instance attribute shadows BaseEnv's method for this step
    try:
        sample, done = _timed_step(env, action)
    finally:
        del u._step_action
    t0 = time.perf_counter()
    u.scene.update_render(update_sensors=True, update_human_render_cameras=False)
    u.capture_sensor_data()
    t1 = time.perf_counter()
    for sensor in u._sensors.values():
        sensor.get_obs(rgb=True, depth=True, position=False, segmentation=True)
    t2 = time.perf_counter()
    u.observe()
    t3 = time.perf_counter()
    sample |= {"physics": physics[0], "render": t1 - t0, "transfer": t2 - t1, "observe": t3 - t2}
    return sample, done


def env_rows(rows: Rows, resolution: int, settings: BenchSettings) -> None:
    """The ``env`` rows but ``rendered_step`` (module docstring)."""
    from progal.envs.demos import single_thread_simulation
    from progal.evaluation.rollout import make_eval_env

    single_thread_simulation()
    t0 = time.perf_counter()
    env = make_eval_env(SUITE, resolution)
    build = time.perf_counter() - t0
    try:
        samples = expert_steps(env, settings.env_steps, _state_probe)
    finally:
        env.close()
    n = settings.env_steps
    where = f"{SUITE} suite, {resolution} px"
    rows.add("env", "state_step", _ms(samples["step"]), "ms", n=n, note=f"{where}, no render")
    rows.add("env", "physics", _ms(samples["physics"]), "ms", n=n, note="controller + substeps")
    rows.add("env", "render", _ms(samples["render"]), "ms", n=n, note="update_render + capture")
    rows.add("env", "transfer", _ms(samples["transfer"]), "ms", n=n, note="picture -> tensors")
    rows.add("env", "observe", _ms(samples["observe"]), "ms", n=n, note="one on-demand frame")
    rows.add("env", "env_build", build, "s", note="state env, renders on demand")


def demo_rows(rows: Rows, profile: Any, settings: BenchSettings, tmp: Path) -> None:
    """``env``/``rendered_step`` and ``demos``/``episode`` from one image-observation env."""
    from progal.envs.demos import DemoSettings, make_demo_env, write_shard
    from progal.seeds import DEMO_SEED_BASE

    res = profile.render.resolution
    demo = DemoSettings(
        resolution=res,
        noise_fraction=profile.demos.noise_fraction,
        noise_std=profile.demos.noise_std,
    )
    env = make_demo_env(SUITE, demo)
    try:
        steps = expert_steps(env, settings.env_steps, _timed_step)["step"]
        rows.add(
            "env",
            "rendered_step",
            _ms(steps),
            "ms",
            n=len(steps),
            note=f"{SUITE} suite, rgb+depth+segmentation at {res} px",
        )
        seeds = list(range(DEMO_SEED_BASE, DEMO_SEED_BASE + settings.demo_episodes))
        t0 = time.perf_counter()
        record = write_shard(SUITE, 0, seeds, tmp / "demos", demo, env=env)
        wall = time.perf_counter() - t0
    finally:
        env.close()
    kept = len(record["episodes"])
    rows.add(
        "demos",
        "episode",
        wall / len(seeds),
        "s/episode",
        n=len(seeds),
        note=f"{SUITE} suite, {res} px, {kept}/{len(seeds)} kept, .h5 written",
    )


# --- models ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Backbone:
    """The profile's pretrained backbone, or an untrained one saved to a temporary file (the
    agents load it by path)."""

    path: Path
    weights: str
    token_dim: int

    @property
    def trained(self) -> bool:
        return self.weights != "untrained"


def backbone(profile: Any, tmp: Path) -> Backbone:
    import torch

    from progal.config import repo_relative
    from progal.perception.backbone import DenseBackbone, load_backbone, save_backbone
    from progal.training.data import backbone_path

    path = backbone_path(profile)
    if path.exists():
        return Backbone(path, repo_relative(path), load_backbone(path).token_dim)
    torch.manual_seed(0)
    net = DenseBackbone(profile.backbone.channels)
    path = save_backbone(tmp / "backbone.pt", net, profile.backbone, {"data": "untrained"})
    return Backbone(path, "untrained", net.token_dim)


def policy_for(profile: Any, name: str, token_dim: int) -> tuple[Any, str]:
    """(policy, weights): the profile's checkpoint of the variant's first seed, else an
    untrained network of the registered config."""
    import torch

    from progal.config import repo_relative
    from progal.models.checkpoint import load_checkpoint
    from progal.models.configuration import trained_as, variant_config
    from progal.models.modeling import make_policy
    from progal.training.runs import run_dir

    ckpt = run_dir(profile, trained_as(name), profile.seeds[0]) / "policy.pt"
    if ckpt.exists():
        return load_checkpoint(ckpt, variant=trained_as(name))[0], repo_relative(ckpt)
    torch.manual_seed(0)
    return make_policy(variant_config(name, token_dim=token_dim)).eval(), "untrained"


class IdealMaps:
    """The learned detector on one frame as if its backbone were trained: the (untrained)
    backbone still runs on the frame, for its cost, and the post-processing reads the maps a
    perfectly trained backbone would give for that frame (the pretraining targets,
    :func:`progal.perception.backbone.dense_targets`), so the instances, and the GSM's work
    on them, are the scene's true objects (module docstring)."""

    def __init__(self, detector: Any, env: Any, obs: dict[str, Any], profile: Any) -> None:
        import numpy as np

        from progal.perception.backbone import CLASSES, dense_targets
        from progal.perception.detector import Frame

        entities = [
            {
                "segmentation_id": e.segmentation_id,
                "category": e.spec.category,
                "colour": e.spec.colour,
                "size": e.spec.size,
            }
            for e in env.unwrapped.entities()
        ]
        seg = Frame.from_obs(obs).segmentation
        cfg = profile.backbone
        target = dense_targets(seg, entities, cfg.centre_sigma, cfg.min_pixels)
        self.prob = np.eye(len(CLASSES), dtype=np.float32)[target["class"]].transpose(2, 0, 1)
        self.centre = target["centre"].astype(np.float32) / 255.0
        self.detector = detector

    def reset(self, seed: int) -> None:
        self.detector.reset(seed)

    def detect(self, frame: Any) -> list:
        self.detector.maps(frame)  # the forward pass: its cost does not depend on the weights
        return self.detector.from_maps(self.prob, self.centre)


def model_rows(
    rows: Rows, profile: Any, settings: BenchSettings, net: Backbone, weights: dict[str, str]
) -> dict[str, Any]:
    """The per-model rows (module docstring); returns what the training rows reuse: the
    scene's instruction and entity count."""
    import torch

    from progal.evaluation.agents import ProgalAgent, make_agent
    from progal.evaluation.rollout import make_eval_env

    torch.set_num_threads(1)  # as every rollout worker (progal.evaluation.evaluator)
    rendered = rows.value("env", "rendered_step")
    env = make_eval_env(SUITE, profile.render.resolution)
    try:
        env.reset(seed=next(_scene_seeds()))
        obs = env.unwrapped.observe()
        scene: dict[str, Any] = {"instruction": env.unwrapped.instruction}
        for name in MODELS:
            policy, weights[name] = policy_for(profile, name, net.token_dim)
            agent = make_agent(policy, name, backbone=net.path)
            agent.reset(env)
            if isinstance(agent, ProgalAgent) and not net.trained:
                agent.gsm.detector = IdealMaps(agent.gsm.detector, env, obs, profile)
            for _ in range(WARMUP):
                agent.act(obs)
            walls, timings = [], []
            for _ in range(settings.repeats):
                t0 = time.perf_counter()
                step = agent.act(obs)
                walls.append(time.perf_counter() - t0)
                timings.append(step.timing)
            if isinstance(agent, ProgalAgent) and "saca_ms" not in timings[0]:
                raise RuntimeError(f"{name} perceived no entity on the bench frame: no SACA")
            note = f"weights: {weights[name]}"
            n = settings.repeats
            for key in timings[0]:
                ms = statistics.median(t[key] for t in timings)
                rows.add(name, key.removesuffix("_ms"), ms, "ms", n=n, note=note)
            if isinstance(agent, ProgalAgent):
                scene["n_entities"] = agent.last_scores["n_entities"]
                rows.add(name, "n_entities", scene["n_entities"], "entities", note="in E_t")
            stack = rows.add(name, "stack", _ms(walls), "ms/frame", n=n, note="agent.act")
            chunk = policy.config.chunk
            rows.add(name, "steps_per_frame", chunk, "steps", note="the chunk (upper bound)")
            rows.add(
                name,
                "amortised_overhead",
                stack / chunk / rendered,
                "x rendered step",
                note="(stack / steps_per_frame) / rendered_step",
            )
    finally:
        env.close()
    return scene


# --- training -------------------------------------------------------------------------------


def synthetic_rows(cfg: Any, n: int, n_entities: int, seed: int = 0) -> dict[str, Any]:
    """``n`` random training rows with the shapes (and index ranges) of the training arrays
    that ``cfg`` reads (:func:`progal.training.data.policy_inputs`), E_t holding
    ``n_entities`` valid entities of its 16 slots."""
    import torch

    from progal.models.modeling import TEMPLATE_FIELDS
    from progal.perception.backbone import ORACLE_DIM, TOKEN_GRID
    from progal.perception.dataset import MAX_ENTITIES
    from progal.perception.features import ENTITY_FEATURE_DIM

    g = torch.Generator().manual_seed(seed)
    actions = torch.rand(n, cfg.chunk, 7, generator=g) * 2 - 1
    tokens = torch.randn(n, TOKEN_GRID**2, cfg.token_dim, generator=g).half()
    mask = (torch.arange(MAX_ENTITIES) < n_entities).expand(n, -1).clone()
    feats = torch.randn(n, MAX_ENTITIES, ENTITY_FEATURE_DIM, generator=g) * mask[..., None]
    if "instr_id" in cfg.input_keys:  # the baselines' rows: an instruction table's index
        rows = {
            "entity_feats": feats,
            "entity_mask": mask,
            "tokens": tokens,
            "proprio": torch.randn(n, cfg.proprio_dim, generator=g),
            "instr_id": torch.zeros(n, dtype=torch.long),
            "actions": actions,
            "action_valid": torch.randint(1, cfg.chunk + 1, (n,), generator=g),
        }
        if cfg.oracle_maps:
            rows["oracle_maps"] = torch.rand(n, TOKEN_GRID**2, ORACLE_DIM, generator=g).half()
        names = [cfg.input_renames.get(k, k) for k in cfg.input_keys]
        return {k: rows[k] for k in names}
    fields = [torch.randint(0, len(v) + 1, (n,), generator=g) for _, v in TEMPLATE_FIELDS]
    rows = {
        "entity_feats": feats,
        "entity_mask": mask,
        "q": torch.randn(n, cfg.q_dim, generator=g),
        "actions": actions,
        "template_tokens": torch.stack(fields, -1),
        "instruction_emb": torch.randn(n, cfg.instruction_dim, generator=g),
        "positive": torch.randint(0, max(n_entities, 1), (n,), generator=g),
        "phase": torch.randint(0, 4, (n,), generator=g),
        "tokens": tokens,
        "positive_uv": torch.rand(n, 2, generator=g),
    }
    return {k: rows[k] for k in cfg.input_keys}


def train_rows(
    rows: Rows,
    profile: Any,
    settings: BenchSettings,
    net: Backbone,
    scene: dict[str, Any],
    threads: int,
) -> None:
    """The ``train`` rows (module docstring), with ``threads`` torch threads at most 2 (as
    ``progal train``, which caps the threads it starts with at 2)."""
    import torch

    from progal.models.configuration import variant_config
    from progal.models.modeling import make_policy
    from progal.training.trainer import batches, seed_everything, timed_steps

    before = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    threads = max(1, min(2, threads))
    torch.set_num_threads(threads)
    b = profile.train.batch_size
    try:
        for name in TRAINED:
            cfg = variant_config(name, token_dim=net.token_dim)
            seed_everything(0)
            policy = make_policy(cfg)
            policy.set_instructions([scene["instruction"]])  # a no-op where rows carry L
            data = synthetic_rows(cfg, 4 * b, scene["n_entities"])
            steps = timed_steps(policy, batches(data, b, 0), profile.train.lr, settings.train_steps)
            rows.add(
                "train",
                name,
                b / statistics.median(steps),
                "samples/s",
                n=len(steps),
                threads=threads,
                note=f"batch {b}, synthetic rows",
            )
    finally:
        torch.set_num_threads(before[0])
        torch.use_deterministic_algorithms(before[1])


# --- evaluation -----------------------------------------------------------------------------


def eval_rows(rows: Rows, profile: Any, settings: BenchSettings, tmp: Path) -> None:
    """The ``eval`` rows (module docstring)."""
    import torch

    from progal.evaluation.evaluator import AgentSpec, plan_cells, run_cells
    from progal.seeds import VALIDATION_SEED_BASE

    threads = torch.get_num_threads()
    spec = AgentSpec("expert", policy="progal.evaluation.protocol:ExpertPolicy")
    cells = plan_cells("nominal", [0], settings.eval_episodes, VALIDATION_SEED_BASE)
    identity = {"policy": "expert", "checkpoint_sha256": "", "config_hash": "bench"}
    suites = len({c.suite for c in cells})
    try:
        for workers in (1, 2):
            t0 = time.perf_counter()
            run_cells(
                spec,
                cells,
                tmp / f"eval{workers}",
                identity,
                workers=workers,
                resolution=profile.render.resolution,
                progress=False,
            )
            wall = time.perf_counter() - t0
            rows.add(
                "eval",
                f"workers_{workers}",
                len(cells) / wall,
                "episodes/s",
                n=len(cells),
                threads=1,
                note=f"expert, {suites} suites, start-up included",
            )
        timing = (tmp / "eval1" / "seed0.timing.jsonl").read_text().splitlines()
        walls = [json.loads(line)["wall_s"] for line in timing]
        rows.add(
            "eval",
            "episode",
            statistics.median(walls),
            "s/episode",
            n=len(walls),
            threads=1,
            note="one episode's closed loop, 1 worker",
        )
    finally:
        torch.set_num_threads(threads)  # the in-process worker set 1


# --- the whole bench ------------------------------------------------------------------------


def peak_rss_mb() -> float:
    """This process's ``ru_maxrss`` (KiB on Linux) in MB. Not its children's: a child forked
    from a large process reports that process's size as its own peak (Linux carries the
    high-water mark over ``exec``), so ``RUSAGE_CHILDREN`` would not measure the workers."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_bench(profile: Any, quick: bool = False) -> dict[str, Any]:
    """Every measurement (module docstring) as one document: the rows, the weights, the
    machine, the threads, the load average, the commit and the profile's config."""
    import tempfile

    import torch

    from progal.config import git_commit
    from progal.utils.machine import machine

    settings = QUICK if quick else FULL
    cpus = os.cpu_count() or 1
    load_start = os.getloadavg()
    threads_start = torch.get_num_threads()
    t0 = time.perf_counter()
    rows = Rows()
    weights: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="progal-bench-") as tmp:
        _say("env: state steps, render, transfer")
        env_rows(rows, profile.render.resolution, settings)
        _say("env: rendered steps; demos")
        demo_rows(rows, profile, settings, Path(tmp))
        net = backbone(profile, Path(tmp))
        weights["backbone"] = net.weights
        _say("models: one frame each")
        scene = model_rows(rows, profile, settings, net, weights)
        _say("training throughput")
        train_rows(rows, profile, settings, net, scene, threads_start)
        _say("evaluation, 1 and 2 workers")
        eval_rows(rows, profile, settings, Path(tmp))
    rows.add("memory", "peak_rss", peak_rss_mb(), "MB", note="this process")
    loaded = load_start[0] >= 0.5
    warning = (
        f"loaded machine: the 1-min load average was {load_start[0]:.2f} on {cpus} CPUs before "
        f"the bench started (other processes shared the cores): the timings are upper bounds"
        if loaded
        else None
    )
    git = git_commit()
    return {
        "profile": profile.name,
        "quick": quick,
        "settings": asdict(settings),
        "suite": SUITE,
        "resolution": profile.render.resolution,
        "machine": machine(),
        "cpus": cpus,
        "threads": {
            "torch_at_start": threads_start,
            "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
            "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS"),
        },
        "load_average": {"start": list(load_start), "end": list(os.getloadavg())},
        "loaded": loaded,
        "warning": warning,
        "weights": weights,
        "commit": git["commit"],
        "dirty": git["dirty"],
        "config": profile.to_dict(),
        "wall_s": time.perf_counter() - t0,
        "rows": rows.rows,
    }
