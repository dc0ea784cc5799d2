#!/usr/bin/env bash
# Set up the development environment (first run: a few minutes, bpy is
# ~350 MB) and run the whole test suite. Extra arguments go to pytest.
#
# The tests run in two worker processes (pytest-xdist), whole files per
# worker (--dist loadfile): a file's module fixtures (one solve shared by its
# tests) run once, and the bpy subprocess tests of one file never overlap.
# SYNERGY_TEST_WORKERS=0 runs everything in this process (easier to debug).
set -euo pipefail
cd "$(dirname "$0")/.."
tools/bootstrap.sh
workers=${SYNERGY_TEST_WORKERS:-2}
if [ "$workers" = "0" ]; then
  exec .venv/bin/python -m pytest "$@"
fi
exec .venv/bin/python -m pytest -n "$workers" --dist loadfile "$@"
