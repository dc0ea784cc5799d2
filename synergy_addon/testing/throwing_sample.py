"""The generated throwing sample of samples/throwing/ (GENERATED data, not a recording).

:func:`generate(out_dir, seed=SEED, ecg=True)` writes the whole sample; the
same seed gives the same files. ``samples/make_throwing_sample.py`` is its
command line, and samples/throwing/README.md (:data:`README`) says what is
written and how.

The reference model and the protocol are :mod:`.throwing_model`, the designed
whole-body kinematics, the markers and the BVH :mod:`.throwing_body`. The EMG
envelope of a muscle is its excitation u = W C (+ its own drive); the
muscle's activation follows u through the activation dynamics, and the
forward simulation gives the three muscle-driven joint angles, so EMG and
motion are dynamically consistent. Angles in radians, lengths in metres,
forces in newtons, times in seconds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .reference.physics import DOFS, MUSCLES
from .reference.throws import duration_s
from .throwing_body import bvh_from_coordinates, designed_dofs, marker_positions, plug_in_gait_markers
from .throwing_model import (
    ACTIVATION,
    CURVES,
    SEED,
    W_TRUE,
    Throw,
    coefficients,
    ground_truth_parameters,
    individual_drive,
    protocol,
    reference_muscles,
)

# The recording: the virtual subject, the rates (Hz), the electrodes and the quiet-standing arm.
HEIGHT_M = 1.86
MASS_KG = 72.0
EMG_RATE_HZ = 1000.0
MOCAP_RATE_HZ = 100.0
# Peak raw EMG (volts at the electrode) of each muscle at excitation 1.
EMG_PEAK_V = np.array([0.62e-3, 0.45e-3, 0.55e-3, 0.50e-3, 0.38e-3, 0.33e-3])
EMG_CHANNELS = ("Delt_ant", "Delt_post", "Biceps", "Tri_long", "Wrist_flex", "Wrist_ext")
# C3D analog labels in the Vicon Nexus style (muscle.EMGn); readers take the part before the dot.
C3D_LABELS = tuple(f"{name}.EMG{k + 1}" for k, name in enumerate(EMG_CHANNELS))
REST_POSE = np.deg2rad([10.0, 20.0, 0.0])  # shoulder, elbow, wrist at quiet standing


def simulate_arm(
    throws: list[Throw], skeleton, q_design: np.ndarray, seed: int = SEED
) -> dict[str, np.ndarray]:
    """Excitations, activations and the reference model's muscle-DoF motion at the EMG rate.

    ``q_design`` (n_dofs, n_frames at the mocap rate) drives every DoF but the
    muscle ones, which start from :data:`REST_POSE` and move under the
    reference muscles.
    """
    from ..character.simulate import Character, Simulator
    from ..recording import JointTrajectory

    C = coefficients(throws, EMG_RATE_HZ)
    excitation = np.clip(W_TRUE @ C + individual_drive(throws, EMG_RATE_HZ, seed), 0.0, 1.0)
    motion = JointTrajectory(skeleton.dof_names, MOCAP_RATE_HZ, q_design)
    sim = Simulator(
        Character(skeleton, reference_muscles()), motion, timestep=1.0 / EMG_RATE_HZ, activation_dynamics=True
    )
    res = sim.run(activations=excitation[:, : sim.n_steps])
    q = res.muscle_q
    qd = res.qdot[[res.dof_names.index(d) for d in DOFS]]
    return {"C": C, "excitation": excitation, "q": q, "qd": qd, "activation": res.activations}


def release_times(throws: list[Throw], hand: np.ndarray, shoulder: np.ndarray, rate_hz: float) -> list[float]:
    """Ball release of each throw: the peak speed of the hand while it is above the shoulder,
    between 0.6 and 1.0 s of its slot (``hand``, ``shoulder``: marker tracks (n_frames, 3), m)."""
    speed = np.linalg.norm(np.gradient(hand, 1.0 / rate_hz, axis=0), axis=1)
    overhead = hand[:, 2] > shoulder[:, 2]
    out = []
    for th in throws:
        a = int(round((th.start_s + 0.6) * rate_hz))
        b = int(round((th.start_s + 1.0) * rate_hz))
        out.append((a + int(np.argmax(np.where(overhead[a:b], speed[a:b], 0.0)))) / rate_hz)
    return out


def _write_emg_csv(path, channels, data: np.ndarray, rate_hz: float) -> None:
    """Raw EMG as a plain CSV: a time column (s) and one column per channel in microvolts.

    0.1 uV steps are far below the 6 uV baseline noise and keep the file small;
    the column names carry the unit (``Biceps (uV)``), which the CSV reader converts.
    """
    t = np.arange(data.shape[1]) / rate_hz
    lines = [",".join(["time"] + [f"{c} (uV)" for c in channels])]
    micro = np.round(data * 1e6, 1) + 0.0  # + 0.0 turns -0.0 into 0.0
    for h in range(data.shape[1]):
        lines.append(f"{t[h]:.3f}," + ",".join(f"{v:.1f}" for v in micro[:, h]))
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def _write_json(path, payload) -> None:
    import json

    Path(path).write_text(json.dumps(payload, indent=1, sort_keys=False) + "\n", encoding="utf-8")


def _write_table(path, header: list[str], rows: np.ndarray, fmt: str) -> None:
    lines = [",".join(header)] + [",".join(fmt % v for v in row) for row in rows]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def _coordinates(throws: list[Throw], skeleton, seed: int) -> tuple[np.ndarray, dict]:
    """All model coordinates at the mocap rate (rad / m): designed ones, then the simulated arm."""
    n_frames = int(round(duration_s(throws) * MOCAP_RATE_HZ))
    step = int(round(EMG_RATE_HZ / MOCAP_RATE_HZ))
    q = np.zeros((skeleton.n_dofs, n_frames))
    q[skeleton.dof_index("pelvis_ty")] = skeleton.standing_pelvis_height
    for name, values in designed_dofs(throws, MOCAP_RATE_HZ).items():
        q[skeleton.dof_index(name)] += values[:n_frames]
    for k, name in enumerate(DOFS):
        q[skeleton.dof_index(name)] = REST_POSE[k]
    sim = simulate_arm(throws, skeleton, q, seed)
    for k, name in enumerate(DOFS):
        values = sim["q"][k, ::step]
        q[skeleton.dof_index(name), : values.size] = values
        q[skeleton.dof_index(name), values.size :] = values[-1]
    return q, sim


def _raw_emg(excitation: np.ndarray, seed: int, ecg: bool):
    """The electrodes' raw EMG (volts) of each muscle's excitation, with its own gain."""
    from .synthetic import raw_emg_from_envelopes

    return raw_emg_from_envelopes(
        excitation * (EMG_PEAK_V / 5e-4)[:, None],  # RMS 5e-4 V at 1
        EMG_RATE_HZ,
        EMG_RATE_HZ,
        seed=seed + 1,
        channels=list(EMG_CHANNELS),
        amplitude_v=5e-4,
        baseline_noise_v=6e-6,
        ecg_amplitude_v=6e-5 if ecg else 0.0,
        ecg_gains=[1.0, 0.7, 0.25, 0.2, 0.05, 0.05],
    )


def _events(throws: list[Throw], releases: list[float]) -> list:
    from ..recording import Event

    events = []
    for th, rel in zip(throws, releases):
        tag = f"throw {th.index + 1:02d} ({th.distance_m:g} m)"
        events += [
            Event("Throw Start", round(th.start_s, 3), tag),
            Event("Foot Strike", round(th.start_s + th.shift_s + 0.60, 2), "Left"),
            Event("Ball Release", round(rel, 3), "Right"),
            Event("Throw End", round(th.stop_s, 3), tag),
        ]
    return events


def _truth(seed: int, throws: list[Throw], releases: list[float], excitation: np.ndarray) -> dict:
    """The content of ground_truth.json."""
    peak = excitation.max(axis=1)
    W_norm = W_TRUE / peak[:, None]
    W_norm = W_norm / np.linalg.norm(W_norm, axis=0)
    return {
        "generated": True,
        "generator": "samples/make_throwing_sample.py",
        "seed": seed,
        "subject": {"height_m": HEIGHT_M, "mass_kg": MASS_KG},
        "muscles": list(MUSCLES),
        "emg_channels": list(EMG_CHANNELS),
        "synergies": {
            "names": ["agonist", "antagonist"],
            "W": W_TRUE.round(12).tolist(),
            "W_peak_normalised": W_norm.round(12).tolist(),
            "note": "W maps coefficients to excitations (EMG envelopes); W_peak_normalised is what an "
            "extraction of envelopes normalised per muscle by their peak should find (unit columns).",
        },
        "excitation_peak": peak.round(12).tolist(),
        "emg_peak_rms_v": EMG_PEAK_V.tolist(),
        "throws": [
            {
                "index": th.index,
                "distance_m": th.distance_m,
                "gain": round(th.gain, 9),
                "timing_shift_s": round(th.shift_s, 9),
                "window_s": [round(th.start_s, 6), round(th.stop_s, 6)],
                "release_s": round(rel, 3),
            }
            for th, rel in zip(throws, releases)
        ],
        "reference_model": {
            "dofs": list(DOFS),
            "muscles": ground_truth_parameters(),
            "activation_dynamics_s": dict(ACTIVATION),
            "curves": {**CURVES, "family": "MuJoCo muscle curves (lmin, lmax, vmax in l_o/s, fpmax, fvmax)"},
            "skeleton": "synergy_addon.character.skeleton.build_skeleton(1.86, 72.0)",
            "rest_pose_deg": np.rad2deg(REST_POSE).tolist(),
        },
        "files": {
            "throwing.c3d": "markers (Plug-in Gait, 100 Hz, mm) + raw EMG analogs (1000 Hz, V) + events",
            "throwing_emg.csv": "raw EMG, 1000 Hz, microvolts",
            "throwing.mot": "all model coordinates, 100 Hz, degrees / metres",
            "throwing.bvh": "the skeleton playing the same coordinates, Z up, cm",
            "events.csv": "per-throw events",
            "ground_truth_coefficients.csv": "reference C(t), 100 Hz",
        },
    }


def generate(out_dir, seed: int = SEED, ecg: bool = True) -> dict:
    """Generate the whole sample into ``out_dir``; returns a summary (also in ground_truth.json)."""
    from ..character.skeleton import build_skeleton
    from ..io import write_c3d
    from ..io.bvh import write_bvh
    from ..io.opensim import write_mot
    from ..recording import JointTrajectory, MarkerRecording, Recording

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    throws = protocol(seed)
    skeleton = build_skeleton(HEIGHT_M, MASS_KG)
    q, sim = _coordinates(throws, skeleton, seed)
    n_frames = q.shape[1]
    step = int(round(EMG_RATE_HZ / MOCAP_RATE_HZ))
    markers = plug_in_gait_markers(skeleton)
    positions = marker_positions(skeleton, q, markers)
    labels = [m[0] for m in markers]
    releases = release_times(
        throws, positions[:, labels.index("RFIN")], positions[:, labels.index("RSHO")], MOCAP_RATE_HZ
    )
    emg = _raw_emg(sim["excitation"][:, : n_frames * step], seed, ecg)
    events = _events(throws, releases)
    write_c3d(
        out / "throwing.c3d",
        markers=MarkerRecording(labels, MOCAP_RATE_HZ, positions),
        analogs=Recording(list(C3D_LABELS), emg.rate_hz, emg.data),
        events=events,
    )
    _write_emg_csv(out / "throwing_emg.csv", EMG_CHANNELS, emg.data, EMG_RATE_HZ)
    write_mot(out / "throwing.mot", JointTrajectory(skeleton.dof_names, MOCAP_RATE_HZ, q), in_degrees=True)
    write_bvh(out / "throwing.bvh", bvh_from_coordinates(skeleton, q, MOCAP_RATE_HZ), precision=3)
    _write_table(
        out / "events.csv",
        ["label", "time_s", "context"],
        np.array([[e.label, f"{e.time_s:.3f}", e.context] for e in events], dtype=object),
        "%s",
    )
    C100 = sim["C"][:, : n_frames * step : step]
    _write_table(
        out / "ground_truth_coefficients.csv",
        ["time", "agonist", "antagonist"],
        np.column_stack([np.arange(n_frames) / MOCAP_RATE_HZ, C100.T]),
        "%.6g",
    )
    truth = _truth(seed, throws, releases, sim["excitation"])
    _write_json(out / "ground_truth.json", truth)
    (out / "README.md").write_text(README.format(seed=seed, duration=duration_s(throws)), encoding="utf-8")
    for path in out.iterdir():
        path.chmod(0o644)  # the atomic writers create private files; these are shipped
    return truth


README = """# Generated throwing sample (GENERATED, NOT A RECORDING)

