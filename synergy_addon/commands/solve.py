"""``python -m synergy_addon solve CONFIG.toml --out DIR``: the whole pipeline.

Reads the config (docs/config.md), runs :func:`synergy_addon.pipeline.run_pipeline`
with a progress bar on the terminal, writes the results atomically with
:func:`synergy_addon.report.write_results` and prints the r^2 table beside
the paper's Tables 1 and 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "solve"
HELP = "Run the whole pipeline of a TOML config: synergies, parameter and C(t) optimisation, report."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", help="the solve's TOML config (see docs/config.md)")
    parser.add_argument("--out", help="output folder (default: [output] dir of the config, or ./results)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    parser.add_argument("--seed", type=int, help="override [solve] seed")
    parser.add_argument(
        "--stages", help="override [solve] stages, comma separated (raw,parameters,coefficients)"
    )


def solve(config, out: Path, *, overwrite: bool = False, plots: bool = True, stream=None):
    """Run and write one solve with a terminal progress bar; returns (result, folder)."""
    from ..outputs import check_existing, reserve
    from ..pipeline import run_pipeline
    from ..progress import TerminalProgress
    from ..report import RESULT_BYTES, write_results

    overwrite = overwrite or config.output.overwrite
    # the folder is checked (writable, free space, not someone else's) and locked before the work
    with reserve(out, need_bytes=RESULT_BYTES):
        check_existing(out, "replace" if overwrite else "refuse")
        bar = TerminalProgress(stream=stream)
        try:
            result = run_pipeline(config, progress=bar)
        finally:
            bar.close()
        folder = write_results(result, out, overwrite=overwrite, plots=plots)
    return result, folder


def print_summary(result, folder: Path, stream=None) -> None:
    from ..report import r2_table

    stream = stream or sys.stdout
    print(
        f"synergies: N = {result.n_synergies} (suggested {result.n_suggested}), VAF = {100 * result.vaf:.1f}%",
        file=stream,
    )
    print(r2_table(result), file=stream)
    for label, xc in [(f"{result.n_synergies} synergies", result.cross_correlation)] + [
        (f"{n} synergies", comp.get("cross_correlation", {})) for n, comp in result.comparisons.items()
    ]:
        syn = xc.get("synergies", []) if xc else []
        if syn:
            print(
                f"C(t) after vs recorded ({label}): r at zero lag "
                + ", ".join(f"{x['zero_lag_r']:.3f}" for x in syn)
                + "; peak at lag "
                + ", ".join(f"{x['peak_lag_s']:+.2f} s" for x in syn),
                file=stream,
            )
    timing = ", ".join(f"{k} {v:.1f} s" for k, v in result.timings_s.items())
    print(f"timings: {timing}", file=stream)
    for note in result.notes:
        print(f"note: {note}", file=stream)
    print(f"results written to {folder}", file=stream)


def run(args: argparse.Namespace) -> int:
    from ..config import load_config
    from ..errors import ConfigError

    config = load_config(args.config)
    if args.seed is not None:
        if args.seed < 0:
            raise ConfigError("--seed must be zero or positive", field="solve.seed")
        config.solve.seed = args.seed
    if args.stages:
        from ..config import loads_config

        stages = [s.strip() for s in args.stages.split(",") if s.strip()]
        # re-check through the loader so the same messages apply
        config.solve.stages = loads_config(
            "[solve]\nstages = [" + ", ".join(f'"{s}"' for s in stages) + "]\n"
        ).solve.stages
    out = Path(args.out) if args.out else (config.output.dir or Path.cwd() / "results")
    result, folder = solve(config, out, overwrite=args.overwrite, plots=not args.no_plots)
    print_summary(result, folder)
    return 0
