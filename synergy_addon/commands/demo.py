"""``python -m synergy_addon demo --out DIR``: the whole method on the generated throwing sample.

Solves ``samples/configs/throwing.toml`` (18 generated throws: synergy
extraction, muscle-parameter optimisation, C(t) optimisation and filter) and
writes the report (results.json, CSVs, MJCF, figures) into DIR, then prints
the r^2 table beside the paper's and where everything went. The Blender part
(keying the full-body armature, activation colours, a saved .blend and a
rendered preview) is ``samples/run_demo.py``, which calls :func:`run_demo`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "demo"
HELP = "Solve the bundled (generated) throwing sample and write the report: the one-command demo."

# The extension root holds samples/ beside the solver package.
SAMPLES = Path(__file__).resolve().parents[2] / "samples"
DEMO_CONFIG = SAMPLES / "configs" / "throwing.toml"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="demo_out", help="output folder (default: ./demo_out)")
    parser.add_argument(
        "--config", default=str(DEMO_CONFIG), help="config to solve (default: the throwing sample)"
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")


def _is_previous_result(folder: Path) -> bool:
    return folder.is_dir() and (not any(folder.iterdir()) or (folder / "results.json").is_file())


def run_demo(
    out: str | Path = "demo_out", config_path: str | Path = DEMO_CONFIG, *, plots: bool = True, stream=None
):
    """Solve the demo config into ``out`` (replacing a previous result there); returns (result, folder)."""
    from ..config import load_config
    from ..errors import InputError
    from .solve import solve

    if Path(config_path) == DEMO_CONFIG and not DEMO_CONFIG.is_file():
        raise InputError(
            "the bundled sample is not installed here (the wheel holds the solver only): run the demo from "
            "a clone of the repository, or give --config CONFIG.toml",
            path=DEMO_CONFIG,
        )
    out = Path(out)
    if out.exists() and not _is_previous_result(out):
        raise InputError(
            "the folder exists and does not hold a previous result; choose another --out", path=out
        )
    config = load_config(config_path)
    return solve(config, out, overwrite=True, plots=plots, stream=stream)


def run(args: argparse.Namespace) -> int:
    from .solve import print_summary

    result, folder = run_demo(args.out, args.config, plots=not args.no_plots)
    print("demo: the GENERATED throwing sample (samples/throwing/README.md), replaying its first 2 m throw")
    print_summary(result, folder)
    for name in ("results.json", "q.csv", "coefficients.csv", "model.xml", "fig09_coefficients_motion.png"):
        print(f"  {folder / name}")
    return 0