**Everything in this folder is GENERATED by `samples/make_throwing_sample.py`
(seed {seed}). No person was recorded.** No public recording of an overhead
throw with EMG exists, so the project makes one from a reference model, the
way the paper's protocol was run (Cruz Ruiz et al. 2016, "Data collection"):
18 overhead throws, 6 each to targets at 2, 4 and 7 m (in that order), by a
virtual subject of 1.86 m and 72 kg, {duration:.1f} s in all.

Regenerate (byte-identical output for the same seed):

    .venv/bin/python samples/make_throwing_sample.py --out samples/throwing

| file | what |
|---|---|
| `throwing.c3d` | 39 Plug-in Gait full-body markers at 100 Hz (mm) on the project's skeleton, raw EMG of the 6 muscles at 1000 Hz as analog channels (`Delt_ant.EMG1` ... `Wrist_ext.EMG6`, volts) and per-throw events (`Throw Start`, `Foot Strike`, `Ball Release`, `Throw End`) |
| `throwing_emg.csv` | the same raw EMG as a plain CSV (`time` in s, channels in microvolts, as their names say) |
| `throwing.mot` | all 33 model coordinates at 100 Hz (OpenSim format, degrees / metres) |
| `throwing.bvh` | the skeleton playing the same coordinates (Z up, centimetres; bones named after the model's segments) |
| `events.csv` | the events of the C3D as a table |
| `ground_truth.json` | the generator's truth: synergies W (and W as a peak-normalised extraction should find it), per-throw amplitude and timing, release times, the reference muscles and their curves, activation dynamics |
| `ground_truth_coefficients.csv` | the reference coefficients C(t) at 100 Hz (agonist, antagonist) |

The solve config is `samples/configs/throwing.toml`.

## How it is made

The reference model is deliberately **not** the character that the solver
fits, so that extraction and fitting have real work to do:

* it moves the project's own full-body skeleton (1.86 m, 72 kg), but with its
  own muscles (other forces, moment arms, fibre, rest and tendon lengths and
  joint rest angles than the Holzbaur 2005 starting values of the character),
  its own Hill curves (MuJoCo's curve family with other constants: active
  range 0.45 to 1.75 optimal lengths, passive force 1.0 F_o at its knee,
  eccentric force 1.6 F_o, shortening velocity 8 lengths/s) and its own
  activation dynamics inside the simulation (2 ms neural, 20 ms activation,
  40 ms deactivation; the character has none but the Appendix C filter);
* its own two synergies (agonist: deltoid anterior, triceps, wrist flexors;
  antagonist: deltoid posterior, biceps, wrist extensors) whose coefficients
  make the throwing "triad" (antagonist burst to cock, agonist burst to
  accelerate, antagonist burst to brake), with amplitudes growing with
  distance, throw-to-throw variation of amplitude (7%) and timing (20 ms),
  and a small muscle-specific drive outside the synergies;
* the muscle-driven angles (shoulder, elbow and wrist flexion) come out of
  the forward simulation of this arm driven by its activations, so EMG and
  motion are dynamically consistent; the other 30 coordinates (stride with
  the left leg, pelvis and trunk rotation, trunk lean, shoulder abduction and
  rotation, pronation, the glove arm) are designed minimum-jerk trajectories;
* raw EMG = band-limited noise (20-450 Hz) modulated by each muscle's
  excitation, white baseline noise and a small ECG-like artefact strongest on
  the deltoids (`synergy_addon.testing.synthetic.raw_emg_from_envelopes`).

Known simplifications: the feet are not held on the ground (they slide a
little during the stride), the ball is not modelled, and markers sit exactly
on the segments (no soft-tissue artefact, no gaps).
"""


__all__ = ["README", "SEED", "generate", "plug_in_gait_markers", "protocol"]
