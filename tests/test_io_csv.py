"""Vicon Nexus CSV and plain CSV readers, the CSV writer, and read_emg's dispatch."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from synergy_addon.errors import InputError, SynergyWarning
from synergy_addon.io import read_c3d, read_emg
from synergy_addon.io.nexus_csv import read_nexus_csv
from synergy_addon.io.plain_csv import read_plain_csv, write_csv

# ------------------------------------------------------------ Nexus


def test_abridged_nexus_export(shared_data):
    path = shared_data / "vicon_nexus_csv" / "abridged_data.csv"
    nexus = read_nexus_csv(path)
    a = nexus.analogs
    assert a.rate_hz == 300.0 and a.data.shape == (26, 6)
    assert a.channels[:3] == ["Fx", "Fy", "Fz"] and "Fx_2" in a.channels  # two plates
    assert nexus.analog_descriptions[a.channels.index("VL")] == "EMG2000 - Voltage"
    assert a.channel("VL")[0] == pytest.approx(0.0037236)
    assert a.channel("ST")[3] == pytest.approx(-0.00644379)
    assert a.start_time_s == 0.0
    m = nexus.markers
    assert m.labels == ["Angelica:HV", "Angelica:CM_E", "Angelica:CL_E", "Angelica:ELAST_DP"]
    assert m.rate_hz == 100.0
    np.testing.assert_allclose(m.positions[0, 0], [0.209331, 1.21974, 1.78067])
    assert np.isnan(m.positions[:, 1]).all() and np.isnan(m.positions[:, 3]).all()
    emg = read_emg(path)
    assert emg.channels == ["VL", "RF", "GMED", "TFL", "GMAXS", "GMAXI", "BF", "ST"]
    assert emg.rate_hz == 300.0


def test_pyomeca_csv_agrees_with_c3d(shared_data):
    folder = shared_data / "pyomeca_arm_lifting"
    nexus = read_nexus_csv(folder / "analogs.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        c3d = read_c3d(folder / "markers_analogs.c3d")
    assert nexus.analogs.rate_hz == c3d.analogs.rate_hz == 2000.0
    assert nexus.analogs.n_samples == c3d.analogs.n_samples == 11600
    emg = [ch for ch in c3d.analogs.channels if "EMG" in ch]
    assert len(emg) == 32
    worst = 0.0
    for label in emg:
        csv_name = label.split(".", 1)[1]  # 'Delt_ant.EMG1' -> the CSV's 'EMG1'
        a, b = c3d.analogs.channel(label), nexus.analogs.channel(csv_name)
        # the export prints 7 decimals (about 3 digits for EMG of 1e-5 V): at most half a unit apart
        np.testing.assert_allclose(b, a, rtol=0, atol=0.5e-7 * (1 + 1e-3))
        if np.any(a):
            worst = max(worst, np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(a**2)))
            assert np.corrcoef(a, b)[0, 1] > 0.9999
    print(f"pyomeca CSV vs C3D: worst relative RMS difference of an EMG channel {worst:.2e}")
    with pytest.warns(SynergyWarning, match="19 unused EMG slot"):
        picked = read_emg(folder / "analogs.csv")
    assert len(picked.channels) == 13 and "EMG1" in picked.channels and "1" not in picked.channels


def test_nexus_bad_section(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("Devices\n1000\n,,EMG\nFrame,Sub Frame,Biceps\n,,V\n1,0,abc\n")
    with pytest.raises(InputError, match="'abc' is not a number") as err:
        read_nexus_csv(p)
    assert "bad.csv" in str(err.value) and "line 6" in str(err.value) and "channel 'Biceps'" in str(err.value)
    p.write_text("Devices\nfast\n")
    with pytest.raises(InputError, match="no rate row"):
        read_nexus_csv(p)


def test_nexus_units_and_subframes(tmp_path):
    p = tmp_path / "mv.csv"
    rows = "\n".join(f"{1 + k // 4},{k % 4},{k * 0.5},{-k}" for k in range(8))
    p.write_text(f"Devices\n400\n,,Delsys - EMG,\nFrame,Sub Frame,Biceps,Triceps\n,,mV,uV\n{rows}\n")
    rec = read_emg(p)
    assert rec.rate_hz == 400.0 and rec.channels == ["Biceps", "Triceps"]
    np.testing.assert_allclose(rec.channel("Biceps"), np.arange(8) * 0.5e-3)
    np.testing.assert_allclose(rec.channel("Triceps"), -np.arange(8) * 1e-6)


# ------------------------------------------------------------ plain CSV


@pytest.mark.parametrize("sep", [",", ";", "\t"])
def test_plain_csv_time_column_and_separators(tmp_path, sep):
    t = 1.5 + np.arange(50) / 500.0
    x = np.sin(t)
    lines = [sep.join(["Time (s)", "Biceps", "Triceps (mV)"])]
    lines += [sep.join([f"{ti:.6f}", f"{a:.9g}", f"{2 * a:.9g}"]) for ti, a in zip(t, x)]
    p = tmp_path / "e.csv"
    p.write_text("\n".join(lines) + "\n")
    rec = read_plain_csv(p)
    assert rec.channels == ["Biceps", "Triceps"] and rec.units == ["V", "mV"]
    assert rec.rate_hz == 500.0 and rec.start_time_s == pytest.approx(1.5)
    np.testing.assert_allclose(rec.channel("Biceps"), x, rtol=1e-8)
    np.testing.assert_allclose(rec.channel("Triceps"), 2e-3 * x, rtol=1e-8)


def test_plain_csv_rate_given_and_columns(tmp_path):
    p = tmp_path / "e.txt"
    p.write_text("a\tb\tc\n1\t2\t3\n4\t5\t6\n")
    rec = read_emg(p, rate_hz=1000.0)
    assert rec.channels == ["a", "b", "c"] and rec.rate_hz == 1000.0
    np.testing.assert_array_equal(rec.data, [[1, 4], [2, 5], [3, 6]])
    assert read_plain_csv(p, rate_hz=10.0, columns=["c", "a"]).channels == ["c", "a"]
    with pytest.raises(InputError, match="no time column .* and no rate given"):
        read_plain_csv(p)
    with pytest.raises(InputError, match="no column named 'd'"):
        read_plain_csv(p, rate_hz=10.0, columns=["d"])
    with pytest.raises(InputError, match="no EMG channel named 'x'"):
        read_emg(p, ["x"], rate_hz=10.0)


def test_plain_csv_named_time_column_and_rate_mismatch(tmp_path):
    p = tmp_path / "e.csv"
    p.write_text("stamp,emg\n0.0,1\n0.01,2\n0.02,3\n")
    assert read_plain_csv(p, time_column="stamp").rate_hz == 100.0
    with pytest.raises(InputError, match="gives 100 Hz but rate_hz=200 Hz"):
        read_plain_csv(p, rate_hz=200.0, time_column="stamp")


def test_plain_csv_non_uniform_time_names_the_row(tmp_path):
    p = tmp_path / "e.csv"
    p.write_text("time,Biceps\n0.000,1\n0.001,2\n0.002,3\n0.0045,4\n0.0055,5\n")
    with pytest.raises(InputError, match="not uniform") as err:
        read_plain_csv(p)
    assert "row 5" in str(err.value) and "e.csv" in str(err.value)


def test_plain_csv_bad_cells(tmp_path):
    p = tmp_path / "e.csv"
    p.write_text("time,Biceps,Biceps\n0,1,2\n")
    with pytest.raises(InputError, match="appears more than once") as err:
        read_plain_csv(p)
    assert "channel 'Biceps'" in str(err.value)
    p.write_text("time,Biceps\n0,1\n0.1,x\n")
    with pytest.raises(InputError, match="'x' is not a number") as err:
        read_plain_csv(p)
    # the channel is named, not its column number
    assert "row 3" in str(err.value) and "channel 'Biceps'" in str(err.value)
    p.write_text("time,Biceps,Triceps\n0,1,2\n0.1,3\n0.2,4,5\n")
    with pytest.raises(InputError, match="2 values for 3 columns"):
        read_plain_csv(p)
    p.write_text("1,2\n3,4\n")
    with pytest.raises(InputError, match="header row of channel names"):
        read_plain_csv(p, rate_hz=10.0)
    p.write_text("time,Biceps\n0,1\n0.1,\n0.2,3\n")
    with pytest.warns(SynergyWarning, match="'Biceps' has 1 empty or NaN cells, the first in row 3"):
        rec = read_plain_csv(p)
    assert np.isnan(rec.data[0, 1])


def test_write_csv_round_trip(tmp_path):
    rng = np.random.default_rng(7)
    data = rng.normal(size=(3, 200)) * 1e-4
    write_csv(tmp_path / "w.csv", ["Delt_ant", "Biceps", "Pec"], data, 2000.0, start_time_s=0.25)
    rec = read_emg(tmp_path / "w.csv")
    assert rec.channels == ["Delt_ant", "Biceps", "Pec"] and rec.rate_hz == 2000.0
    assert rec.start_time_s == pytest.approx(0.25)
    np.testing.assert_allclose(rec.data, data, rtol=1e-8)
    assert (tmp_path / "w.csv").read_text().splitlines()[0] == "time,Delt_ant,Biceps,Pec"
    assert [p.name for p in tmp_path.iterdir()] == ["w.csv"]  # no temporary file left


def test_read_emg_all_zero_plain_columns_skipped(tmp_path):
    p = tmp_path / "z.csv"
    p.write_text("t,Biceps,Spare\n0,1,0\n0.5,2,0\n1.0,3,0\n")
    with pytest.warns(SynergyWarning, match="unused EMG slot.*Spare"):
        rec = read_emg(p)
    assert rec.channels == ["Biceps"] and rec.rate_hz == 2.0


def test_unknown_extension(tmp_path):
    p = tmp_path / "trial.xyz"
    p.write_text("nothing")
    with pytest.raises(InputError, match="unknown file type '.xyz'") as err:
        read_emg(p)
    assert "trial.xyz" in str(err.value)


def test_plain_csv_cut_short_mid_row(tmp_path):
    p = tmp_path / "cut.csv"
    p.write_text("time,Biceps,Triceps\n0,1,2\n0.1,3,4\n0.2,5,6\n0.3,7")
    with pytest.warns(SynergyWarning, match=r"last row \(5\) is incomplete"):
        rec = read_plain_csv(p)
    assert rec.n_samples == 3 and rec.rate_hz == 10.0 and "cut short" in rec.notes[0]


def test_read_emg_rate_disagreement_and_options(shared_data):
    path = shared_data / "vicon_nexus_csv" / "abridged_data.csv"
    assert read_emg(path, rate_hz=300.0).rate_hz == 300.0
    with pytest.raises(InputError, match="sampled at 300 Hz but 1000 Hz was given") as err:
        read_emg(path, rate_hz=1000.0)
    assert "abridged_data.csv" in str(err.value)
    with pytest.raises(InputError, match="option 'variable' does not apply"):
        read_emg(path, variable="x")


@pytest.mark.parametrize(
    ("label", "description", "expected"),
    [
        ("Delt_ant.EMG1", "Delsys Trigno EMG 2.0::Sensor 1", True),
        ("Left Rectus femoris", "", True),
        ("R_GASTROC_MED", "", True),
        ("EMG 3", "", True),
        ("VL", "EMG2000 - Voltage", True),
        ("GMAXS", "", True),
        ("Gd_dors.IM EMG13", "", True),
        ("Fx1", "Platform 1 : Fx", False),
        ("Mz", "", False),
        ("FZ2", "FORCE Z-COMP 2", False),
        ("CH7", "X-ACCELEROMETER", False),
        ("Voltage.1", "Analog EMG::Voltage [10,1]", False),
        ("Biceps", "force transducer", False),
        ("Trigger", "", False),
    ],
)
def test_emg_label_rule(label, description, expected):
    from synergy_addon.io import is_emg_label

    assert is_emg_label(label, description) is expected


def test_emg_by_description_when_no_label_qualifies():
    from synergy_addon.io import pick_emg_channels
    from synergy_addon.recording import Recording

    rec = Recording(
        ["A1", "A2", "A3"], 1000.0, np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]), source="x.c3d"
    )
    picked = pick_emg_channels(rec, ["Noraxon EMG", "Force plate", "EMG probe 2"])
    assert picked.channels == ["A1", "A3"]
    with pytest.raises(InputError, match="no EMG channel found") as err:
        pick_emg_channels(rec, ["", "", ""])
    assert str(err.value).startswith("x.c3d:") and "A1, A2, A3" in str(err.value)
    with pytest.raises(InputError, match="requested twice"):
        pick_emg_channels(rec, None, ["A1", "a1"])


def test_nexus_cut_short(tmp_path):
    p = tmp_path / "cut.csv"
    rows = "\n".join(f"{1 + k // 2},{k % 2},{k * 0.5},{-k}" for k in range(6))
    p.write_text(f"Devices\n200\n,,EMG,\nFrame,Sub Frame,Biceps,Triceps\n,,V,V\n{rows}\n4,0,3.0")
    with pytest.warns(SynergyWarning, match=r"last Devices row \(line 12\) is incomplete"):
        nexus = read_nexus_csv(p)
    assert nexus.analogs.n_samples == 6 and "cut short" in nexus.analogs.notes[-1]
    np.testing.assert_allclose(nexus.analogs.channel("Triceps"), -np.arange(6))


def test_nexus_devices_rate_written_as_frame_rate(tmp_path):
    p = tmp_path / "old.csv"
    dev = "\n".join(f"{1 + k // 10},{k % 10},{k}" for k in range(20))
    traj = "1,0,1,2,3\n2,0,4,5,6"
    p.write_text(
        f"Devices\n100\n,,EMG\nFrame,Sub Frame,Biceps\n,,V\n{dev}\n\n"
        f"Trajectories\n100\n,,S:HEAD,,\nFrame,Sub Frame,X,Y,Z\n,,mm,mm,mm\n{traj}\n"
    )
    nexus = read_nexus_csv(p)
    assert nexus.markers.rate_hz == 100.0 and nexus.analogs.rate_hz == 1000.0
    assert any("sub-frames per frame" in n for n in nexus.analogs.notes)
    np.testing.assert_allclose(nexus.markers.positions[1, 0], [0.004, 0.005, 0.006])


def test_nan_cells_are_reported_once(tmp_path):
    p = tmp_path / "gap.csv"
    p.write_text("time,Biceps,Triceps\n0,1,2\n0.1,,3\n0.2,3,4\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = read_emg(p)
    said = [str(w.message) for w in caught if "NaN" in str(w.message)]
    assert len(said) == 1 and "'Biceps' has 1 empty or NaN cells, the first in row 3" in said[0]
    assert np.isnan(rec.data[0, 1])


# --- damaged rows and absurd values (one sentence naming the file, the row and the channel)


def test_stray_separator_is_refused_not_shifted(tmp_path):
    p = tmp_path / "stray.csv"
    p.write_text("time,Biceps,Triceps\n0,1,2\n0.001,,3,4\n0.002,5,6\n")
    with pytest.raises(InputError, match=r"row 3.*4 values for 3 columns \(a stray ','"):
        read_plain_csv(p)
    p.write_text("time,Biceps,Triceps\n0,1,2,\n0.001,3,4,\n")  # trailing separators are no shift
    np.testing.assert_allclose(read_plain_csv(p).data, [[1, 3], [2, 4]])


def test_absurd_volts_and_infinity_are_refused(tmp_path):
    p = tmp_path / "v.csv"
    p.write_text("time,Biceps (uV),Triceps (uV)\n0,1,2\n0.001,1e40,3\n0.002,5,6\n")
    with pytest.raises(
        InputError, match=r"channel 'Biceps', t = 0.001 s: a sample of 1e\+34 V is outside -100 to 100 V"
    ):
        read_plain_csv(p)
    p.write_text("time,Biceps,Triceps\n0,1,2\n0.001,inf,3\n0.002,5,6\n")
    with pytest.raises(InputError, match="channel 'Biceps'.*sample of inf"):
        read_plain_csv(p)
    p.write_text("time,Biceps,Triceps\n0,1,2\n0.001,,3\n0.002,5,6\n")  # negative control: a gap is a gap
    with pytest.warns(SynergyWarning, match="empty or NaN"):
        assert np.isnan(read_plain_csv(p).data[0, 1])
    # unit-less columns are volts: read as such, and refused as EMG above 100 V
    p.write_text("time,Biceps,Triceps\n0,1,2\n0.001,5000,3\n0.002,5,6\n")
    assert read_plain_csv(p).data[0, 1] == 5000.0
    with pytest.raises(InputError, match="5000 V is outside -100 to 100 V.*mV or uV"):
        read_emg(p, channels=["Biceps"])


def test_absurd_rates_are_refused(tmp_path):
    p = tmp_path / "r.csv"
    p.write_text("time,Biceps\n0,1\n1e-300,2\n2e-300,3\n")
    with pytest.raises(InputError, match="must be from 0.01 to 100000 Hz"):
        read_plain_csv(p)
    p.write_text("Biceps\n1\n2\n")
    with pytest.raises(InputError, match="rate_hz.*inf"):
        read_plain_csv(p, rate_hz=float("inf"))


def test_last_row_without_line_end_is_dropped(tmp_path):
    p = tmp_path / "cut.csv"
    p.write_text("time,Biceps,Triceps\n0,1,2\n0.001,3,4\n0.002,5,6\n0.003,7,8.2")  # maybe 8.25 before the cut
    with pytest.warns(SynergyWarning, match="cut short"):
        rec = read_plain_csv(p)
    assert rec.n_samples == 3
    p.write_text("time,Biceps,Triceps\n0,1,2\n0.001,3,4\n0.002,5,6\n0.003,7,8.2\n")  # negative control
    assert read_plain_csv(p).n_samples == 4


def test_nexus_bad_sub_frames_and_rates(tmp_path):
    p = tmp_path / "n.csv"
    p.write_text("Devices\n1e300\n,,EMG\nFrame,Sub Frame,Biceps\n,,V\n1,0,0.1\n1,1,0.2\n")
    with pytest.raises(InputError, match="Devices rate.*must be from 0.01 to 100000 Hz"):
        read_nexus_csv(p)
    p.write_text("Devices\n1000\n,,EMG\nFrame,Sub Frame,Biceps\n,,V\n1,,0.1\n1,,0.2\n")
    assert read_nexus_csv(p).analogs.n_samples == 2  # an empty Sub Frame column is one sub-frame
    p.write_text("Devices\n1000\n,,EMG\nFrame,Sub Frame,Biceps\n,,V\n1,0,0.1\n1,0.5,0.2\n")
    with pytest.raises(InputError, match="Sub Frame"):
        read_nexus_csv(p)
