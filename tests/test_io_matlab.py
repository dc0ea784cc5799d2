"""MATLAB .mat reader (layouts, orientation, v7.3 refusal) and writer."""

from __future__ import annotations

import re

import numpy as np
import pytest
import scipy.io

from synergy_addon.errors import InputError
from synergy_addon.io import read_emg
from synergy_addon.io.matlab import read_mat, write_mat
from synergy_addon.recording import Recording


def _rec(seed: int = 5) -> Recording:
    rng = np.random.default_rng(seed)
    return Recording(
        ["Biceps", "Triceps", "Delt_ant"], 1500.0, rng.normal(size=(3, 300)) * 1e-4, start_time_s=0.3
    )


def test_round_trip(tmp_path):
    rec = _rec()
    write_mat(tmp_path / "r.mat", rec)
    back = read_mat(tmp_path / "r.mat")
    assert back.channels == rec.channels and back.rate_hz == 1500.0 and back.start_time_s == 0.3
    np.testing.assert_array_equal(back.data, rec.data)
    assert read_emg(tmp_path / "r.mat", ["Delt_ant"]).channels == ["Delt_ant"]


def test_struct_samples_by_channels_in_millivolts(tmp_path):
    rec = _rec()
    names = np.array(rec.channels, dtype=object)
    scipy.io.savemat(
        tmp_path / "s.mat", {"trial": {"emg": rec.data.T * 1e3, "Fs": 1500, "muscles": names, "units": "mV"}}
    )
    back = read_emg(tmp_path / "s.mat")
    assert back.channels == rec.channels and back.rate_hz == 1500.0
    np.testing.assert_allclose(back.data, rec.data, rtol=1e-12)
    # negative control: the same numbers said to be in volts are read 1000 times larger
    scipy.io.savemat(
        tmp_path / "v.mat", {"trial": {"emg": rec.data.T * 1e3, "Fs": 1500, "muscles": names, "units": "V"}}
    )
    assert not np.allclose(read_emg(tmp_path / "v.mat").data, rec.data, rtol=1e-12)


def test_time_vector_and_no_names(tmp_path):
    rec = _rec()
    t = 2.0 + np.arange(300) / 1500.0
    scipy.io.savemat(tmp_path / "t.mat", {"data": rec.data.T, "time": t})
    back = read_mat(tmp_path / "t.mat")
    assert back.channels == ["ch1", "ch2", "ch3"] and back.rate_hz == 1500.0
    assert back.start_time_s == pytest.approx(2.0)
    np.testing.assert_array_equal(back.data, rec.data)


def test_named_struct_among_several(tmp_path):
    rec = _rec()
    s = {"data": rec.data, "fs": 1500.0, "labels": np.array(rec.channels, dtype=object)}
    scipy.io.savemat(tmp_path / "m.mat", {"a": s, "b": s})
    with pytest.raises(InputError, match="several structs"):
        read_mat(tmp_path / "m.mat")
    assert read_mat(tmp_path / "m.mat", variable="b").channels == rec.channels
    with pytest.raises(InputError, match="no struct named 'c'"):
        read_mat(tmp_path / "m.mat", variable="c")


def test_bad_mat_files(tmp_path):
    rec = _rec()
    scipy.io.savemat(tmp_path / "n.mat", {"data": rec.data})
    with pytest.raises(InputError, match="no sampling rate"):
        read_mat(tmp_path / "n.mat")
    assert read_mat(tmp_path / "n.mat", rate_hz=1500.0).rate_hz == 1500.0
    scipy.io.savemat(
        tmp_path / "w.mat", {"data": rec.data, "fs": 1500, "labels": np.array(["a", "b"], dtype=object)}
    )
    with pytest.raises(InputError, match="2 names for a 3 x 300 matrix"):
        read_mat(tmp_path / "w.mat")
    scipy.io.savemat(tmp_path / "e.mat", {"other": 1})
    with pytest.raises(InputError, match="no data matrix") as err:
        read_mat(tmp_path / "e.mat")
    assert "other" in str(err.value)
    # a v7.3 file starts with a 128-byte MATLAB text header, then HDF5
    (tmp_path / "h.mat").write_bytes(
        b"MATLAB 7.3 MAT-file, Platform: GLNXA64".ljust(512, b" ") + b"\x89HDF\r\n\x1a\n"
    )
    with pytest.raises(InputError, match="-v7") as err:
        read_emg(tmp_path / "h.mat")
    assert "h.mat" in str(err.value)
    (tmp_path / "g.mat").write_bytes(b"garbage" * 50)
    with pytest.raises(InputError, match="not a readable MATLAB"):
        read_mat(tmp_path / "g.mat")


@pytest.mark.parametrize(
    "start, shown", [("abc", "'abc'"), (np.zeros(0), "empty"), (np.array([1.0, 2.0]), "[1.0, 2.0]")]
)
def test_start_time_that_is_not_one_number_is_refused(tmp_path, start, shown):
    path = tmp_path / "s.mat"
    scipy.io.savemat(path, {"data": np.ones((2, 50)) * 1e-3, "fs": 1000.0, "start_time_s": start})
    with pytest.raises(InputError, match=f"field 'start_time_s': is {re.escape(shown)}"):
        read_mat(path)
    scipy.io.savemat(path, {"data": np.ones((2, 50)) * 1e-3, "fs": 1000.0, "start_time_s": 2.5})
    assert read_mat(path).start_time_s == 2.5  # negative control


def test_absurd_samples_and_rates_are_refused(tmp_path):
    path = tmp_path / "v.mat"
    data = np.ones((2, 50)) * 1e-3
    data[1, 7] = 1e34
    scipy.io.savemat(path, {"data": data, "fs": 1000.0})
    with pytest.raises(InputError, match=r"channel 'ch2', t = 0.007 s: a sample of 1e\+34 V"):
        read_mat(path)
    data[1, 7] = np.inf
    scipy.io.savemat(path, {"data": data, "fs": 1000.0})
    with pytest.raises(InputError, match="sample of inf"):
        read_mat(path)
    data[1, 7] = np.nan  # a gap: read
    scipy.io.savemat(path, {"data": data, "fs": 1e300})
    with pytest.raises(InputError, match="field 'fs'.*must be from 0.01 to 100000 Hz"):
        read_mat(path)
    scipy.io.savemat(path, {"data": data, "fs": 1000.0})
    assert np.isnan(read_mat(path).data[1, 7])
