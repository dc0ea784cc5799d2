"""A seeded family of reference arms: GENERATED throws whose hidden physics differ from the character's.

Each :class:`ReferenceArm` is a planar shoulder-elbow-wrist arm of its own
(:mod:`.physics`: Dumas-like segments with masses and inertias +-25 %, joint
damping and stiffness, Holzbaur moment arms +-40 % and angle dependent,
peak forces x0.4 to x2.5, optimal fibre lengths +-20 % with each muscle's own
operating range, De Groote 2016 curves, first-order activation 10 to 80 ms),
its own two synergies W (agonist / antagonist, the paper's Figure 5, varied
+-25 % per weight) and 18 throws (:mod:`.throws`: 6 each at 2, 4 and 7 m)
whose excitations ``u = W C + d`` (``d``: a small, penalised muscle-specific
drive) are chosen to follow a designed throw, and whose recorded joint angles
are the arm's own forward simulation of ``u``. Raw EMG at 1 kHz comes from
``u`` with electrode gains, cross-talk between neighbouring muscles and
baseline noise. :func:`write_reference` writes it like the bundled sample.

Nothing here uses the character's muscle code or MuJoCo: the data are made
by a different model than the one that fits them.

Seed sets (family seeds; arm ``i`` of a family is seeded from ``(seed, i)``):

* ``TUNING_SEED = 0``: the arms constants of the solver may be chosen on;
* ``EVALUATION_SEED = 1000``: the arms claims are made on (the benchmark);
* ``TEST_SEED = 2000``: the arms the tests draw.

Public API: :func:`reference_family(count=24, seed=0) -> list[ReferenceArm]`,
:func:`write_reference(arm, folder) -> Path` (the solve config), :class:`ReferenceArm`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from .physics import DOFS, MUSCLES, ArmDynamics, ArmParameters, draw_parameters
from .throws import (
    CONTROL_RATE_HZ,
    SIM_RATE_HZ,
    Throw,
    designed_motion,
    duration_s,
    feasible_scale,
    protocol,
    simulate,
    track,
)

TUNING_SEED = 0
EVALUATION_SEED = 1000
TEST_SEED = 2000
N_THROWS = 18
EMG_CHANNELS = ("Delt_ant", "Delt_post", "Biceps", "Tri_long", "Wrist_flex", "Wrist_ext")
# The agonist / antagonist synergies every arm's W is drawn around (rows: MUSCLES).
W_PRIOR = np.array([[0.85, 0.10], [0.08, 0.70], [0.10, 0.55], [0.60, 0.12], [0.50, 0.08], [0.05, 0.62]])
W_SPREAD = 0.25  # each weight x U(1 - spread, 1 + spread)
W_ROW_MAX = 1.0  # largest W C of a muscle at C = 1
# EMG: RMS at excitation 1 (V) times a per-electrode gain, cross-talk from the
# muscles sharing a segment (fraction of their raw signal), baseline noise (V RMS).
EMG_AMPLITUDE_V = 5e-4
EMG_GAIN_RANGE = (0.5, 2.0)  # log-uniform
CROSSTALK_RANGE = (0.02, 0.15)
CROSSTALK_PAIRS = ((0, 1), (2, 3), (4, 5), (0, 2), (1, 3))
NOISE_RANGE_V = (3e-6, 10e-6)


@dataclass(frozen=True)
class ReferenceArm:
    """One arm of a family: its hidden parameters and, computed on first use, its throws.

    ``family_seed`` and ``index`` name it; ``n_throws`` (18) can be lowered for quick checks.
    """

    family_seed: int
    index: int
    parameters: ArmParameters
    synergies: np.ndarray  # W (6, 2), excitation per unit coefficient
    emg_gains: np.ndarray  # (6,)
    crosstalk: np.ndarray  # (6, 6) mixing of the raw signals, 1 on the diagonal
    noise_v: float
    protocol_seed: int
    n_throws: int = N_THROWS
    notes: tuple[str, ...] = field(default=())

    @property
    def name(self) -> str:
        return f"ref_{self.family_seed}_{self.index:02d}"

    @cached_property
    def throws(self) -> list[Throw]:
        return protocol(np.random.default_rng(self.protocol_seed), self.n_throws)

    @cached_property
    def dynamics(self) -> ArmDynamics:
        return ArmDynamics(self.parameters)

    @cached_property
    def recording(self) -> dict:
        """The simulated throws: ``scale`` of the design, ``design`` (3, T), ``q`` (3, T) rad and
        ``activations`` (6, T) at 1 kHz; ``C`` (2, K) and ``excitation`` = W C (6, K)
        at 100 Hz (held for each 10 ms); ``x0`` the initial state."""
        scale = feasible_scale(self.dynamics, self.throws)
        design = designed_motion(self.throws, scale)
        C, states = track(self.dynamics, self.synergies, design)
        return {
            "scale": scale,
            "design": design[:, : states.shape[1]],
            "q": states[0:3],
            "activations": states[6:12],
            "C": C,
            "excitation": self.synergies @ C,
            "x0": states[:, 0].copy(),
        }

    def replay(
        self, excitation: np.ndarray | None = None, sim_rate_hz: float = SIM_RATE_HZ, **time_constants: float
    ) -> np.ndarray:
        """Joint angles (3, T) at ``sim_rate_hz`` of this arm driven open-loop by ``excitation`` (6, K)
        at 100 Hz (default its own); ``tau_act`` / ``tau_deact`` (s) override its time constants."""
        u = self.recording["excitation"] if excitation is None else np.asarray(excitation, dtype=float)
        return simulate(self.dynamics, u, self.recording["x0"], sim_rate_hz, **time_constants)[0:3]

    def with_throws(self, n_throws: int) -> ReferenceArm:
        """The same arm with only its first ``n_throws`` throws (for quick checks)."""
        from dataclasses import replace

        return replace(self, n_throws=n_throws)

    @property
    def duration_s(self) -> float:
        return duration_s(self.throws)


def reference_arm(seed: int, index: int) -> ReferenceArm:
    """Arm ``index`` of the family ``seed`` (the same pair always gives the same arm)."""
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence([seed, index]).spawn(3)]
    params = draw_parameters(streams[0])
    rng = streams[1]
    W = W_PRIOR * rng.uniform(1.0 - W_SPREAD, 1.0 + W_SPREAD, W_PRIOR.shape)
    W *= W_ROW_MAX / W.sum(axis=1).max()
    gains = np.exp(rng.uniform(*np.log(EMG_GAIN_RANGE), len(MUSCLES)))
    X = np.eye(len(MUSCLES))
    for a, b in CROSSTALK_PAIRS:
        X[a, b], X[b, a] = rng.uniform(*CROSSTALK_RANGE, 2)
    noise = float(rng.uniform(*NOISE_RANGE_V))
    protocol_seed = int(streams[2].integers(2**31))
    return ReferenceArm(seed, index, params, W, gains, X, noise, protocol_seed)


def reference_family(count: int = 24, seed: int = 0) -> list[ReferenceArm]:
    """``count`` reference arms of the family ``seed`` (arm i from ``(seed, i)``); their throws are
    simulated on first use of ``arm.recording`` (a few seconds each)."""
    return [reference_arm(seed, i) for i in range(count)]


def write_reference(arm: ReferenceArm, folder: str | Path) -> Path:
    """Write the arm's raw EMG CSV, ``.mot``, ``ground_truth.json`` and solve ``config.toml``
    into ``folder``; returns the config's path. See :mod:`.files`."""
    from .files import write_reference_files

    return write_reference_files(arm, Path(folder))


__all__ = [
    "CONTROL_RATE_HZ",
    "DOFS",
    "EMG_CHANNELS",
    "EVALUATION_SEED",
    "MUSCLES",
    "ReferenceArm",
    "SIM_RATE_HZ",
    "TEST_SEED",
    "TUNING_SEED",
    "reference_arm",
    "reference_family",
    "write_reference",
]
