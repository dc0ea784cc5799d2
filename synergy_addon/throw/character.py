"""The calibrated character with its recorded throws, holding a ball.

A :class:`ThrowCharacter` is what a solve leaves behind (from a
:class:`~synergy_addon.pipeline.PipelineResult` or from a solve's output
folder: ``results.json``, ``coefficients_all.csv``, ``config.toml``,
``model.xml``): the skeleton, the calibrated muscles, the synergies W, and
every recorded throw (:class:`RecordedThrow`: its window, its C(t), its
ball-release event). :meth:`ThrowCharacter.scene` makes one recorded throw's
window ready to throw (:class:`~.scene.ThrowScene`, with the ball in the hand).

Units: seconds, radians, metres; C(t) at the envelope rate (``rate_hz``).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..logs import get_logger
from .aim import pelvis_position
from .ball import BallSpec
from .scene import ThrowScene

log = get_logger(__name__)


@dataclass(frozen=True)
class RecordedThrow:
    """One recorded throw: its window (recording time, s), C(t) ``(N, n)`` and release event (s or None)."""

    index: int
    label: str
    window_s: tuple[float, float]
    coefficients: np.ndarray
    release_event_s: float | None


class ThrowCharacter:
    """A calibrated character and its recorded throws (see the module docstring)."""

    def __init__(self, config, W, rate_hz, throws, parameters, reference_xml: str = "", ball=None,
                 activation: dict | None = None):  # fmt: skip
        from ..character.muscles import muscles_for
        from ..character.skeleton import build_skeleton
        from ..pipeline import read_pipeline_motion

        self.config = config
        self.W = np.asarray(W, float)
        self.rate_hz = float(rate_hz)
        self.throws: list[RecordedThrow] = list(throws)
        self.ball = ball or BallSpec()
        self.skeleton = build_skeleton(config.subject.height_m, config.subject.mass_kg)
        base = muscles_for(list(config.emg.muscles)).with_initial(config.muscles)
        names = base.names
        self.muscles = base.with_parameters(
            *[[parameters[m][k] for m in names] for k in ("F_o", "l_mr", "r", "qr")]
        )
        # the solve's calibrated activation dynamics (time constants, s); None or {}: none
        self.activation = {k: float(v) for k, v in (activation or {}).items() if k.endswith("_s")}
        if self.activation:
            self.muscles = replace(
                self.muscles,
                tau_ne=self.activation.get("tau_ne_s", self.muscles.tau_ne),
                tau_act=self.activation["tau_act_s"],
                tau_deact=self.activation["tau_deact_s"],
            )
        self.reference_xml = reference_xml
        motion = read_pipeline_motion(config, self.skeleton)
        # recording time (the EMG's), as the pipeline's simulator uses
        self.motion = replace(motion, start_time_s=motion.start_time_s - config.trials.motion_offset_s)
        self._scenes: dict[int, ThrowScene] = {}
        log.info("throw character: %d recorded throws, %d synergies of %d muscles, %s, "
                 "ball of radius %.3f m held by '%s'",
                 len(self.throws), self.W.shape[1], len(self.muscles.muscles),
                 "activation dynamics" if self.activation else "no activation dynamics", self.ball.radius_m,
                 self.ball.hand)  # fmt: skip

    # ---- construction ---------------------------------------------------------------------

    @classmethod
    def from_result(cls, result, ball: BallSpec | None = None) -> ThrowCharacter:
        """From a :class:`~synergy_addon.pipeline.PipelineResult`."""
        throws = _recorded_throws(
            result.config, result.C_all, result.trial_boundaries, result.trial_labels, result.envelope_rate_hz
        )
        return cls(result.config, result.W, result.envelope_rate_hz, throws, result.parameters, result.mjcf,
                   ball, activation=getattr(result, "activation", None))  # fmt: skip

    @classmethod
    def from_folder(cls, folder: str | os.PathLike, ball: BallSpec | None = None) -> ThrowCharacter:
        """From a solve's output folder (``results.json``, ``coefficients_all.csv``, ``config.toml``, ``model.xml``)."""
        from ..config import loads_config

        folder = Path(folder)
        paths = {n: folder / n for n in ("results.json", "coefficients_all.csv", "config.toml")}
        for name, p in paths.items():
            if not p.is_file():
                raise InputError(
                    f"the folder holds no {name}; give the output folder of a finished solve "
                    "(python -m synergy_addon solve CONFIG --out DIR)",
                    path=folder,
                )
        try:
            res = json.loads(paths["results.json"].read_text(encoding="utf-8"))
            syn, trials, params = res["synergies"], res["trials"], res["parameters"]
        except (ValueError, KeyError) as exc:
            raise InputError(
                f"results.json is not a solve's result ({exc})", path=paths["results.json"]
            ) from None
        config = loads_config(paths["config.toml"].read_text(encoding="utf-8"), base_dir=folder)
        # the solve wrote its inputs' absolute paths; its config.toml is relative to the original config
        inputs = res.get("inputs", {})
        for section in ("emg", "motion"):
            recorded = inputs.get(section)
            if recorded and Path(recorded).is_file():
                getattr(config, section).file = Path(recorded)
        C_all = _read_csv_columns(paths["coefficients_all.csv"])[1:]
        throws = _recorded_throws(
            config,
            C_all,
            np.asarray(trials["boundaries"]),
            list(trials["labels"]),
            trials["envelope_rate_hz"],
        )
        model = folder / "model.xml"
        xml = model.read_text(encoding="utf-8") if model.is_file() else ""
        return cls(config, np.asarray(syn["W"]), trials["envelope_rate_hz"], throws, params, xml, ball,
                   activation=res.get("activation_dynamics"))  # fmt: skip

    # ---- queries --------------------------------------------------------------------------

    @property
    def muscle_dofs(self) -> list[str]:
        return list(self.muscles.dofs)

    def scene(self, index: int, yaw: float = 0.0) -> ThrowScene:
        """The ready-to-throw window of recorded throw ``index``, the body turned by ``yaw`` radians (built once)."""
        key = (index, round(float(yaw), 9))
        if key not in self._scenes:
            if len(self._scenes) > 24:
                self._scenes.pop(next(iter(self._scenes)))
            self._scenes[key] = ThrowScene(self, self.throws[index], yaw)
        return self._scenes[key]

    def pivot(self, index: int) -> np.ndarray:
        """Where the thrower stands at the start of throw ``index``: the pelvis over the floor (x, y, 0), m."""
        t = self.motion.time_s
        frame = int(np.clip(np.searchsorted(t, self.throws[index].window_s[0]), 0, t.size - 1))
        p = pelvis_position(self.motion, frame)
        return np.array([p[0], p[1], 0.0])

    def recorded_range(self) -> np.ndarray:
        """Range ``(n_muscle_dofs, 2)`` of the muscle-driven angles over the recorded throws, radians."""
        t = self.motion.time_s
        keep = np.zeros(t.size, bool)
        for th in self.throws:
            keep |= (t >= th.window_s[0]) & (t <= th.window_s[1])
        values = np.array([self.motion.coordinate(d)[keep] for d in self.muscle_dofs])
        return np.column_stack([values.min(axis=1), values.max(axis=1)])


