#!/usr/bin/env bash
# Build the wheel of the solver package (synergy_addon, its data files and the
# `synergy` command; not the Blender extension around it) into dist/:
#   tools/build_wheel.sh                 # dist/synergy_control-0.2.0-py3-none-any.whl
#   tools/build_wheel.sh OUT_DIR         # another folder
# Install it with `pip install dist/synergy_control-*.whl` (add [plots], [batch]
# or [parquet] for the extras). With the development environment (.venv, which
# pins flit_core) it builds offline; otherwise pip fetches flit_core itself.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-dist}
PY=${PYTHON:-.venv/bin/python}
if [ ! -x "$PY" ] && ! command -v "$PY" >/dev/null; then
  PY=python3
fi
isolation=()
if "$PY" -c 'import flit_core' 2>/dev/null; then
  isolation=(--no-build-isolation)
fi
"$PY" -m pip wheel --quiet --no-deps "${isolation[@]}" --wheel-dir "$OUT" .
ls -1 "$OUT"/synergy_control-*.whl
