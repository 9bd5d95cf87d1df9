#!/usr/bin/env bash
# Recompile environment.lock (every dependency pinned, with hashes) from requirements/direct.in.
# Run after editing requirements/direct.in; commit both files.
set -euo pipefail
cd "$(dirname "$0")/.."
tools=$(mktemp -d)
python3.11 -m venv "$tools/venv"
"$tools/venv/bin/pip" install --quiet pip-tools==7.7.0
"$tools/venv/bin/pip-compile" --generate-hashes --allow-unsafe --strip-extras \
  --no-emit-index-url --no-emit-find-links -o environment.lock requirements/direct.in
rm -rf "$tools"
