"""Seeded fuzzing of every reader: a clean refusal or a correct read, never a traceback, a hang or a wrong value.

Each sample file (the bundled generated throw, cut small, and the real
recordings of ../shared/data read in place) is mutated: truncated, bytes
flipped, header fields set to 0, -1, huge, text or NaN, data cells likewise.
Each case runs under a time limit and must end in one of:

* a refusal: an ``InputError`` whose message names the file;
* a read whose every number is within the readers' limits (no infinity,
  rates, volts, positions and angles in range) and, for a truncation or a
  *structural* field (a count, a rate, a scale, a data offset, a frame
  time, a time cell), the same numbers as the undamaged file (a prefix of
  them for a truncation): a structural field can move every value, so a
  read that differs is a silent wrong result.

Any other exception, a hang or a silent wrong result fails the test; the
counts are printed (``pytest -s`` shows them).
"""

from __future__ import annotations

import signal
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from conftest import SHARED_DATA
from mutate import c3d_slots, set_c3d_number, set_c3d_type, set_header_word

from synergy_addon.errors import InputError, SynergyWarning
from synergy_addon.io import limits, read_c3d, write_c3d
from synergy_addon.io.bvh import read_bvh
from synergy_addon.io.matlab import read_mat, write_mat
from synergy_addon.io.nexus_csv import read_nexus_csv
from synergy_addon.io.opensim import read_mot, read_trc, write_trc
from synergy_addon.io.plain_csv import read_plain_csv

pytestmark = pytest.mark.skipif(
    not hasattr(signal, "SIGALRM"), reason="the per-case time limit needs SIGALRM"
)

SEED = 20161
TIME_LIMIT_S = 3.0
SAMPLES = Path(__file__).resolve().parents[1] / "samples" / "throwing"
BAD_TEXT = ("0", "-1", "1e300", "abc", "nan")


class Hang(Exception):
    pass


@dataclass
class Case:
    name: str
    data: bytes
    kind: str  # "truncate", "flip", "field", "value"


# ------------------------------------------------------------------ seeds (small files)


def _small_c3d(tmp: Path) -> Path:
    c = read_c3d(SAMPLES / "throwing.c3d")
    m = c.markers
    m.positions, m.events = m.positions[:40], []
    a = c.analogs
    a.data, a.events = a.data[:, :400], []
    path = tmp / "throw.c3d"
    write_c3d(path, m, a, [])
    return path


def _head_lines(src: Path, dst: Path, n: int, fix=lambda t: t) -> Path:
    lines = src.read_text().splitlines()[:n]
    dst.write_text(fix("\n".join(lines) + "\n"))
    return dst


def _seeds(tmp: Path) -> list[tuple[Path, object]]:
    c3d = _small_c3d(tmp)
    bvh_lines = (SAMPLES / "throwing.bvh").read_text().splitlines()
    k = bvh_lines.index("MOTION")
    bvh = _head_lines(SAMPLES / "throwing.bvh", tmp / "throw.bvh", k + 3 + 30,
                      lambda t: t.replace("Frames: 2960", "Frames: 30"))  # fmt: skip
    mot = _head_lines(
        SAMPLES / "throwing.mot", tmp / "throw.mot", 7 + 30, lambda t: t.replace("nRows=2960", "nRows=30")
    )
    csv = _head_lines(SAMPLES / "throwing_emg.csv", tmp / "throw.csv", 1 + 300)
    mat = tmp / "throw.mat"
    write_mat(mat, read_plain_csv(csv))
    trc = tmp / "throw.trc"
    write_trc(trc, read_c3d(c3d).markers)
    seeds = [(c3d, read_c3d), (bvh, read_bvh), (mot, read_mot), (csv, read_plain_csv), (mat, read_mat),
             (trc, read_trc)]  # fmt: skip
    real = [("c3d_org_sample01/Eb015pi.c3d", read_c3d), ("btk_gait/Gait.c3d", read_c3d),
            ("vicon_nexus_csv/abridged_data.csv", read_nexus_csv),
            ("opensim_arm26/arm26_InverseKinematics.mot", read_mot),
            ("opensim_arm26/arm26_elbow_flex.trc", read_trc)]  # fmt: skip
    present = [(SHARED_DATA / name, reader) for name, reader in real if (SHARED_DATA / name).is_file()]
    if len(present) < len(real):
        # the bundled seeds still run; the real ones are read in place where they are
        print(f"\nfuzz: {len(real) - len(present)} of {len(real)} real recordings absent from {SHARED_DATA}")
    return seeds + present