def _read_csv_columns(path: Path) -> np.ndarray:
    """A numeric CSV with one header line as columns ``(n_columns, n_rows)``."""
    try:
        return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).T
    except ValueError as exc:
        raise InputError(f"cannot read the table ({exc})", path=path) from None


def _release_events(config) -> list[float]:
    """Times of the 'release' events of the EMG (or motion) C3D, recording time, s."""
    from ..io import read_c3d

    times: list[float] = []
    for section in ("emg", "motion"):
        path = getattr(config, section).file
        if path is None or Path(path).suffix.lower() != ".c3d" or not Path(path).is_file():
            continue
        offset = config.trials.motion_offset_s if section == "motion" else 0.0
        times = [e.time_s - offset for e in read_c3d(path).events if "release" in e.label.lower()]
        if times:
            break
    return sorted(times)


def _recorded_throws(config, C_all, boundaries, labels, rate_hz) -> list[RecordedThrow]:
    """The recorded throws of a solve: windows of ``[trials]``, C(t) cut at ``boundaries``."""
    C_all = np.asarray(C_all, float)
    windows = list(config.trials.windows)
    if not windows:
        n = C_all.shape[1] / float(rate_hz)
        windows = [(0.0, n)]
    events = _release_events(config)
    out = []
    for k, (a, b) in enumerate(windows):
        inside = [t for t in events if a <= t <= b]
        label = labels[k] if k < len(labels) else f"trial {k + 1}"
        C = C_all[:, int(boundaries[k]) : int(boundaries[k + 1])]
        out.append(RecordedThrow(k, label, (float(a), float(b)), C, inside[0] if inside else None))
    return out


def recorded_distance_m(label: str) -> float | None:
    """The target distance a trial's name gives ('7m_3' -> 7.0), or None."""
    m = re.search(r"(\d+(?:\.\d+)?)\s*m(?![a-z])", label.lower())
    return float(m.group(1)) if m else None
