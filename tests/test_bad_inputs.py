"""A table of bad inputs, each tried as a hostile but honest new user would (issue 40).

:data:`CASES` is one row per input: its kind (an ``exit 0`` with a wrong or mislabelled
result, a traceback, a half answer), what was tried, what happened before and what happens
now. :func:`test_a_bad_input_is_answered_as_the_readme_says` runs each through ``progal``'s
:func:`~progal.cli.main` (or ``reproduce.sh``'s parser) and checks the README's promise: one
line on stderr naming the input and the fix, no traceback, the stated exit status (2 for a
user's mistake; 1 for a reproduction that disagrees; 130 for Ctrl-C), and nothing written.

Every verb is covered when it is added, without a row of its own: the registry
(:data:`progal.command_registry.COMMANDS`) drives :func:`test_every_verb_refuses_an_unknown_flag`
and, for each verb that reads a profile, :func:`test_every_profile_verb_refuses_a_bad_profile`
(a folder, a file that is not UTF-8, an infinite learning rate, a key given twice), each
verb's required arguments filled from its parser.

The generated table of bad inputs (in ``paper/reproducibility.md``) is :func:`readme_table`
of these rows: ``python tests/test_bad_inputs.py`` rewrites it, and
:func:`test_the_readme_table_is_generated` fails when the two differ.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# the table lives in the report's reproducibility note since issue 42 (README keeps the promise)
README = REPO / "paper" / "reproducibility.md"
BEGIN, END = "<!-- bad-inputs:begin -->", "<!-- bad-inputs:end -->"
COMMITTED_CKPT = "results/default/checkpoints/progal/seed0/policy.pt"

#: A case's setup: (its scratch folder, monkeypatch, cleanups to run after) -> the argv of
#: ``progal`` (or ``["./reproduce.sh", ...]``, run through the script's parse-only hook).
Setup = Callable[[Path, pytest.MonkeyPatch, list[Callable[[], None]]], list[str]]


@dataclass(frozen=True)
class Case:
    id: str
    kind: str  # WRONG, TRACEBACK or HALF
    tried: str
    before: str
    setup: Setup
    needle: str  # in the one line on stderr
    code: int = 2
    #: the files the command may write (its result): anything else new under tmp fails
    writes: tuple[str, ...] = ()


WRONG, TRACEBACK, HALF = "exit 0, wrong result", "traceback", "half answer"


# --- setups ---------------------------------------------------------------------------------


def _profile(tmp: Path, text: str | bytes, name: str = "p.yaml") -> str:
    base = (REPO / "configs" / "smoke.yaml").read_text().replace("name: smoke", "name: mine")
    path = tmp / name
    path.write_bytes(text if isinstance(text, bytes) else (base + text).encode())
    return str(path)


def _with_key(key: str, value: str) -> Callable[[Path], str]:
    """A copy of the smoke profile whose section ``key`` ("train.lr") has ``value``."""

    def make(tmp: Path) -> str:
        import yaml

        data = yaml.safe_load((REPO / "configs" / "smoke.yaml").read_text())
        data["name"] = "mine"
        section, field = key.split(".")
        data.setdefault(section, {})[field] = "@"
        path = tmp / "p.yaml"
        path.write_text(yaml.safe_dump(data).replace("'@'", value))
        return str(path)

    return make


def _train(profile: Callable[[Path], str]) -> Setup:
    return lambda tmp, mp, later: [
        "train",
        "--variant",
        "progal",
        "--seed",
        "0",
        "--profile",
        profile(tmp),
    ]


def _csv(text: str, metric: str) -> Setup:
    def setup(tmp: Path, mp: pytest.MonkeyPatch, later: list) -> list[str]:
        (tmp / "s.csv").write_text(text)
        flag = "--scores" if metric == "cab" else "--logits"
        return ["metrics", metric, flag, str(tmp / "s.csv")]

    return setup


def _results_root(mp: pytest.MonkeyPatch, later: list) -> Path:
    """A results root of this test's own under runs/ (inside the repository, ignored)."""
    rel = f"runs/bad-inputs-{uuid.uuid4().hex[:8]}"
    mp.setenv("PROGAL_RESULTS_ROOT", rel)
    later.append(lambda: shutil.rmtree(REPO / rel, ignore_errors=True))
    return REPO / rel / "default"


