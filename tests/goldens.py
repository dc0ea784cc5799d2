"""Reference data the tests compare against: numbers (tests/golden/*.json) and figures (tests/golden/*.png).

Golden files change only on purpose: run the tests that own them with
``SYNERGY_UPDATE_GOLDEN=1``; each rewrites its file, skips with a message
saying so, and the diff is reviewed and committed (tests/golden/README.md).
Without the variable a missing golden file is a failure, never a pass.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
from pathlib import Path

import numpy as np
import pytest

GOLDEN = Path(__file__).resolve().parent / "golden"
UPDATE = os.environ.get("SYNERGY_UPDATE_GOLDEN") == "1"

# Blender's render tests (tests/python/modules/render_report.py, idiff): a pixel
# fails when a channel differs by more than 0.016 (about 4/255). Blender lets
# 1 % of a render's pixels fail; a plot is mostly white, and moving its "N = 2"
# marker line to N = 3 changes only 0.98 % of the pixels, so figures get 0.2 %.
PIXEL_TOLERANCE = 0.016
FAILED_PIXELS_ALLOWED = 0.002


def _provenance(produced_by: str) -> dict:
    import matplotlib
    import scipy

    return {
        "produced_by": produced_by,
        "date": datetime.date.today().isoformat(),
        "environment": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "matplotlib": matplotlib.__version__,
            "machine": platform.machine(),
        },
        "update": "SYNERGY_UPDATE_GOLDEN=1 .venv/bin/python -m pytest " + produced_by.split("::")[0],
    }


def golden_values(name: str, computed: dict, produced_by: str, meaning: str) -> dict:
    """The stored ``values`` of tests/golden/<name>.json; with SYNERGY_UPDATE_GOLDEN=1, ``computed`` is stored."""
    path = GOLDEN / f"{name}.json"
    if UPDATE:
        doc = {"meaning": meaning, **_provenance(produced_by), "values": computed}
        path.write_text(json.dumps(doc, indent=2) + "\n")
        pytest.skip(f"{path.name} rewritten from this run; review the diff and commit it")
    if not path.is_file():
        pytest.fail(f"no golden file {path}; create it with SYNERGY_UPDATE_GOLDEN=1 and commit it")
    return json.loads(path.read_text())["values"]


def read_png(path: Path) -> np.ndarray:
    """RGBA floats in [0, 1], shape (rows, columns, 4)."""
    from matplotlib.image import imread

    img = np.asarray(imread(os.fspath(path)), dtype=float)
    if img.shape[-1] == 3:
        img = np.concatenate([img, np.ones(img.shape[:2] + (1,))], axis=-1)
    return img


def ink(image: np.ndarray) -> float:
    """Fraction of a figure's pixels that are not near-white: a drawn figure has some, a blank one none."""
    return float(np.mean(image[..., :3].min(axis=-1) < 0.8))


def image_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of pixels whose largest channel difference exceeds PIXEL_TOLERANCE (1.0 for other sizes)."""
    if a.shape != b.shape:
        return 1.0
    return float(np.mean(np.abs(a - b).max(axis=-1) > PIXEL_TOLERANCE))


def assert_image_matches(path: Path, name: str, produced_by: str) -> float:
    """``path`` (a PNG just drawn) equals tests/golden/<name>.png within Blender's render tolerance."""
    golden = GOLDEN / f"{name}.png"
    if UPDATE:
        golden.write_bytes(Path(path).read_bytes())
        return 0.0
    if not golden.is_file():
        pytest.fail(f"no golden image {golden}; create it with SYNERGY_UPDATE_GOLDEN=1 ({produced_by})")
    diff = image_difference(read_png(Path(path)), read_png(golden))
    assert diff <= FAILED_PIXELS_ALLOWED, (
        f"{Path(path).name} differs from {golden.name} on {100 * diff:.2f} % of its pixels "
        f"(more than {PIXEL_TOLERANCE:g} in a channel; {100 * FAILED_PIXELS_ALLOWED:g} % allowed)"
    )
    return diff
