#!/usr/bin/env bash
# Create (or update) the development environment in .venv: Python 3.11 (the
# Python of Blender 4.2 to 5.0) and the "dev" dependency group of
# pyproject.toml, bpy from PyPI included. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-}
if [ -z "$PY" ]; then
  for candidate in python3.11 python3; do
    if command -v "$candidate" >/dev/null && "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
      PY=$candidate; break
    fi
  done
fi
if [ -z "$PY" ]; then
  echo "error: Python 3.11 is needed (the Python of Blender 4.2-5.0); set PYTHON=/path/to/python3.11" >&2
  exit 1
fi
VENV=${VENV:-.venv}
if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
stamp="$VENV/.installed-$(sha1sum pyproject.toml | cut -c1-12)"
if [ ! -f "$stamp" ]; then
  "$VENV/bin/python" -m pip install --quiet --upgrade "pip>=25.1"
  # --group needs pip 25.1 or newer (PEP 735 dependency groups). Only the group:
  # the solver itself runs from the tree here (python -m synergy_addon); the
  # installable package is `pip install .` or tools/build_wheel.sh.
  "$VENV/bin/python" -m pip install --quiet --group dev
  rm -f "$VENV"/.installed-*
  touch "$stamp"
fi

# Older-bpy environments, so the keying, activation-colour, retargeting and
# registration tests also run against older animation and extension APIs:
# .venv-bpy45 with the newest 4.x LTS (tests/test_blender_character.py and
# others pick it up when it exists) and .venv-bpy42 with Blender 4.2.0, the
# manifest's blender_version_min (tests/test_blender_42.py). Each holds only
# what those tests import. SYNERGY_SKIP_BPY45=1 leaves out both (the demo
# needs neither); SYNERGY_SKIP_BPY42=1 leaves out only the 4.2 one.
extra_bpy() {  # extra_bpy VENV "PINS": create or update VENV with PINS (a stamp skips it when unchanged)
  local venv=$1 pins=$2 stamp
  stamp="$venv/.installed-$(echo "$pins" | sha1sum | cut -c1-12)"
  if [ ! -f "$stamp" ]; then
    [ -x "$venv/bin/python" ] || "$PY" -m venv "$venv"
    # shellcheck disable=SC2086
    "$venv/bin/python" -m pip install --quiet $pins
    rm -f "$venv"/.installed-*
    touch "$stamp"
  fi
}
BPY45_VENV=${BPY45_VENV:-.venv-bpy45}
BPY45_PINS="bpy==4.5.15 numpy==1.26.4 scipy==1.17.1"
BPY42_VENV=${BPY42_VENV:-.venv-bpy42}
BPY42_PINS="bpy==4.2.0 numpy==1.26.4 scipy==1.17.1"
if [ "${SYNERGY_SKIP_BPY45:-0}" != "1" ]; then
  extra_bpy "$BPY45_VENV" "$BPY45_PINS"
fi
if [ "${SYNERGY_SKIP_BPY42:-${SYNERGY_SKIP_BPY45:-0}}" != "1" ]; then
  extra_bpy "$BPY42_VENV" "$BPY42_PINS"
fi
