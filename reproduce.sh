#!/usr/bin/env bash
# progal: reproduce the ProGAL-VLA replication end to end.
#
#   ./reproduce.sh                     run the main job on the default profile
#   ./reproduce.sh --profile NAME      ... on another profile (smoke, default, paper, or a YAML path)
#   ./reproduce.sh verify              re-simulate a sample of the committed episodes, each alone,
#                                      from the committed checkpoints, and compare (reviewers: first)
#   ./reproduce.sh test [PYTEST ARGS]  run the test suite
#   ./reproduce.sh doctor              versions, render device, CPU threads, CUDA
#   ./reproduce.sh table ID            regenerate one table   (./reproduce.sh targets lists them)
#   ./reproduce.sh figure ID           regenerate one figure
#   ./reproduce.sh paper               build the replication report (paper/main.tex) from the
#                                      results, to PDF where pdflatex is installed
#   ./reproduce.sh targets             list tables and figures, and which are built
#   ./reproduce.sh lab                 open the executed notebooks in JupyterLab (--name=value
#                                      options go on to jupyter lab: --no-browser --port=8899)
#   ./reproduce.sh unlock              clear the workflow lock a killed run left behind
#   ./reproduce.sh --cluster slurm ... run the workflow through Snakemake's SLURM executor
#   ./reproduce.sh --update-committed  run into results/<name>/ even where results are committed
#
# A profile whose results are committed (default) is reproduced into runs/<name>/, and the run
# ends by comparing its tables with the committed ones cell by cell (progal agreement).
#
# Options (--profile, --cluster) may stand before or after the verb; an unknown one is refused.
#
# On first use it builds .venv from environment.lock (hash-checked pins) and, when SAPIEN
# finds no Vulkan device, installs Mesa's lavapipe (root only; otherwise it prints the commands).
set -euo pipefail
cd "$(dirname "$0")"
ROOT=$(pwd)
VENV="$ROOT/.venv"
PROFILE=default
CLUSTER=""
UPDATE_COMMITTED=""
VERB=run
ARGS=()

say() { printf '[reproduce] %s\n' "$*" >&2; }
die() { printf '[reproduce] error: %s\n' "$*" >&2; exit 1; }
usage_error() { printf '[reproduce] error: %s (try ./reproduce.sh help)\n' "$*" >&2; exit 2; }

# Options are honoured wherever they stand (./reproduce.sh run --profile smoke is
# ./reproduce.sh --profile smoke run); the first verb picks the job. Everything after `test` is
# pytest's. doctor and targets pass other options on to progal (which checks them); run,
# table, figure and paper refuse an option or word they do not take, rather than ignore it.
VERB_GIVEN=""
PROFILE_GIVEN=""
CLUSTER_GIVEN=""
VERBS="run verify test doctor table figure paper targets unlock lab"
POSITIONAL=()
UNKNOWN=()
while [ $# -gt 0 ]; do
  case "$1" in
    --profile) [ $# -ge 2 ] || usage_error "--profile needs a name or a YAML path"; PROFILE=$2; PROFILE_GIVEN=1; shift 2 ;;
    --profile=*) PROFILE=${1#*=}; PROFILE_GIVEN=1; shift ;;
    --cluster) [ $# -ge 2 ] || usage_error "--cluster needs a name (slurm)"; CLUSTER=$2; CLUSTER_GIVEN=1; shift 2 ;;
    --cluster=*) CLUSTER=${1#*=}; CLUSTER_GIVEN=1; shift ;;
    --update-committed) UPDATE_COMMITTED=1; shift ;;
    -h|--help|help) sed -n '2,25p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    --) shift; POSITIONAL+=("$@"); break ;;
    run|verify|test|doctor|table|figure|paper|targets|unlock|lab)
      if [ -z "$VERB_GIVEN" ]; then
        VERB=$1; VERB_GIVEN=1; shift
        if [ "$VERB" = test ]; then ARGS=("$@"); break; fi
      else
        POSITIONAL+=("$1"); shift
      fi ;;
    -*) UNKNOWN+=("$1"); shift ;;
    *) POSITIONAL+=("$1"); shift ;;
  esac
