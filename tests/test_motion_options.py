"""Options of the ``motion`` command: the hip joint centre rule chosen on the command line."""

import logging
import warnings

import numpy as np
import pytest
from conftest import SHARED_DATA

from synergy_addon import cli
from synergy_addon.errors import SynergyWarning

PIG = SHARED_DATA / "btk_pig_motion" / "PiG_Motion3_FF.c3d"
# a real recording, read in place; tests/test_ik.py checks Davis' hip centres on generated markers
needs_pig = pytest.mark.skipif(
    not PIG.is_file(), reason=f"real recording not found: {PIG} (set SYNERGY_SHARED_DATA)"
)


@pytest.fixture
def tree():
    """The ``synergy_addon`` logger as it was before ``cli.main`` set it."""
    root = logging.getLogger("synergy_addon")
    saved = root.level, list(root.handlers), root.propagate
    yield
    root.setLevel(saved[0])
    root.handlers[:] = saved[1]
    root.propagate = saved[2]


def _rms_about_mean(ours_deg: np.ndarray, ref_deg: np.ndarray) -> float:
    ok = np.isfinite(ours_deg) & np.isfinite(ref_deg)
    d = ours_deg[ok] - ref_deg[ok]
    return float(np.sqrt(np.mean((d - d.mean()) ** 2)))


@needs_pig
def test_hip_joint_centre_option_switches_the_rule(tmp_path, capsys, tree):
    from synergy_addon.io import read_c3d

    markers = read_c3d(PIG).markers
    hips = {}
    for rule in ("davis", "template"):
        out = tmp_path / rule
        args = ["-v", "motion", str(PIG), "--allow-missing", "--hip-joint-centre", rule, "--out", str(out)]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SynergyWarning)
            assert cli.main(args) == 0
        assert f"INFO: hip joint centre rule: {rule} (given)" in capsys.readouterr().err
        table = np.genfromtxt(out / "PiG_Motion3_FF.csv", delimiter=",", names=True)
        hips[rule] = {s: np.degrees(table[f"hip_flexion_{s.lower()}"]) for s in "LR"}
    for side in "LR":
        vicon = (
            markers.positions[:, markers.labels.index(f"{side}HipAnglesV"), 0] * 1000.0
        )  # deg stored as mm
        # Davis' hip centres (the Plug-in Gait marker set's own rule) follow Vicon's hip flexion ...
        assert _rms_about_mean(hips["davis"][side], vicon) < 5.0, side
        # ... and (negative control) the flag switched to the template's centres changes them:
        # they no longer do
        assert _rms_about_mean(hips["template"][side], vicon) > 5.0, side
        assert np.nanmax(np.abs(hips["davis"][side] - hips["template"][side])) > 5.0


def test_an_unknown_hip_joint_centre_rule_is_refused_with_the_choices(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main(["motion", str(tmp_path / "x.c3d"), "--hip-joint-centre", "vicon"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "--hip-joint-centre: invalid choice: 'vicon'" in err and "davis" in err and "template" in err
