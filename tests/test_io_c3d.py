"""C3D reader/writer and read_emg on C3D files: real files of three vendors and synthetic ones."""

from __future__ import annotations

import struct
import warnings

import numpy as np
import pytest

from synergy_addon.errors import InputError, SynergyWarning
from synergy_addon.io import read_c3d, read_emg, write_c3d
from synergy_addon.io.c3d import _dec_to_ieee
from synergy_addon.recording import Event, MarkerRecording, Recording

PYOMECA_MUSCLES = {
    "Delt_ant", "Delt_med", "Delt_post", "Biceps", "Triceps", "Trap_sup", "Trap_inf",
    "Gd_dent", "Supra", "Infra", "Subscap", "Pec", "Gd_dors",
}  # fmt: skip


def _quiet_read(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        return read_c3d(path)


# ------------------------------------------------------------ c3d.org sample


def test_pc_and_mips_samples_read_the_same_numbers(shared_data):
    pc = _quiet_read(shared_data / "c3d_org_sample01" / "Eb015pi.c3d")
    sgi = _quiet_read(shared_data / "c3d_org_sample01" / "Eb015si.c3d")
    assert (pc.processor, sgi.processor) == ("Intel", "MIPS")
    assert pc.markers.positions.shape == (450, 26, 3)
    assert pc.markers.rate_hz == 50.0 and pc.analogs.rate_hz == 200.0
    assert pc.analogs.data.shape == (16, 1800)
    np.testing.assert_array_equal(pc.markers.positions, sgi.markers.positions)
    np.testing.assert_array_equal(pc.analogs.data, sgi.analogs.data)
    assert pc.markers.labels == sgi.markers.labels and pc.analogs.channels == sgi.analogs.channels
    assert [(e.label, round(e.time_s, 4)) for e in pc.events] == [("RIC", 2.72), ("RHS", 5.4), ("RTO", 7.32)]
    assert pc.events == sgi.events


def test_integer_sample_decoded_by_hand(shared_data):
    """First point and first analog sample of Eb015pi recomputed from the raw bytes."""
    path = shared_data / "c3d_org_sample01" / "Eb015pi.c3d"
    c = _quiet_read(path)
    raw = path.read_bytes()
    data_start = struct.unpack_from("<H", raw, 16)[0]
    scale = struct.unpack_from("<f", raw, 12)[0]
    x, y, z, _res = struct.unpack_from("<4h", raw, (data_start - 1) * 512)
    np.testing.assert_allclose(c.markers.positions[0, 0], np.array([x, y, z]) * scale / 1000.0, rtol=1e-12)
    n_points = struct.unpack_from("<H", raw, 2)[0]
    a0 = struct.unpack_from("<h", raw, (data_start - 1) * 512 + 8 * n_points)[0]
    offset = c.parameter("ANALOG", "OFFSET")[0]
    gain = c.parameter("ANALOG", "SCALE")[0] * c.parameter("ANALOG", "GEN_SCALE")
    assert c.analogs.data[0, 0] == pytest.approx((a0 - offset) * gain, rel=1e-12)
    # POINT:UNITS is mm: feet markers a few decimetres from the origin, not hundreds of metres
    assert 0.01 < np.nanmax(np.abs(c.markers.positions)) < 3.0
    assert np.isnan(c.markers.positions).any()


def test_force_plate_sample_has_no_emg(shared_data):
    path = shared_data / "c3d_org_sample01" / "Eb015pi.c3d"
    with pytest.warns(SynergyWarning, match="CH7"):
        with pytest.raises(InputError, match="no EMG channel") as err:
            read_emg(path)
    assert "Eb015pi.c3d" in str(err.value) and "FX1" in str(err.value)


# ------------------------------------------------------------ pyomeca (Vicon)


def test_pyomeca_markers_and_analogs(shared_data):
    c = _quiet_read(shared_data / "pyomeca_arm_lifting" / "markers_analogs.c3d")
    assert c.markers.positions.shape == (580, 51, 3) and c.markers.rate_hz == 100.0
    assert c.analogs.data.shape == (38, 11600) and c.analogs.rate_hz == 2000.0
    gaps = np.isnan(c.markers.positions[:, :, 0]).mean()
    assert 0.002 < gaps < 0.03  # the README: about 1% gaps
    # millimetres became metres: a person in a lab, within a few metres of the origin
    assert np.nanmax(np.abs(c.markers.positions)) < 5.0
    assert "Delt_ant.EMG1" in c.analogs.channels
    assert c.analog_descriptions[c.analogs.channels.index("Delt_ant.EMG1")].startswith("Delsys Trigno")


def test_pyomeca_read_emg_takes_the_13_muscles(shared_data):
    path = shared_data / "pyomeca_arm_lifting" / "markers_analogs.c3d"
    with pytest.warns(SynergyWarning, match="19 unused EMG slot"):
        emg = read_emg(path)
    assert set(emg.channels) == PYOMECA_MUSCLES and len(emg.channels) == 13
    assert emg.rate_hz == 2000.0 and emg.data.shape == (13, 11600)
    assert any("Sensor 12.EMG12" in n for n in emg.notes)
    # surface EMG in volts: peaks of a few millivolts at most
    assert 1e-5 < np.abs(emg.data).max() < 0.01
    c = _quiet_read(path)
    np.testing.assert_array_equal(emg.channel("Biceps"), c.analogs.channel("Biceps.EMG4"))


def test_read_emg_requested_channels(shared_data):
    path = shared_data / "pyomeca_arm_lifting" / "markers_analogs.c3d"
    emg = read_emg(path, ["biceps", "Delt_ant.EMG1"])
    assert emg.channels == ["Biceps", "Delt_ant"]
    with pytest.raises(InputError, match=r"no EMG channel named 'Bicep'\. Did you mean 'Biceps'\?") as err:
        read_emg(path, ["Delt_ant", "Bicep"])
    assert "markers_analogs.c3d" in str(err.value)
    with pytest.raises(InputError, match="only zeros") as err:
        read_emg(path, ["Sensor 12.EMG12"])
    assert "channel 'Sensor 12.EMG12'" in str(err.value)


# ------------------------------------------------------------ BTS


def test_bts_mv_channels_in_volts(shared_data):
    path = shared_data / "ezc3d_bts" / "BTS.c3d"
    c = _quiet_read(path)
    assert c.analogs.rate_hz == 1000.0 and c.analogs.data.shape[0] == 44
    i = c.analogs.channels.index("Left Rectus femoris")
    assert c.analogs.units[i] == "mV"
    # recompute that channel from the raw file (float storage) and the ANALOG parameters
    raw = path.read_bytes()
    start = (int(c.parameter("POINT", "DATA_START")) - 1) * 512
    n_points = int(c.parameter("POINT", "USED"))
    frame_words = 4 * n_points + 44 * 10
    words = np.frombuffer(raw, "<f4", count=frame_words * 3, offset=start).reshape(3, frame_words)
    analog = words[:, 4 * n_points :].reshape(30, 44)[:, i].astype(np.float64)
    offset = c.parameter("ANALOG", "OFFSET")[i]
    gain = c.parameter("ANALOG", "SCALE")[i] * c.parameter("ANALOG", "GEN_SCALE")
    np.testing.assert_allclose(c.analogs.data[i, :30], (analog - offset) * gain * 1e-3, rtol=1e-12)
    emg = read_emg(path)
    assert emg.channels == [ch for ch in c.analogs.channels if "Platform" not in ch and ch[0] not in "FM"]
    assert len(emg.channels) == 8 and all(u == "V" for u in emg.units)  # relabelled once converted
    assert not any(ch.startswith(("Fx", "Fz", "Mx")) for ch in emg.channels)
    assert 1e-5 < np.abs(emg.data).max() < 5e-3  # volts, not millivolts


# ------------------------------------------------------------ writer round trips


def _synthetic(seed: int = 3) -> tuple[MarkerRecording, Recording, list[Event]]:
    rng = np.random.default_rng(seed)
    pos = rng.normal(size=(40, 3, 3))
    pos[5:9, 1] = np.nan
    markers = MarkerRecording(["RSHO", "RELB", "RWRA"], 100.0, pos, start_time_s=0.2)
    analogs = Recording(["Biceps", "Triceps"], 1000.0, rng.normal(size=(2, 400)) * 1e-3, start_time_s=0.2)
    events = [Event("Foot Strike", 0.35, "Left"), Event("Release", 61.5, "Right")]
    return markers, analogs, events


@pytest.mark.parametrize("processor", ["Intel", "DEC", "MIPS"])
def test_write_read_round_trip(tmp_path, processor):
    markers, analogs, events = _synthetic()
    path = tmp_path / "trial.c3d"
    write_c3d(path, markers, analogs, events, processor=processor)
    c = read_c3d(path)
    assert c.processor == processor
    assert c.markers.labels == markers.labels and c.analogs.channels == analogs.channels
    np.testing.assert_array_equal(np.isnan(c.markers.positions), np.isnan(markers.positions))
    # float32 storage in millimetres
    np.testing.assert_allclose(c.markers.positions, markers.positions, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(c.analogs.data, analogs.data, rtol=1e-6, atol=1e-12)
    assert c.markers.start_time_s == pytest.approx(0.2) and c.analogs.start_time_s == pytest.approx(0.2)
    assert c.analogs.rate_hz == 1000.0 and c.markers.rate_hz == 100.0
    assert [(e.label, e.context) for e in c.events] == [("Foot Strike", "Left"), ("Release", "Right")]
    assert [e.time_s for e in c.events] == [0.35, 61.5]  # float32 times read back as the decimals written
    assert not c.notes


def test_dec_float_known_bytes():
    # VAX F-float 1.0 is stored 0x80 0x40 0x00 0x00; -2.5 is 0x20 0xC1 0x00 0x00
    raw = np.frombuffer(bytes([0x80, 0x40, 0, 0, 0x20, 0xC1, 0, 0, 0, 0, 0, 0]), "<u4")
    np.testing.assert_array_equal(_dec_to_ieee(raw), [1.0, -2.5, 0.0])


def test_analog_only_file(tmp_path):
    _, analogs, _ = _synthetic()
    write_c3d(tmp_path / "a.c3d", analogs=analogs)
    c = read_c3d(tmp_path / "a.c3d")
    assert c.markers.positions.shape == (400, 0, 3)
    np.testing.assert_allclose(c.analogs.data, analogs.data, rtol=1e-6)
    assert read_emg(tmp_path / "a.c3d").channels == ["Biceps", "Triceps"]


def test_writer_rejects_rates_that_do_not_divide(tmp_path):
    markers, analogs, _ = _synthetic()
    bad = Recording(analogs.channels, 1050.0, analogs.data)
    with pytest.raises(InputError, match="whole multiple"):
        write_c3d(tmp_path / "x.c3d", markers, bad)
    assert not (tmp_path / "x.c3d").exists()


# ------------------------------------------------------------ bad input


def test_truncated_data_block(tmp_path):
    markers, analogs, _ = _synthetic()
    write_c3d(tmp_path / "full.c3d", markers, analogs)
    raw = (tmp_path / "full.c3d").read_bytes()
    frame_bytes = (4 * 3 + 2 * 10) * 4
    data_start = (struct.unpack_from("<H", raw, 16)[0] - 1) * 512
    (tmp_path / "cut.c3d").write_bytes(raw[: data_start + 25 * frame_bytes + 7])
    with pytest.warns(SynergyWarning, match="25 of 40 frames"):
        c = read_c3d(tmp_path / "cut.c3d")
    assert c.markers.n_frames == 25 and c.analogs.n_samples == 250
    assert any("25 of 40 frames" in n for n in c.analogs.notes)
    np.testing.assert_allclose(c.analogs.data, analogs.data[:, :250], rtol=1e-6)


def test_not_a_c3d_file(tmp_path):
    (tmp_path / "x.c3d").write_bytes(b"hello world" * 100)
    with pytest.raises(InputError, match="not a C3D file") as err:
        read_c3d(tmp_path / "x.c3d")
    assert "x.c3d" in str(err.value)
    (tmp_path / "short.c3d").write_bytes(b"\x02\x50")
    with pytest.raises(InputError, match="too short"):
        read_c3d(tmp_path / "short.c3d")
    with pytest.raises(InputError, match="no such file"):
        read_emg(tmp_path / "missing.c3d")


def test_unknown_unit_warns_and_keeps_numbers(tmp_path):
    _, analogs, _ = _synthetic()
    write_c3d(tmp_path / "u.c3d", analogs=analogs)
    raw = bytearray((tmp_path / "u.c3d").read_bytes())
    # ANALOG:UNITS is the second "UNITS" parameter; its two 1-character labels follow the dimensions
    at = raw.index(b"UNITS", raw.index(b"UNITS") + 1) + 5 + 2 + 1 + 1 + 2
    assert raw[at : at + 2] == b"VV"
    raw[at + 1 : at + 2] = b"X"
    (tmp_path / "u.c3d").write_bytes(bytes(raw))
    with pytest.warns(SynergyWarning, match=r"'Triceps' \(X\)"):
        c = read_c3d(tmp_path / "u.c3d")
    np.testing.assert_allclose(c.analogs.data, analogs.data, rtol=1e-6)
    with pytest.warns(SynergyWarning) as record:
        read_emg(tmp_path / "u.c3d")
    messages = [str(w.message) for w in record]
    # one warning from the file reader, one from the EMG selection
    assert any("'Triceps' (X) are not in a voltage unit; their numbers were kept" in m for m in messages)
    assert any("'Triceps' (X) are not in a voltage unit; their numbers are used" in m for m in messages)


def test_duplicate_labels_renamed(tmp_path):
    _, analogs, _ = _synthetic()
    dup = Recording(["Biceps", "Biceps"], analogs.rate_hz, analogs.data)
    write_c3d(tmp_path / "d.c3d", analogs=dup)
    with pytest.warns(SynergyWarning, match="'Biceps' appears more than once"):
        c = read_c3d(tmp_path / "d.c3d")
    assert c.analogs.channels == ["Biceps", "Biceps_2"]


def test_nan_samples_are_reported_with_channel_and_time(tmp_path):
    _, analogs, _ = _synthetic()
    data = analogs.data.copy()
    data[1, 150:160] = np.nan
    write_c3d(tmp_path / "n.c3d", analogs=Recording(analogs.channels, 1000.0, data))
    with pytest.warns(
        SynergyWarning, match=r"channel 'Triceps' has 10 missing \(NaN\) samples, the first at t = 0.150 s"
    ):
        emg = read_emg(tmp_path / "n.c3d")
    assert np.isnan(emg.data[1, 150:160]).all()


def test_multidimensional_parameters(shared_data):
    for name in ("Eb015pi.c3d", "Eb015si.c3d"):
        c = _quiet_read(shared_data / "c3d_org_sample01" / name)
        # CHANNEL is 6 x 2 in the file (first index fastest): one row per plate here
        np.testing.assert_array_equal(
            c.parameter("FORCE_PLATFORM", "CHANNEL"), [[1, 2, 3, 4, 5, 6], [9, 10, 11, 12, 13, 14]]
        )
        corners = c.parameter("FORCE_PLATFORM", "CORNERS")
        assert corners.shape == (2, 4, 3)
        # plate 2's first channel is FX2, as the labels say
        assert c.analogs.channels[9 - 1] == "FX2"
        assert c.parameters["POINT"]["LABELS"].dims == (4, 48)  # 48 slots, 26 used
        assert len(c.parameter("POINT", "LABELS")) == 48
        assert c.parameter("SUBJECT", "MISSING", "none") == "none"


def test_data_block_missing(tmp_path):
    markers, analogs, _ = _synthetic()
    write_c3d(tmp_path / "full.c3d", markers, analogs)
    raw = (tmp_path / "full.c3d").read_bytes()
    data_start = (struct.unpack_from("<H", raw, 16)[0] - 1) * 512
    (tmp_path / "params_only.c3d").write_bytes(raw[:data_start])
    with pytest.raises(InputError, match="promises 40 frames but the data block .* is missing"):
        read_c3d(tmp_path / "params_only.c3d")


def test_more_than_255_labels(tmp_path):
    rng = np.random.default_rng(9)
    markers = MarkerRecording([f"M{i:03d}" for i in range(300)], 50.0, rng.normal(size=(4, 300, 3)))
    analogs = Recording([f"EMG{i}" for i in range(260)], 100.0, rng.normal(size=(260, 8)))
    write_c3d(tmp_path / "big.c3d", markers, analogs)
    c = read_c3d(tmp_path / "big.c3d")
    assert "LABELS2" in c.parameters["POINT"] and "SCALE2" in c.parameters["ANALOG"]
    assert c.markers.labels == markers.labels and c.analogs.channels == analogs.channels
    np.testing.assert_allclose(c.markers.positions, markers.positions, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(c.analogs.data, analogs.data, rtol=1e-6)


def test_writer_refuses_markers_and_analogs_out_of_step(tmp_path):
    markers, analogs, _ = _synthetic()
    late = Recording(analogs.channels, analogs.rate_hz, analogs.data, start_time_s=0.5)
    with pytest.raises(InputError, match="must start together"):
        write_c3d(tmp_path / "x.c3d", markers, late)


# ------------------------------------------------------------ damaged files (issue: nothing silent)


@pytest.fixture
def c3d_bytes(tmp_path) -> bytes:
    markers, analogs, events = _synthetic()
    write_c3d(tmp_path / "good.c3d", markers, analogs, events)
    return (tmp_path / "good.c3d").read_bytes()


def _read_mutated(tmp_path, data: bytes, reader=read_c3d):
    path = tmp_path / "bad.c3d"
    path.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        return reader(path)


@pytest.mark.parametrize("block", [0, 1, 2])
def test_data_start_inside_the_header_uses_the_headers_copy(tmp_path, c3d_bytes, block):
    from mutate import set_c3d_number

    good = _read_mutated(tmp_path, c3d_bytes)
    bad = set_c3d_number(c3d_bytes, "POINT:DATA_START", block)
    path = tmp_path / "ds.c3d"
    path.write_bytes(bad)
    with pytest.warns(SynergyWarning, match=f"POINT:DATA_START is {block}.*header's copy"):
        c = read_c3d(path)
    # the same numbers as the undamaged file (it used to read the parameters as EMG)
    np.testing.assert_array_equal(c.analogs.data, good.analogs.data)
    np.testing.assert_array_equal(np.isnan(c.markers.positions), np.isnan(good.markers.positions))
    # negative control: with the header's copy damaged too there is nothing to trust
    from mutate import set_header_word

    with pytest.raises(InputError, match="the data must start after the parameter section"):
        _read_mutated(tmp_path, set_header_word(bad, 9, block))


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("ANALOG:RATE", float("inf"), "field 'ANALOG:RATE': item 1 is inf"),
        ("ANALOG:RATE", 1e9, "ANALOG:RATE.*must be from 0.01 to 100000 Hz"),
        ("ANALOG:RATE", -1000.0, "ANALOG:RATE.*must be from 0.01 to 100000 Hz"),
        ("POINT:RATE", float("nan"), "POINT:RATE': item 1 is nan"),
        ("POINT:USED", 0, "POINT:USED': is 0 but the header's point count"),
        ("POINT:USED", 32767, "POINT:USED': is 32767 but the header's point count"),
        ("POINT:USED", -1, "POINT:USED': is 65535 but the header's point count"),
        ("ANALOG:USED", 0, "ANALOG:USED': is 0 but the header's analog samples per frame"),
        (
            "POINT:SCALE",
            0.1,
            "POINT:SCALE': is 0.1 but the header's scale .* 16-bit integers, the other 32-bit floats",
        ),
        ("ANALOG:GEN_SCALE", 0.0, "ANALOG:GEN_SCALE': is 0"),
    ],
)
def test_damaged_fields_are_refused_by_name(tmp_path, c3d_bytes, key, value, message):
    from mutate import set_c3d_number

    for reader in (read_c3d, read_emg):
        with pytest.raises(InputError, match=message) as err:
            _read_mutated(tmp_path, set_c3d_number(c3d_bytes, key, value), reader)
        assert "bad.c3d" in str(err.value) and "cut short" not in str(err.value)


@pytest.mark.parametrize("key", ["ANALOG:OFFSET", "ANALOG:SCALE", "POINT:USED"])
def test_numbers_stored_as_text_are_refused(tmp_path, c3d_bytes, key):
    from mutate import set_c3d_type

    with pytest.raises(InputError, match=f"'{key}': is stored as text"):
        _read_mutated(tmp_path, set_c3d_type(c3d_bytes, key, -1))


def test_absurd_volts_and_positions_are_refused(tmp_path):
    markers, analogs, _ = _synthetic()
    analogs.data[1, 123] = 1e34
    write_c3d(tmp_path / "v.c3d", markers, analogs)
    with pytest.raises(
        InputError, match=r"channel 'Triceps', t = 0.323 s: a sample of 1e\+34 V is outside -100 to 100 V"
    ):
        read_c3d(tmp_path / "v.c3d")
    markers, analogs, _ = _synthetic()
    markers.positions[7, 0, 2] = 1e30
    write_c3d(tmp_path / "p.c3d", markers, analogs)
    with pytest.raises(
        InputError, match="channel 'RSHO'.*marker position of 1e\\+30 m is outside -1000 to 1000 m"
    ):
        read_c3d(tmp_path / "p.c3d")
    # negative control: 10 V and 100 m are read
    markers, analogs, _ = _synthetic()
    analogs.data[1, 123], markers.positions[7, 0, 2] = 10.0, 100.0
    write_c3d(tmp_path / "ok.c3d", markers, analogs)
    c = read_c3d(tmp_path / "ok.c3d")
    assert c.analogs.data[1, 123] == pytest.approx(10.0) and c.markers.positions[7, 0, 2] == pytest.approx(
        100.0
    )


def test_more_data_than_declared_is_refused(tmp_path, c3d_bytes):
    from mutate import set_c3d_number, set_header_word

    # the frame counts say 10 frames of the 40 the file holds: the counts are damaged, not the file cut
    bad = set_header_word(set_c3d_number(c3d_bytes, "POINT:FRAMES", 10), 5, 30)
    bad = set_c3d_number(bad, "TRIAL:ACTUAL_END_FIELD", 30)
    with pytest.raises(InputError, match="30 frames more than the 10 frames"):
        _read_mutated(tmp_path, bad)


def test_emg_format_of_the_config_picks_the_reader(tmp_path, c3d_bytes):
    path = tmp_path / "trial.bin"
    path.write_bytes(c3d_bytes)
    with pytest.raises(InputError, match="unknown file type '.bin'"):
        read_emg(path, channels=["Biceps"])
    rec = read_emg(path, channels=["Biceps"], format="c3d")
    assert rec.channels == ["Biceps"] and rec.rate_hz == 1000.0
    with pytest.raises(InputError, match="unknown EMG format 'xls'"):
        read_emg(path, format="xls")
    with pytest.raises(InputError, match="trial.bin"):
        read_emg(path, format="mat")  # the wrong reader: a clean refusal naming the file