# ------------------------------------------------------------------ mutations

# C3D fields whose damage can move every value: a read must then equal the undamaged file
C3D_STRUCTURAL = ("POINT:USED", "POINT:SCALE", "POINT:RATE", "POINT:DATA_START", "POINT:FRAMES", "ANALOG:USED",
                  "ANALOG:RATE", "TRIAL:ACTUAL_START_FIELD", "TRIAL:ACTUAL_END_FIELD")  # fmt: skip
C3D_HEADER_WORDS = (2, 3, 4, 5, 9, 10)


def _c3d_fields(buf: bytes, rng) -> list[Case]:
    out = []
    slots = c3d_slots(buf)
    for key, slot in slots.items():
        if slot.dtype not in (1, 2, 4) or slot.size == 0:
            continue
        value = rng.choice(
            [0, -1, 1e30 if slot.dtype == 4 else 32767, float("nan") if slot.dtype == 4 else -32768]
        )
        kind = "field" if key in C3D_STRUCTURAL else "value"
        out.append(Case(f"{key}={value}", set_c3d_number(buf, key, float(value)), kind))
        out.append(Case(f"{key} as text", set_c3d_type(buf, key, -1), kind))
    for word in C3D_HEADER_WORDS:
        for value in (0, 65535):
            out.append(Case(f"header word {word}={value}", set_header_word(buf, word, value), "field"))
    return out


# text formats: the header lines (or rows) whose numbers are structural
TEXT_STRUCTURAL = {
    ".bvh": ("Frames:", "Frame Time:", "CHANNELS"),
    ".mot": ("nRows=", "nColumns=", "inDegrees="),
    ".trc": (),  # the whole third line (DataRate, NumFrames, NumMarkers, Units) is structural
    ".csv": (),
}


def _text_fields(path: Path, text: str, rng, n: int) -> list[Case]:
    lines = text.split("\n")
    out = []
    ext = path.suffix.lower()
    keys = TEXT_STRUCTURAL.get(ext, ())
    seen: dict[str, int] = {}
    for i, line in enumerate(lines):
        stripped = line.strip()
        key = next((k for k in keys if stripped.startswith(k)), None)
        if key is None or seen.get(key, 0) >= 3:  # the first three CHANNELS lines are enough
            continue
        seen[key] = seen.get(key, 0) + 1
        indent = line[: len(line) - len(line.lstrip())]
        rest = stripped[len(key) :].split()
        for bad in BAD_TEXT:
            tail = " ".join([bad] + (rest[1:] if key == "CHANNELS" else []))
            new = indent + key + ("" if key.endswith("=") else " ") + tail
            # inDegrees=0 is a plain "no": the file may say so
            kind = "value" if key == "inDegrees=" and bad == "0" else "field"
            out.append(Case(f"{key} {bad}", "\n".join(lines[:i] + [new] + lines[i + 1 :]).encode(), kind))
    if ext == ".trc":
        for bad in BAD_TEXT:
            cells = lines[2].split("\t")
            j = int(rng.integers(0, min(5, len(cells))))
            cells[j] = bad
            data = "\n".join(lines[:2] + ["\t".join(cells)] + lines[3:]).encode()
            out.append(Case(f"trc header cell {j} = {bad}", data, "field"))
    # data cells: the first columns (time, frame numbers) are structural, the others values
    first = {".bvh": lines.index("MOTION") + 3 if "MOTION" in lines else 0, ".mot": _after(lines, "endheader") + 2,
             ".trc": 5, ".csv": 1}.get(ext, 1)  # fmt: skip
    rows = [i for i in range(first, len(lines)) if lines[i].strip()]
    for _ in range(n):
        i = int(rng.choice(rows))
        sep = "\t" if "\t" in lines[i] else ("," if "," in lines[i] else " ")
        cells = lines[i].split(sep)
        j = int(rng.integers(0, len(cells)))
        cells[j] = str(rng.choice(BAD_TEXT))
        structural = (j == 0 and ext in (".mot", ".csv")) or (j in (0, 1) and ext == ".trc")
        data = "\n".join(lines[:i] + [sep.join(cells)] + lines[i + 1 :]).encode()
        out.append(Case(f"line {i + 1} cell {j} = {cells[j]}", data, "field" if structural else "value"))
    return out


