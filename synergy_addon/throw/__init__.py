"""Throws to a target, made in synergy space from the recorded throws (docs/throw.md).

The paper replays one recorded throw; here the calibrated character throws a
ball at a target it was never recorded throwing at: the nearest recorded
throw's C(t), each synergy scaled by a gain and smoothly reshaped at a few
knots (:mod:`.shape`), the release moved within 60 ms of the recorded one,
the recorded body turned to face the target.

Public API:

* :class:`~.character.ThrowCharacter` (``from_result(PipelineResult)``, ``from_folder(solve_dir)``,
  ``scene(index, yaw)`` -> :class:`~.scene.ThrowScene`)
* :func:`~.search.throw_at(character, target, options) -> ThrowSolution`,
  :class:`~.search.ThrowOptions`, :func:`~.search.distance_target`
* :func:`~.replay.resimulate(character, plan, coefficients) -> (ThrowMotion, landing)`, :class:`~.replay.ThrowPlan`
* :class:`~.ball.BallSpec`; :func:`~.settings.throw_settings` (the ``[throw]`` table)
* :func:`~.output.write_throw`, :func:`~.output.read_throw`
"""

from .ball import BallSpec
from .character import ThrowCharacter
from .replay import ThrowPlan, plan_of, resimulate
from .scene import ThrowMotion
from .search import ThrowOptions, ThrowSolution, distance_target, throw_at

__all__ = [
    "BallSpec",
    "ThrowCharacter",
    "ThrowMotion",
    "ThrowOptions",
    "ThrowPlan",
    "ThrowSolution",
    "distance_target",
    "plan_of",
    "resimulate",
    "throw_at",
]