def _suite_file(doc: dict | bytes | list) -> Setup:
    """``progal nominal`` over one seed-0 suite file ``doc`` of the default profile."""

    def setup(tmp: Path, mp: pytest.MonkeyPatch, later: list) -> list[str]:
        path = _results_root(mp, later) / "rollouts" / "progal" / "seed0" / "spatial.json"
        path.parent.mkdir(parents=True)
        path.write_bytes(doc if isinstance(doc, bytes) else json.dumps(doc).encode())
        return ["nominal", "--variant", "progal"]

    return setup


def _episodes(won: int, n: int) -> list[dict]:
    return [{"success": i < won} for i in range(n)]


def _rollout(*extra: str) -> Setup:
    def setup(tmp: Path, mp: pytest.MonkeyPatch, later: list) -> list[str]:
        args = [a.replace("TMP", str(tmp)) for a in extra]
        return ["rollout", "--variant", "progal", "--suite", "spatial", "--episodes", "1", *args]

    return setup


def _a_file(tmp: Path, mp: pytest.MonkeyPatch, later: list) -> list[str]:
    (tmp / "taken").write_text("x")
    return _rollout("--out", "TMP/taken")(tmp, mp, later)


def _agreement(tmp: Path, mp: pytest.MonkeyPatch, later: list) -> list[str]:
    for side, value in (("run", "0.6"), ("committed", "0.5")):
        (tmp / side / "cab").mkdir(parents=True)
        (tmp / side / "cab" / "t.csv").write_text(f"variant,auroc\nprogal,{value}\n")
    return ["agreement", "--run", str(tmp / "run"), "--committed", str(tmp / "committed")]


def _truncated_npz(tmp: Path, mp: pytest.MonkeyPatch, later: list) -> list[str]:
    import numpy as np

    np.savez(tmp / "l.npz", logits=np.zeros((4, 8)), target=np.zeros(4))
    (tmp / "l.npz").write_bytes((tmp / "l.npz").read_bytes()[:300])
    return ["metrics", "retrieval", "--logits", str(tmp / "l.npz")]


def _policy_needing_arguments(tmp: Path, mp: pytest.MonkeyPatch, later: list) -> list[str]:
    (tmp / "needy_policy.py").write_text(
        "class Needy:\n"
        "    def __init__(self, weights):\n        self.weights = weights\n"
        "    def reset(self, *a, **k):\n        pass\n"
        "    def act(self, obs):\n        return None\n"
    )
    mp.syspath_prepend(str(tmp))
    policy = "needy_policy:Needy"
    return ["eval", "--benchmark", "nominal", "--policy", policy, "--out", str(tmp / "D")]


def _locked_eval(tmp: Path, mp: pytest.MonkeyPatch, later: list) -> list[str]:
    """An evaluation folder whose lock another process holds (a first evaluation)."""
    out = tmp / "D"
    holder = _hold_lock(out)
    later.append(lambda: (holder.kill(), holder.wait()))
    policy = "progal.evaluation.protocol:ExpertPolicy"
    return ["eval", "--benchmark", "nominal", "--policy", policy, "--seeds", "0", "--out", str(out)]


