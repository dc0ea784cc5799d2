"""Marker sets: aliases, optional markers, the choice by coverage of the muscle-driven DoF."""

from pathlib import Path

import numpy as np
import pytest

from synergy_addon.errors import InputError
from synergy_addon.mocap.markers import (
    TEMPLATE_DIR,
    available_marker_sets,
    label_aliases,
    load_marker_set,
    marker_set_from_dict,
)
from synergy_addon.mocap.reader import guess_marker_set
from synergy_addon.recording import MarkerRecording


def _recording(labels):
    rng = np.random.default_rng(0)
    return MarkerRecording(list(labels), 100.0, rng.normal(size=(5, len(labels), 3)), source="lab.c3d")


def test_templates_ship_inside_the_package():
    assert TEMPLATE_DIR == Path(__file__).resolve().parents[1] / "synergy_addon" / "mocap" / "markersets"
    assert {"plug_in_gait_full_body", "plug_in_gait_lower_body", "opensim_arm26"} <= set(
        available_marker_sets()
    )


def test_rfrm_for_rfra_picks_the_full_body_set_with_the_arm():
    full = load_marker_set("plug_in_gait_full_body")
    labels = ["RFRM" if n == "RFRA" else "LFRM" if n == "LFRA" else n for n in full.names]
    rec = _recording(["Sub:" + n for n in labels])
    chosen = guess_marker_set(rec)
    assert chosen.name == "plug_in_gait_full_body"
    used, pos = chosen.match(rec)
    assert "RFRA" in used.names and pos.shape[1] == len(full.names)
    assert label_aliases("LFRA") == tuple("L" + a[1:] for a in label_aliases("RFRA"))
    # negative control: a label that is no alias of RFRA is not taken for it, and is named
    other = _recording(["Sub:" + ("RFOREARM" if n == "RFRA" else n) for n in full.names])
    with pytest.raises(InputError, match="not in the file: RFRA"):
        full.match(other)


def test_a_lower_body_file_picks_the_lower_body_set():
    lower = load_marker_set("plug_in_gait_lower_body")
    assert guess_marker_set(_recording(lower.names)).name == "plug_in_gait_lower_body"


def test_optional_markers_may_be_missing_required_ones_may_not():
    ms = marker_set_from_dict(
        {
            "markers": {
                "A": {"segment": "humerus_r", "offset": [0, 0, 0]},
                "B": {"segment": "humerus_r", "offset": [0, 0, -0.1], "optional": True},
                "C": {"segment": "ulna_r", "offset": [0, 0, -0.2], "aliases": ["ELB_X"]},
            }
        }
    )
    used, _ = ms.match(_recording(["A", "ELB_X"]))
    assert used.names == ["A", "C"] and any("optional" in n and "B" in n for n in used.notes)
    with pytest.raises(InputError, match=r"lab.c3d: 1 marker\(s\) of set .* not in the file: C"):
        ms.match(_recording(["A", "B"]))
    with pytest.raises(InputError, match="optional must be true or false"):
        marker_set_from_dict({"markers": {"A": {"segment": "pelvis", "optional": "yes"}}})
