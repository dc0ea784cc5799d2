"""The whole solve: EMG and motion in, synergies and an adapted character out.

:func:`run_pipeline` is the one entry point of the command line (``solve``,
``demo``) and of the Blender operators. It follows the paper's Figure 4:

1. read the EMG (the channels mapped to model muscles, in model order);
2. process it (Appendix A) and cut the trials of ``[trials]``;
3. extract the synergies W and coefficients C (NMF; N given or suggested
   from the VAF curve), and take the replayed trial's C(t);
4. read the motion (model DoF, radians) of the replayed window;
5. stage ``raw``: simulate with the literature muscle parameters (Fig. 7);
6. stage ``parameters``: muscle-parameter optimisation (eq. 7, Fig. 8) on
   the ``[trials] calibrate`` throws (default: the replayed one);
7. stage ``coefficients``: C(t) optimisation and the activation filter
   (eq. 8 and Appendix C, Figs 9 and 10) on the replayed throw;
8. validation: every ``[trials] validate`` throw (default: all the others)
   with the calibrated parameters, with its recorded C(t) and with its C(t)
   re-optimised (``r2_validation``);
9. metrics: r^2 per DoF after each stage (Tables 1 and 2) and the
   cross-correlation of recorded and optimised C(t) (Figs 11 and 12).

The steps themselves live in :mod:`synergy_addon.solve` (reading, stages,
validation, the result type); this module calls them in turn.

Progress goes to ``progress(fraction, stage_name)``; ``cancel.check()`` is
called between steps (the stages check it inside too). The same config and
seed give the same result. Writing the files is :func:`synergy_addon.report.write_results`.

Public API:

* :func:`run_pipeline(config, progress=no_progress, cancel=None) -> PipelineResult`
* :func:`read_pipeline_emg(config) -> Recording`, :func:`read_pipeline_motion(config, skeleton) -> JointTrajectory`
* :class:`PipelineResult`, :class:`StageResult` (the stages' own, :mod:`.adaptation.results`)
* :func:`stage_options(solver_config)`: the stage functions' keyword arguments from ``[solve]``
* ``PAPER_R2``: the paper's Tables 1 and 2.
"""

from __future__ import annotations

import time

from .adaptation.results import StageResult
from .config import SolveConfig
from .errors import SolverError
from .logs import get_logger
from .progress import CancelToken, ProgressCallback, no_progress
from .solve.inputs import read_inputs, read_pipeline_emg, read_pipeline_motion
from .solve.result import PAPER_R2, PipelineResult, build_result
from .solve.stages import extraction, run_stages, stage_options
from .solve.steps import Steps, timed
from .solve.throws import Throws
from .solve.validation import compare_models, validate

log = get_logger(__name__)


def run_pipeline(
    config: SolveConfig, progress: ProgressCallback = no_progress, cancel: CancelToken | None = None
) -> PipelineResult:
    """Run the whole solve of ``config``; see the module docstring.

    Raises:
        ConfigError / InputError: a bad config or input (names the field, file, channel).
        SolverError: an unstable simulation (time and DoF named).
        Cancelled: ``cancel`` was set.
    """
    steps, t_start = Steps(progress, cancel), time.perf_counter()
    inputs = timed(steps, "read", lambda: read_inputs(config, steps))
    ex = timed(steps, "extraction", lambda: extraction(config, inputs, steps))
    W, notes = ex["chosen"].W, list(ex["notes"])
    steps.part("motion")(0.0, "building the character")
    throws = Throws(config, inputs, ex["trials"], ex["chosen"].C)
    replay = throws.trial(config.trials.replay)
    stages = run_stages(config, throws, replay, W, steps, notes)
    validation, labels = timed(steps, "validation", lambda: validate(config, throws, W, stages, steps, notes))
    comparisons = compare_models(config, throws, ex["trials"], steps)
    steps.timings["total"] = time.perf_counter() - t_start
    log.info("solve done in %.1f s", steps.timings["total"])
    steps.part("metrics")(1.0, "done")
    return build_result(
        config, inputs, ex, throws, replay, stages, validation, labels, comparisons, steps, notes
    )


__all__ = [
    "PAPER_R2",
    "PipelineResult",
    "StageResult",
    "read_pipeline_emg",
    "read_pipeline_motion",
    "run_pipeline",
    "stage_options",
    "SolverError",
]