def _hold_lock(folder: Path) -> subprocess.Popen:
    from progal.utils.lock import LOCK_NAME

    folder.mkdir(parents=True, exist_ok=True)
    code = (
        "import fcntl, os, sys, time\n"
        f"fd = os.open({str(folder / LOCK_NAME)!r}, os.O_RDWR | os.O_CREAT)\n"
        "fcntl.flock(fd, fcntl.LOCK_EX)\n"
        "os.write(fd, f'pid {os.getpid()} (progal eval ...)'.encode())\n"
        "print('held', flush=True)\ntime.sleep(120)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    return holder


def _edited_label(tmp: Path, mp: pytest.MonkeyPatch, later: list) -> list[str]:
    """A checkpoint of seed 0 whose seed label was edited to 1 (its weights untouched)."""
    import torch

    from progal.models.checkpoint import save_checkpoint, torch_bytes
    from progal.models.configuration import variant_config
    from progal.models.modeling import make_policy

    torch.manual_seed(0)
    path = save_checkpoint(tmp / "policy.pt", make_policy(variant_config("progal")), seed=0)
    payload = torch.load(path, weights_only=True)
    path.write_bytes(torch_bytes({**payload, "seed": 1}))
    return _rollout("--seed", "1", "--checkpoint", str(path), "--out", "TMP/out")(tmp, mp, later)


def _interrupted(tmp: Path, mp: pytest.MonkeyPatch, later: list) -> list[str]:
    from progal.cli import build_parser
    from progal.command_registry import COMMANDS

    build_parser()  # registers every command

    def ctrl_c(args: argparse.Namespace) -> int:
        raise KeyboardInterrupt

    mp.setitem(COMMANDS, "variants", dataclasses.replace(COMMANDS["variants"], run=ctrl_c))
    return ["variants"]


def _reproduce(*args: str) -> Setup:
    return lambda tmp, mp, later: ["./reproduce.sh", *args]


def _argv(*args: str) -> Setup:
    return lambda tmp, mp, later: [a.replace("TMP", str(tmp)) for a in args]


CAB_HEADER = "score,is_ambiguous,correct"

CASES: list[Case] = [
    # --- exit 0 with a wrong or mislabelled result ---
    Case(
        "lr-inf",
        WRONG,
        "a profile with `train.lr: .inf`",
        "trained a network 99.8% NaN, exit 0 (JSON Schema's exclusive minimum lets inf through)",
        _train(_with_key("train.lr", ".inf")),
        "train.lr: not a finite number",
    ),
    Case(
        "cab-csv-twice",
        WRONG,
        "`progal metrics cab` on a CSV with a column named twice",
        "scored on the first copy",
        _csv(f"{CAB_HEADER},score\n0.9,1,0,0.1\n0.1,0,1,0.9\n", "cab"),
        "'score' appears twice",
    ),
    Case(
        "retrieval-csv-twice",
        WRONG,
        "`progal metrics retrieval` on a CSV with a column named twice",
        "scored on the first copy",
        _csv("target," + ",".join(["a"] * 8) + "\n0," + ",".join(["1"] * 8) + "\n", "retrieval"),
        "'a' appears twice",
    ),
    Case(
        "rollout-other-seed",
        WRONG,
        f"`progal rollout --seed 1 --checkpoint {COMMITTED_CKPT}` (seed 0's)",
        "ran seed 0's network and labelled the rows seed 1",
        _rollout("--seed", "1", "--checkpoint", COMMITTED_CKPT, "--out", "TMP/out"),
        "trained with seed 0, not 1",
    ),
    Case(
        "rollout-into-committed",
        WRONG,
        "`progal rollout --out results/default/rollouts/progal/seed0`",
        "overwrote the committed suite files",
        _rollout("--out", "results/default/rollouts/progal/seed0"),
        "holds committed results",
    ),
    Case(
        "suite-counts",
        WRONG,
        "a suite JSON whose `successes` disagree with `n` (15 of 10)",
        "pooled as written: `15/10 150.0 [nan, nan]`",
        _suite_file({"successes": 15, "n": 10, "episodes": _episodes(5, 10)}),
        "successes=15 of n=10",
    ),
    Case(
        "suite-episodes",
        WRONG,
        "a suite JSON whose counts disagree with its episodes (7/10 for 5 of 10 episodes)",
        "pooled as written",
        _suite_file({"successes": 7, "n": 10, "episodes": _episodes(5, 10)}),
        "says 7/10 but its episodes are 5/10",
    ),
    Case(
        "agreement-differs",
        WRONG,
        "`progal agreement` on a run whose table differs from the committed one",
        "exit 0 (0 of 39 tables agreeing), so `./reproduce.sh` reported success",
        _agreement,
        "1 of 1 tables do not agree",
        code=1,
        writes=("run/agreement.json",),
    ),
    # --- tracebacks ---
    Case(
        "profile-folder",
        TRACEBACK,
        "`--profile` naming a folder (`x.yaml/`)",
        "`IsADirectoryError` traceback",
        _train(lambda tmp: (tmp / "x.yaml").mkdir() or str(tmp / "x.yaml")),
        "is not a file",
    ),
    Case(
        "profile-not-utf8",
        TRACEBACK,
        "a profile that is not UTF-8",
        "`UnicodeDecodeError` traceback",
        _train(lambda tmp: _profile(tmp, b"name: caf\xe9\n")),
        "is not UTF-8 text",
    ),
    Case(
        "profile-lr-nan",
        TRACEBACK,
        "a profile with `train.lr: .nan`",
        "a traceback",
        _train(_with_key("train.lr", ".nan")),
        "train.lr: not a finite number",
    ),
    Case(
        "npz-truncated",
        TRACEBACK,
        "`progal metrics retrieval --logits` on a truncated `.npz`",
        "`BadZipFile` traceback",
        _truncated_npz,
        "not a readable .npz",
    ),
    Case(
        "policy-needs-arguments",
        TRACEBACK,
        "`progal eval --policy mod:Class --out D`, a class that needs arguments",
        "a traceback after the up-front check, and an empty D",
        _policy_needing_arguments,
        "cannot be built without arguments",
    ),
    Case(
        "out-is-a-file",
        TRACEBACK,
        "`progal rollout --out F`, F an existing file",
        "a traceback once the episodes had run",
        _a_file,
        "is a file, not a folder",
    ),
    Case(
        "gallery-out-folder",
        TRACEBACK,
        "`progal perturbations gallery --out D`, D a folder",
        "a traceback once the gallery was drawn",
        _argv("perturbations", "gallery", "--out", str(REPO / "results")),
        "is a folder",
    ),
    Case(
        "results-not-utf8",
        TRACEBACK,
        "a results JSON that is not UTF-8",
        "`UnicodeDecodeError` traceback",
        _suite_file(b'{"successes": "\xff"}'),
        "is not valid JSON",
    ),
    Case(
        "results-a-list",
        TRACEBACK,
        "a results JSON that is `[]`",
        "`TypeError` traceback",
        _suite_file([]),
        "holds a JSON list, not an object",
    ),
    Case(
        "perturbation-level",
        TRACEBACK,
        "`progal detector-eval --perturbation sensor/gaussian:9`",
        "`PerturbationError` traceback (not a user error)",
        _argv("detector-eval", "--perturbation", "sensor/gaussian:9"),
        "level 9 of 'sensor/gaussian' is not valid",
    ),
    Case(
        "ctrl-c",
        TRACEBACK,
        "Ctrl-C of a command (rollout, train)",
        "a `KeyboardInterrupt` traceback (the state was saved)",
        _interrupted,
        "interrupted (Ctrl-C)",
        code=130,
    ),
    # --- half answers ---
    Case(
        "reproduce-test-profile",
        HALF,
        "`./reproduce.sh --profile smoke test`",
        "ran the tests, the profile silently ignored",
        _reproduce("--profile", "smoke", "test"),
        "'test' takes no --profile",
    ),
    Case(
        "reproduce-doctor-cluster",
        HALF,
        "`./reproduce.sh doctor --cluster slurm`",
        "the cluster silently ignored",
        _reproduce("doctor", "--cluster", "slurm"),
        "'doctor' takes no --cluster",
    ),
    Case(
        "reproduce-typo",
        HALF,
        "`./reproduce.sh tset` (a mistyped verb)",
        "`unknown argument 'tset' for 'run'`, no verbs listed",
        _reproduce("tset"),
        "unknown verb 'tset': the verbs are run, verify, test",
    ),
    Case(
        "unknown-variant",
        HALF,
        "`progal rollout --variant progl`",
        "answered as a missing checkpoint",
        _rollout("--variant", "progl"),
        "unknown variant 'progl': give one of progal",
    ),
    Case(
        "negative-seed",
        HALF,
        "`progal eval --benchmark nominal --variant progal --seeds -1`",
        "answered as a missing checkpoint",
        _argv("eval", "--benchmark", "nominal", "--variant", "progal", "--seeds", "-1"),
        "-1 is negative",
    ),
    Case(
        "missing-key",
        HALF,
        "a suite JSON without `successes`",
        "`error: 'successes'`: no file, no fix",
        _suite_file({"n": 10, "episodes": _episodes(5, 10)}),
        "spatial.json has no successes",
    ),
    Case(
        "yaml-key-twice",
        HALF,
        "a profile giving a key twice",
        "the last copy taken silently",
        _train(lambda tmp: _profile(tmp, "\ncores: 1\ncores: 2\n")),
        "key 'cores' is given twice",
    ),
    Case(
        "checkpoint-label-edited",
        HALF,
        "a checkpoint whose `seed` was edited (weights untouched)",
        "loaded: the content hash covered variant, config and weights only",
        _edited_label,
        "does not match its content hash",
    ),
    Case(
        "eval-folder-busy",
        HALF,
        "a second `progal eval` into the folder a first one is writing",
        "ran every missing cell again beside the first",
        _locked_eval,
        "is being written by pid",
    ),
]


def _listing(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    if argv[0] == "./reproduce.sh":
        env = {**os.environ, "PROGAL_REPRODUCE_PARSE_ONLY": "1"}
        proc = subprocess.run(
            [str(REPO / "reproduce.sh"), *argv[1:]], capture_output=True, text=True, env=env
        )
        return proc.returncode, proc.stdout, proc.stderr
    from progal.cli import main

    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _committed_state() -> str:
    done = subprocess.run(
        ["git", "status", "--porcelain", "--", "results"], cwd=REPO, capture_output=True, text=True
    )
    return done.stdout


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_a_bad_input_is_answered_as_the_readme_says(case: Case, tmp_path, monkeypatch, capsys):
    later: list[Callable[[], None]] = []
    committed = _committed_state()
    try:
        argv = case.setup(tmp_path, monkeypatch, later)
        before = _listing(tmp_path)
        code, _, err = _run(argv, capsys)
        lines = err.strip().splitlines()
        assert code == case.code, err
        assert "Traceback" not in err, err
        assert len(lines) == 1 or case.id == "agreement-differs", err  # (its table is stdout)
        assert case.needle in lines[-1], err
        assert _listing(tmp_path) - before <= set(case.writes), "a refused command wrote"
        assert _committed_state() == committed, "a committed result changed"
    finally:
        for undo in reversed(later):
            undo()


# --- every verb, from the registry: a new verb is covered when it is added ------------------


def _verbs() -> dict[str, argparse.ArgumentParser]:
    from progal.cli import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def _required(parser: argparse.ArgumentParser) -> list[str]:
    """Plausible values of a verb's required arguments, read from its parser."""
    known = {"variant": "progal", "seed": "0", "point": "lr0.001_w64_c8", "id": "audit"}

    def value(action: argparse.Action) -> list[str]:
        if isinstance(action, argparse._SubParsersAction):  # a verb's own verbs: the first
            name, sub = next(iter(action.choices.items()))
            return [name, *_required(sub)]
        if action.choices:
            return [str(next(iter(action.choices)))]
        return [{"suite": "spatial", "episodes": "1"}.get(action.dest, known.get(action.dest, "x"))]

    argv: list[str] = []
    required = [a for a in parser._actions if a.required]
    for group in parser._mutually_exclusive_groups:
        if group.required:
            required.append(group._group_actions[0])
    for action in required:
        argv += [*action.option_strings[:1], *value(action)]
    return argv


VERBS = _verbs()
PROFILE_VERBS = [
    n for n, p in VERBS.items() if any("--profile" in a.option_strings for a in p._actions)
]


@pytest.mark.parametrize("verb", list(VERBS))
def test_every_verb_refuses_an_unknown_flag(verb: str, capsys) -> None:
    code, _, err = _run([verb, *_required(VERBS[verb]), "--no-such-flag"], capsys)
    assert code == 2 and "Traceback" not in err and err.count("\n") == 1, err
    assert "--no-such-flag" in err


BAD_PROFILES: dict[str, Callable[[Path], str]] = {
    "folder": lambda tmp: (tmp / "x.yaml").mkdir() or str(tmp / "x.yaml"),
    "not-utf8": lambda tmp: _profile(tmp, b"name: caf\xe9\n"),
    "lr-inf": _with_key("train.lr", ".inf"),
    "key-twice": lambda tmp: _profile(tmp, "\ncores: 1\ncores: 2\n"),
}


@pytest.mark.parametrize("bad", list(BAD_PROFILES))
@pytest.mark.parametrize("verb", PROFILE_VERBS)
def test_every_profile_verb_refuses_a_bad_profile(verb: str, bad: str, tmp_path, capsys) -> None:
    profile = BAD_PROFILES[bad](tmp_path)
    before = _listing(tmp_path)
    code, _, err = _run([verb, *_required(VERBS[verb]), "--profile", profile], capsys)
    assert code == 2 and "Traceback" not in err and err.count("\n") == 1, err
    assert profile in err
    assert _listing(tmp_path) == before


# --- what the table cannot show in one command ----------------------------------------------


def test_a_folder_has_one_writer_and_the_lock_goes_with_its_holder(tmp_path) -> None:
    from progal.utils.lock import FolderBusyError, folder_lock

    holder = _hold_lock(tmp_path / "run")
    try:
        busy = pytest.raises(FolderBusyError, match=r"being written by pid \d+ \(progal eval")
        with busy, folder_lock(tmp_path / "run", "training run"):
            pass
    finally:
        holder.kill()
        holder.wait()
    with folder_lock(tmp_path / "run"), folder_lock(tmp_path / "run"):  # re-entrant
        pass


def test_a_checkpoint_hashed_by_the_old_rule_still_loads(tmp_path) -> None:
    """Checkpoints written before ``record_sha256`` (the committed ones): their network is
    checked by ``sha256`` and they load; with the record hash, an edited label is refused."""
    import torch

    from progal.errors import CheckpointError
    from progal.models.checkpoint import load_checkpoint, save_checkpoint, torch_bytes
    from progal.models.configuration import variant_config
    from progal.models.modeling import make_policy

    path = save_checkpoint(tmp_path / "p.pt", make_policy(variant_config("progal")), seed=0)
    payload = torch.load(path, weights_only=True)
    old = {k: v for k, v in payload.items() if k != "record_sha256"}
    for label, value in (("seed", 1), ("data", '{"key": "other"}'), ("train", {"lr": 1.0})):
        path.write_bytes(torch_bytes({**old, label: value}))
        assert load_checkpoint(path, variant="progal")[1][label] == value  # the old rule
        path.write_bytes(torch_bytes({**payload, label: value}))
        with pytest.raises(CheckpointError, match="content hash"):
            load_checkpoint(path, variant="progal")
    committed = REPO / COMMITTED_CKPT
    assert "record_sha256" not in load_checkpoint(committed, variant="progal")[1]


def test_reproduce_exits_with_the_agreements_status() -> None:
    text = (REPO / "reproduce.sh").read_text()
    assert 'if progal agreement --profile "$PROFILE"' in text and 'exit "$rc"' in text


# --- the README's table ---------------------------------------------------------------------


def readme_table() -> str:
    """The README's generated table: the cases by kind, with the test that checks each."""
    test = "tests/test_bad_inputs.py::test_a_bad_input_is_answered_as_the_readme_says"
    counts = {k: sum(c.kind == k for c in CASES) for k in (WRONG, TRACEBACK, HALF)}
    lines = [
        BEGIN,
        "Generated from `CASES` in `tests/test_bad_inputs.py` (`python tests/test_bad_inputs.py`"
        " rewrites it); each row is a case of `"
        + test
        + "`. By kind: "
        + ", ".join(f"{k} {n}" for k, n in counts.items())
        + " before; each now answers in one line, no traceback, nothing written. Every verb,"
        " a new one included, also refuses an unknown flag and a bad profile (a folder, not"
        " UTF-8, `lr: .inf`, a key twice): `test_every_verb_refuses_an_unknown_flag`,"
        " `test_every_profile_verb_refuses_a_bad_profile`.",
        "",
        "| kind | what was tried | before | now (exit status: the line says) | case |",
        "|---|---|---|---|---|",
    ]
    for c in CASES:
        cells = [c.kind, c.tried, c.before, f"exit {c.code}: `... {c.needle} ...`", f"`{c.id}`"]
        lines.append("| " + " | ".join(x.replace("|", "\\|") for x in cells) + " |")
    lines.append(END)
    return "\n".join(lines)


def _readme_with_table(text: str) -> str:
    start, end = text.index(BEGIN), text.index(END) + len(END)
    return text[:start] + readme_table() + text[end:]


def test_the_readme_table_is_generated() -> None:
    text = README.read_text()
    assert BEGIN in text and END in text, f"{README.name} has no generated table of bad inputs"
    assert _readme_with_table(text) == text, "run: python tests/test_bad_inputs.py"


if __name__ == "__main__":  # rewrite the table in paper/reproducibility.md from CASES
    README.write_text(_readme_with_table(README.read_text()))


def test_a_finished_training_rerun_keeps_its_record_and_a_busy_run_folder_is_refused(
    tmp_path, monkeypatch
) -> None:
    """``train_variant`` with its data and its loop stubbed: the rerun of a finished run trains
    nothing and keeps ``train.json`` as it was (it used to rewrite it with ``resumed_from``),
    and a run folder another process is writing is refused before anything is written."""
    import torch

    import progal.models.checkpoint as checkpoint
    import progal.models.modeling as modeling
    import progal.training.data as data
    import progal.training.trainer as trainer
    from progal.config import load_profile
    from progal.training.runs import train_variant
    from progal.utils.lock import FolderBusyError

    arrays = {"source": '{"key": "k"}', "episode": torch.zeros(4), "actions": torch.zeros(4, 7)}
    monkeypatch.setattr(data, "training_arrays", lambda *a, **k: arrays)
    monkeypatch.setattr(data, "episode_subset", lambda a, fraction: a)
    monkeypatch.setattr(data, "policy_inputs", lambda a, cfg: a)

    class Tiny:
        def prepare(self, *a, **k) -> None:
            pass

    monkeypatch.setattr(modeling, "make_policy", lambda cfg: Tiny())
    monkeypatch.setattr(
        checkpoint, "save_checkpoint", lambda path, *a, **k: Path(path).write_bytes(b"weights")
    )
    profile = load_profile("smoke")
    steps = profile.train.steps
    calls = []

    def train(policy, data, cfg, seed, state, meta, **k):
        calls.append(1)
        done = Path(state).exists()
        Path(state).write_bytes(b"state")
        return trainer.TrainResult(steps, 1.0, {"loss": 0.5}, steps if done else 0)

    monkeypatch.setattr(trainer, "train", train)
    out = tmp_path / "run"
    assert train_variant(profile, "progal", 0, out)["resumed_from"] == 0
    record = (out / "train.json").read_bytes()
    assert train_variant(profile, "progal", 0, out)["resumed_from"] == 0  # the record's
    assert (out / "train.json").read_bytes() == record and len(calls) == 2
    holder = _hold_lock(out)
    try:
        with pytest.raises(FolderBusyError, match=r"training run .* is being written by pid"):
            train_variant(profile, "progal", 0, out)
    finally:
        holder.kill()
        holder.wait()
    assert len(calls) == 2