def _after(lines: list[str], word: str) -> int:
    return next((i for i, ln in enumerate(lines) if ln.strip().lower() == word), 0)


def _mat_value(bad: str):
    return {"abc": "abc", "empty": np.zeros(0)}[bad] if bad in ("abc", "empty") else float(bad)


def _mat_fields(path: Path, rng) -> list[Case]:
    import io

    contents = scipy.io.loadmat(path, squeeze_me=True)
    out = []
    for key in ("fs", "start_time_s", "data"):
        for bad in ("0", "-1", "1e300", "abc", "nan", "empty"):
            doc = {k: v for k, v in contents.items() if not k.startswith("__")}
            if key == "data":
                data = np.array(doc["data"], dtype=float)
                value = _mat_value(bad)
                data.flat[int(rng.integers(0, data.size))] = (
                    np.inf if isinstance(value, str | np.ndarray) else value
                )
                doc["data"] = data
            else:
                doc[key] = _mat_value(bad)
            buf = io.BytesIO()
            scipy.io.savemat(buf, doc)
            out.append(Case(f"{key} = {bad}", buf.getvalue(), "field" if key == "fs" else "value"))
    return out


def _cases(path: Path, rng, n_random: int) -> list[Case]:
    data = path.read_bytes()
    cases = []
    for _ in range(n_random):
        cut = int(rng.integers(0, len(data)))
        cases.append(Case(f"cut at {cut}", data[:cut], "truncate"))
        flipped = bytearray(data)
        for pos in rng.integers(0, len(data), size=int(rng.integers(1, 5))):
            flipped[pos] ^= int(rng.integers(1, 256))
        cases.append(Case("bytes flipped", bytes(flipped), "flip"))
    ext = path.suffix.lower()
    if ext == ".c3d":
        cases += _c3d_fields(data, rng)
    elif ext == ".mat":
        cases += _mat_fields(path, rng)
    else:
        cases += _text_fields(path, data.decode("latin-1"), rng, n_random)
    return cases


# ------------------------------------------------------------------ oracle


def _arrays(obj) -> dict[str, np.ndarray]:
    """The numbers a reader returned, by name, and their rates."""
    out = {}
    for part in ("markers", "analogs"):
        sub = getattr(obj, part, None)
        if sub is not None:
            out.update({f"{part}.{k}": v for k, v in _arrays(sub).items()})
    for attr in ("data", "positions", "values", "motion"):
        if isinstance(getattr(obj, attr, None), np.ndarray):
            out[attr] = getattr(obj, attr)
    for attr in ("rate_hz", "frame_time_s", "start_time_s"):
        if isinstance(getattr(obj, attr, None), float | int):
            out[attr] = np.array([getattr(obj, attr)])
    return out


def _violations(obj) -> list[str]:
    """Numbers outside the readers' own limits."""
    bad = []
    for name, arr in _arrays(obj).items():
        arr = np.asarray(arr, dtype=float)
        top = float(np.max(np.abs(arr[np.isfinite(arr)]), initial=0.0))
        if np.isinf(arr).any():
            bad.append(f"{name} holds infinity")
        elif top > max(limits.MAX_ABS_SAMPLE, limits.MAX_ABS_TIME_S):
            bad.append(f"{name} reaches {top:g}")
        if name.endswith("rate_hz") and not limits.MIN_RATE_HZ <= arr[0] <= limits.MAX_RATE_HZ:
            bad.append(f"{name} is {arr[0]:g}")
    for rec in (obj, getattr(obj, "analogs", None)):
        units = getattr(rec, "units", None) or []
        data = getattr(rec, "data", None)
        for i, unit in enumerate(units):
            if data is not None and i < len(data) and unit.strip().lower() in ("v", "mv", "uv", "µv"):
                if np.max(np.abs(np.nan_to_num(data[i])), initial=0) > limits.MAX_ABS_VOLTS:
                    bad.append(f"channel {i} beyond {limits.MAX_ABS_VOLTS} V")
    return bad