done
[ -n "$PROFILE" ] || usage_error "--profile needs a name or a YAML path"
if [ -n "$CLUSTER" ] && [ ! -d "workflow/profiles/$CLUSTER" ]; then
  usage_error "unknown --cluster '$CLUSTER': the executors are $(ls workflow/profiles | grep -vx local | paste -sd, -)"
fi
[ -z "$UPDATE_COMMITTED" ] || [ "$VERB" = run ] || usage_error "--update-committed is an option of run only"
# a word where the verb belongs that is no verb (a typo: ./reproduce.sh tset) is named as one
if [ -z "$VERB_GIVEN" ] && [ ${#POSITIONAL[@]} -gt 0 ]; then
  usage_error "unknown verb '${POSITIONAL[0]}': the verbs are ${VERBS// /, }"
fi
# test, doctor and targets read no profile and run on no cluster: say so rather than ignore it
case "$VERB" in
  test|doctor|targets)
    [ -z "$PROFILE_GIVEN" ] || usage_error "'$VERB' takes no --profile (it reads no profile)"
    [ -z "$CLUSTER_GIVEN" ] || usage_error "'$VERB' takes no --cluster (it runs here)" ;;
esac
case "$VERB" in
  test) ;;
  doctor|targets) ARGS=(${UNKNOWN[@]+"${UNKNOWN[@]}"} ${POSITIONAL[@]+"${POSITIONAL[@]}"}) ;;
  verify)
    [ -z "$CLUSTER_GIVEN" ] || usage_error "'verify' takes no --cluster (it runs here)"
    ARGS=(${UNKNOWN[@]+"${UNKNOWN[@]}"} ${POSITIONAL[@]+"${POSITIONAL[@]}"}) ;;
  lab)
    [ -z "$CLUSTER_GIVEN" ] || usage_error "'lab' takes no --cluster (it runs here)"
    [ ${#POSITIONAL[@]} -eq 0 ] || usage_error "unknown argument '${POSITIONAL[0]}' for 'lab' (options for jupyter lab are written --name=value)"
    ARGS=(${UNKNOWN[@]+"${UNKNOWN[@]}"}) ;;
  *)
    [ ${#UNKNOWN[@]} -eq 0 ] || usage_error "unknown option '${UNKNOWN[0]}' for '$VERB': it takes --profile NAME and --cluster NAME"
    case "$VERB" in
      table|figure)
        [ ${#POSITIONAL[@]} -ge 1 ] || usage_error "$VERB needs an id: ./reproduce.sh targets lists them"
        [ ${#POSITIONAL[@]} -eq 1 ] || usage_error "$VERB takes one id, got: ${POSITIONAL[*]}"
        ARGS=("${POSITIONAL[0]}") ;;
      *) [ ${#POSITIONAL[@]} -eq 0 ] || usage_error "unknown argument '${POSITIONAL[0]}' for '$VERB'" ;;
    esac ;;
esac
if [ -n "${PROGAL_REPRODUCE_PARSE_ONLY:-}" ]; then  # for the tests: print the parse, run nothing
  printf 'verb=%s profile=%s cluster=%s args=%s%s\n' "$VERB" "$PROFILE" "$CLUSTER" "${ARGS[*]:-}" "${UPDATE_COMMITTED:+ update-committed}"
  exit 0
fi

find_python() {
  for py in python3.11 python3; do
    if command -v "$py" >/dev/null 2>&1 && "$py" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
      command -v "$py"; return 0
    fi
  done
  return 1
}

bootstrap_venv() {
  local lock_sum stamp="$VENV/.progal-lock.sha256"
  lock_sum=$(sha256sum environment.lock pyproject.toml | sha256sum | cut -d' ' -f1)
  if [ -x "$VENV/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$lock_sum" ]; then
    return 0
  fi
  local py
  py=$(find_python) || die "Python 3.11 not found: install python3.11 (the lock is made for it)"
  local t0=$SECONDS
  say "building .venv from environment.lock with $py (hash-checked pins; a few minutes, once)"
  [ -x "$VENV/bin/python" ] || "$py" -m venv "$VENV"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
      --require-hashes --no-deps -r environment.lock 2> >(grep -v "^WARNING: Location" >&2)
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
      --no-deps --no-build-isolation -e . 2> >(grep -v "^WARNING: Location" >&2)
  echo "$lock_sum" > "$stamp"
  say ".venv ready in $((SECONDS - t0)) s"
}

vulkan_install_cmds() {
  local version; version=$(cut -d. -f1 /etc/debian_version 2>/dev/null || echo unknown)
  case "$version" in
    12)
      cat <<'CMDS'
cat > /etc/apt/sources.list.d/progal-backports.sources <<'SRC'
Types: deb
URIs: http://deb.debian.org/debian
Suites: bookworm-backports
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SRC
apt-get update
DEBIAN_FRONTEND=noninteractive apt-get install -y -t bookworm-backports mesa-vulkan-drivers libvulkan1
CMDS
      ;;
    13|trixie*)
      printf 'apt-get update\nDEBIAN_FRONTEND=noninteractive apt-get install -y mesa-vulkan-drivers libvulkan1\n' ;;
    *) return 1 ;;
  esac
}

render_ok() {
  # the render device alone (progal doctor also checks WordNet, which bootstrap_wordnet installs:
  # a doctor run here failed on a machine that had Vulkan but not yet WordNet)
  "$VENV/bin/python" -c 'from progal.utils.render import check_render_device; check_render_device()' \
    >/dev/null 2>&1
}

bootstrap_vulkan() {
  if render_ok; then return 0; fi
  say "SAPIEN finds no Vulkan render device: it needs Mesa's lavapipe >= 24.3 (or a GPU driver)"
  local cmds
  cmds=$(vulkan_install_cmds) || die "not Debian 12 or 13: install a Vulkan driver with VK_KHR_external_semaphore_fd (Mesa >= 24.3) by hand"
  if [ "$(id -u)" -ne 0 ]; then
    printf '[reproduce] run these as root, then rerun:\n%s\n' "$cmds" >&2
    exit 1
  fi
  say "installing Mesa's lavapipe (Debian $(cat /etc/debian_version))"
  bash -c "$cmds" >/dev/null
  render_ok || { "$VENV/bin/progal" doctor; die "still no render device after installing Mesa"; }
  say "render device ready"
}

bootstrap_wordnet() {
  # pi_slow reads WordNet 3.0 (Debian's wordnet-base) for words outside its training vocabulary
  local dir="${PROGAL_WORDNET:-/usr/share/wordnet}"
  if [ -f "$dir/data.noun" ]; then return 0; fi
  local cmds='apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y wordnet-base'
  if [ "$(id -u)" -ne 0 ]; then
    printf '[reproduce] pi_slow needs WordNet 3.0: run as root, then rerun:\n%s\n' "$cmds" >&2
    exit 1
  fi
  say "installing WordNet 3.0 (Debian's wordnet-base) for the planner"
  bash -c "$cmds" >/dev/null || die "could not install wordnet-base: install WordNet 3.0 and set PROGAL_WORDNET"
  say "WordNet ready in $dir"
}

bootstrap() {
  bootstrap_venv
  bootstrap_vulkan
  bootstrap_wordnet
  export PATH="$VENV/bin:$PATH"
  mkdir -p "${TMPDIR:-/tmp}/progal-xdg-$(id -u)"; chmod 700 "${TMPDIR:-/tmp}/progal-xdg-$(id -u)"
  export XDG_RUNTIME_DIR="${TMPDIR:-/tmp}/progal-xdg-$(id -u)"
  export HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1   # no model hubs here: the encoder ships in a wheel
}

profile_file() {
  case "$PROFILE" in
    *.yaml|*.yml) echo "$PROFILE" ;;
    *) echo "configs/$PROFILE.yaml" ;;
  esac
}

lock_hint() {
  # Snakemake refuses to start while a killed run's lock remains: say the one command that clears it
  local code=$?
  if [ -n "$(ls -A .snakemake/locks 2>/dev/null)" ] && ! pgrep -f "snakemake --snakefile workflow/Snakefile" >/dev/null; then
    say "a stopped run left the workflow locked: rerun ./reproduce.sh --profile $PROFILE (it clears a lock when nothing runs here; finished jobs are kept)"
  fi
  exit "$code"
}

snakemake_run() {
  local cfg cores; cfg=$(profile_file)
  progal profile "$PROFILE" >/dev/null   # a clear error for a bad profile before Snakemake starts
  cores=$(progal profile "$PROFILE" --field cores)
  local wf=(--workflow-profile workflow/profiles/local)
  [ -n "$CLUSTER" ] && wf=(--workflow-profile "workflow/profiles/$CLUSTER")
  # a run killed with SIGKILL cannot stop its jobs: stop the orphans it left, and clear its
  # lock when no Snakemake runs in this checkout any more (finished jobs are kept)
  if [ "$(progal workflow-reap)" = unlock ]; then
    say "a stopped run left the workflow locked and nothing runs here now: unlocking it"
    snakemake --snakefile workflow/Snakefile --configfile "$cfg" --cores 1 "${wf[@]}" --unlock >/dev/null
  fi
  # tests plan a verb's jobs without running them (tests/test_render_and_workflow.py)
  if [ -n "${PROGAL_REPRODUCE_DRY_RUN:-}" ]; then
    set -- "$@" --dry-run
  else
    # demos and arrays live in a content-keyed cache outside the checkout ($PROGAL_CACHE,
    # default ~/.cache/progal; 'off' keeps them here), so another clone resumes in minutes
    progal cache-link --profile "$PROFILE"
  fi
  say "snakemake on profile '$PROFILE' ($cfg), $cores cores: $*"
  # Snakemake leads its own process group (job control on for this one command), recorded in
  # .snakemake/progal-run.pgid so that the next run finds the jobs of a killed one; Ctrl-C and
  # SIGTERM reach the whole group as they would in the foreground.
  mkdir -p .snakemake
  set -m
  snakemake --snakefile workflow/Snakefile --configfile "$cfg" --cores "$cores" "${wf[@]}" "$@" &
  local pid=$! rc=0
  set +m
  echo "$pid" > .snakemake/progal-run.pgid 2>/dev/null || true
  trap 'kill -INT -- -'"$pid"' 2>/dev/null || true' INT
  trap 'kill -TERM -- -'"$pid"' 2>/dev/null || true' TERM
  while :; do
    wait "$pid" && rc=0 || rc=$?
    kill -0 "$pid" 2>/dev/null || break
  done
  trap - INT TERM
  # a Snakemake killed by SIGKILL leaves its jobs running in its group: stop them now (the
  # record stays for the next run only when this script is killed too)
  progal workflow-reap >/dev/null || true
  rm -f .snakemake/progal-run.pgid
  return "$rc"
}

case "$VERB" in
  run)
    bootstrap
    t0=$SECONDS
    name=$(progal profile "$PROFILE" --field name)
    # a profile whose results are committed is reproduced beside them, never over them
    if [ -z "$UPDATE_COMMITTED" ] && [ -z "${PROGAL_RESULTS_ROOT:-}" ] \
       && [ -n "$(git ls-files -- "results/$name" 2>/dev/null | head -n 1)" ]; then
      export PROGAL_RESULTS_ROOT=runs
      say "results/$name/ holds the committed results: this run writes to runs/$name/ and ends by comparing its tables with them (--update-committed writes over them instead)"
    fi
    out="${PROGAL_RESULTS_ROOT:-results}/$name"
    # progal refuses to write into a folder of committed results unless told to (--out)
    [ -z "$UPDATE_COMMITTED" ] || export PROGAL_UPDATE_COMMITTED=1
    snakemake_run || lock_hint
    progal manifest --profile "$PROFILE" --write >/dev/null   # stage times, from the benchmarks
    say "profile '$PROFILE' done in $((SECONDS - t0)) s; results in $out/ (stage times: manifest.json)"
    if [ "$out" != "results/$name" ] && [ -d "results/$name" ]; then
      # the verdict is the exit status: a run whose tables do not match is not a success
      if progal agreement --profile "$PROFILE" --run "$out" --committed "results/$name"; then
        say "the agreement, table by table: $out/agreement.json"
      else
        rc=$?
        say "error: the run does not agree with results/$name/ (exit $rc): table by table in $out/agreement.json"
        exit "$rc"
      fi
    fi
    ;;
  unlock)
    bootstrap
    snakemake_run --unlock
    say "workflow unlocked: rerun ./reproduce.sh --profile $PROFILE (finished jobs are kept)"
    ;;
  test)
    bootstrap
    say "running the tests: pytest ${ARGS[*]:-}"
    exec python -m pytest "${ARGS[@]}"
    ;;
  verify)
    bootstrap
    say "re-simulating a sample of the committed episodes of profile $PROFILE, each alone: progal verify ${ARGS[*]:-}"
    exec progal verify --profile "$PROFILE" ${ARGS[@]+"${ARGS[@]}"}
    ;;
  doctor)
    bootstrap_venv
    bootstrap_vulkan || true
    exec "$VENV/bin/progal" doctor "${ARGS[@]}"
    ;;
  targets)
    bootstrap
    exec progal targets "${ARGS[@]}"
    ;;
  table|figure)
    bootstrap
    progal targets --check "$VERB" "${ARGS[0]}" >/dev/null || exit 2
    # exactly this one notebook, from the results already on disk (committed or cached): no
    # upstream job runs, even where Snakemake finds one out of date (in a fresh clone every
    # ignored cache is missing, and without --allowed-rules it planned 58 jobs, demos and
    # trainings included, for one table); a result it needs that is missing is an error
    rule="${VERB}_${ARGS[0]//-/_}"
    snakemake_run "$rule" --allowed-rules "$rule" \
      || die "$VERB ${ARGS[0]} was not rebuilt (Snakemake says why above; where it names missing input files, ./reproduce.sh --profile $PROFILE writes them first)"
    ;;
  lab)
    # the executed notebooks of the profile (results/<profile>/notebooks/*.ipynb); their sources,
    # notebooks/*.py in jupytext's percent format, open as notebooks through jupytext's
    # contents manager (a server extension of the jupytext in environment.lock)
    bootstrap_venv
    export PATH="$VENV/bin:$PATH"
    nbdir=$(python -c 'import sys; from progal.config import load_profile, repo_relative; print(repo_relative(load_profile(sys.argv[1]).results_dir / "notebooks"))' "$PROFILE") \
      || die "no profile '$PROFILE'"
    ls "$nbdir"/*.ipynb >/dev/null 2>&1 \
      || die "no executed notebooks in $nbdir: ./reproduce.sh --profile $PROFILE (or ./reproduce.sh table ID) writes them"
    # the lab opens a copy under runs/lab/ (ignored): opening a notebook can mark it modified,
    # and the lab's autosave must never rewrite the executed notebooks a table was built with
    labdir="runs/lab/$(basename "$(dirname "$nbdir")")"
    mkdir -p "$labdir"
    cp -p "$nbdir"/*.ipynb "$labdir"/
    nbdir=$labdir
    say "JupyterLab on $nbdir (a copy of the executed notebooks; the sources notebooks/*.py open as notebooks too); Ctrl-C stops it"
    local_root=()
    [ "$(id -u)" -ne 0 ] || local_root=(--allow-root)   # jupyter refuses root without it (containers, CI)
    exec jupyter lab --ServerApp.root_dir="$ROOT" --ServerApp.default_url="/lab/tree/$nbdir" \
      ${local_root[@]+"${local_root[@]}"} ${ARGS[@]+"${ARGS[@]}"}
    ;;
  paper)
    bootstrap
    [ -f paper/main.tex ] || die "the replication report has no source (paper/main.tex does not exist)"
    # the report reads the tables and figures already written (it reruns no stage: a missing
    # one is an error naming the ./reproduce.sh table|figure ID that writes it)
    say "building the replication report (paper/main.tex) from the '$PROFILE' profile's results: progal paper"
    progal paper --profile "$PROFILE"
    ;;
esac
