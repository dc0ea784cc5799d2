"""Shared fixtures: where the real recordings are, and a temporary output dir."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# The real recordings of other labs live beside the repository (../shared/data);
# SYNERGY_SHARED_DATA overrides that.
SHARED_DATA = Path(os.environ.get("SYNERGY_SHARED_DATA", REPO.parent / "shared" / "data"))
SAMPLES = REPO / "samples"


def pytest_configure(config) -> None:
    # MuJoCo's warnings of the in-process tests (unstable simulations on purpose) go to the
    # log, as the command line and the extension send them, not to a MUJOCO_LOG.TXT in the tree.
    from synergy_addon.outputs_process import route_mujoco_log

    route_mujoco_log()


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real recordings not found at {SHARED_DATA} (set SYNERGY_SHARED_DATA)")
    return SHARED_DATA


# The real pyomeca arm-lifting trial, read in place from the shared recordings.
ARM_LIFTING_C3D = SHARED_DATA / "pyomeca_arm_lifting" / "markers_analogs.c3d"
needs_arm_lifting = pytest.mark.skipif(
    not ARM_LIFTING_C3D.is_file(),
    reason=f"the real arm-lifting recording is not at {ARM_LIFTING_C3D} (set SYNERGY_SHARED_DATA)",
)