def _same(a: dict, b: dict, prefix: bool) -> bool:
    # a file cut short may lose whole sections at its end (Nexus Trajectories after the Devices)
    if not (a.keys() <= b.keys() if prefix else a.keys() == b.keys()):
        return False
    for k in a:
        x, y = np.asarray(a[k], dtype=float), np.asarray(b[k], dtype=float)
        if prefix and x.ndim and x.shape[1:] == y.shape[1:] and x.shape[0] <= y.shape[0]:
            y = y[: x.shape[0]]
        if prefix and x.ndim == 2 and y.ndim == 2 and x.shape[0] == y.shape[0] and x.shape[1] <= y.shape[1]:
            y = y[:, : x.shape[1]]  # channels x samples
        if x.shape != y.shape or not np.array_equal(x, y, equal_nan=True):
            return False
    return True


def _alarm(signum, frame):
    raise Hang()


def _run(reader, path: Path, case: Case, original: dict, counts: dict, failures: list) -> None:
    path.write_bytes(case.data)
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, TIME_LIMIT_S)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = reader(path)
    except Hang:
        counts["hangs"] += 1
        failures.append(f"{path.name} [{case.name}]: no answer within {TIME_LIMIT_S} s")
        return
    except InputError as exc:
        counts["refusals"] += 1
        if path.name not in str(exc):
            failures.append(f"{path.name} [{case.name}]: the refusal does not name the file: {exc}")
        return
    except Exception as exc:  # noqa: BLE001 - this is what the suite counts
        counts["tracebacks"] += 1
        failures.append(f"{path.name} [{case.name}]: {type(exc).__name__}: {exc}")
        return
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    counts["reads"] += 1
    problems = _violations(result)
    if case.kind in ("truncate", "field") and not _same(
        _arrays(result), original, prefix=case.kind == "truncate"
    ):
        problems.append("the numbers differ from the undamaged file's")
    if problems:
        counts["silent wrong"] += 1
        failures.append(f"{path.name} [{case.name}]: read without a word, but {'; '.join(problems)}")


def fuzz(tmp: Path, n_random: int = 8) -> tuple[dict, list[str]]:
    """Run every case of every seed; returns the counts and the failures (sentences)."""
    rng = np.random.default_rng(SEED)
    counts = dict.fromkeys(("files", "cases", "refusals", "reads", "tracebacks", "hangs", "silent wrong"), 0)
    failures: list[str] = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SynergyWarning)
        seeds = _seeds(tmp)
    counts["files"] = len(seeds)
    for src, reader in seeds:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SynergyWarning)
            original = _arrays(reader(src))
        target = tmp / f"fuzz_{src.name}"
        for case in _cases(src, rng, n_random):
            counts["cases"] += 1
            _run(reader, target, case, original, counts, failures)
    return counts, failures


def test_fuzz_every_reader(tmp_path):
    t = time.perf_counter()
    counts, failures = fuzz(tmp_path)
    figures = ", ".join(f"{k}={v}" for k, v in counts.items())
    print(f"\nfuzz: {figures} in {time.perf_counter() - t:.1f} s")
    assert counts["cases"] >= 200 and counts["refusals"] > 0 and counts["reads"] > 0
    assert not failures, "\n".join(failures[:30])


def test_the_oracle_catches_a_reader_that_misreads(tmp_path, monkeypatch):
    """Negative control: a reader that ignores a damaged POINT:USED (as the old one did) is caught."""
    src = _small_c3d(tmp_path)
    original = _arrays(read_c3d(src))
    counts = dict.fromkeys(("cases", "refusals", "reads", "tracebacks", "hangs", "silent wrong"), 0)
    failures: list[str] = []
    buf = src.read_bytes()

    def lenient(path):  # reads the file with the POINT:USED the damage replaced
        c = read_c3d(src)
        c.analogs.data = c.analogs.data * 2.0
        return c

    case = Case("POINT:USED=0", set_c3d_number(buf, "POINT:USED", 0), "field")
    _run(lenient, tmp_path / "x.c3d", case, original, counts, failures)
    assert counts["silent wrong"] == 1
    _run(lambda p: 1 / 0, tmp_path / "x.c3d", case, original, counts, failures)
    assert counts["tracebacks"] == 1

    def slow(path):
        while True:
            pass

    monkeypatch.setattr(sys.modules[__name__], "TIME_LIMIT_S", 0.3)

    _run(slow, tmp_path / "x.c3d", case, original, counts, failures)
    assert counts["hangs"] == 1
    _run(read_c3d, tmp_path / "x.c3d", case, original, counts, failures)  # the real reader refuses it
    assert counts["refusals"] == 1 and len(failures) == 3
