"""Progress shares, cancellation and timings of a solve's steps."""

from __future__ import annotations

import time

from ..progress import CancelToken, ProgressCallback, subrange

# Fractions of the progress bar given to each step (they sum to 1).
SHARES = {
    "read": 0.03,
    "extract": 0.1,
    "motion": 0.02,
    "raw": 0.02,
    "parameters": 0.35,
    "coefficients": 0.15,
    "validation": 0.3,
    "metrics": 0.03,
}


class Steps:
    """Progress shares, cancellation and timings of the pipeline's steps."""

    def __init__(self, progress: ProgressCallback, cancel: CancelToken | None) -> None:
        self.progress, self.cancel, self.timings = progress, cancel, {}
        self.bounds, acc = {}, 0.0
        for k, v in SHARES.items():
            self.bounds[k] = (acc, acc + v)
            acc += v

    def part(self, name: str, title: str | None = None) -> ProgressCallback:
        bar = subrange(self.progress, *self.bounds[name])
        return bar if title is None else named(bar, title)

    def check(self) -> None:
        if self.cancel is not None:
            self.cancel.check()


def timed(steps: Steps, name: str, work):
    """Run ``work()``, record its wall-clock seconds under ``name`` and check for a cancel."""
    t = time.perf_counter()
    out = work()
    steps.timings[name] = time.perf_counter() - t
    steps.check()
    return out


def named(progress: ProgressCallback, name: str) -> ProgressCallback:
    """Keep the stage name on the bar, whatever sub-step name the stage reports."""

    def report(fraction: float, stage: str) -> None:
        progress(fraction, name if not stage or stage == name else f"{name}: {stage}")

    return report
