"""``python -m synergy_addon extract FILE``: muscle synergies from an EMG recording.

Reads the EMG, processes it (Appendix A), cuts and concatenates trials,
computes the VAF curve for N = 1..D, picks N (given, or the smallest
reaching the threshold) and writes, atomically, into the output folder:

* ``synergies.json``: muscles, W, N, VAF overall and per muscle, the VAF
  curve, the suggested N, the processing and NMF settings, the input file
  and the trial boundaries;
* ``coefficients.csv``: ``time_s`` over the concatenated trials, then one
  column per synergy (``c1``..``cN``);
* ``envelopes.csv``: ``time_s`` then one column per muscle (the matrix A);
* ``synergies.png`` (paper, Fig. 5), ``coefficients.png`` (Fig. 6) and
  ``vaf_curve.png``.

:func:`extract` (compute) and :func:`write_outputs` (files) are the two
halves, callable without the command line.
"""

from __future__ import annotations

import argparse
import json
import os
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError, SynergyWarning
from ..logs import get_logger
from ..outputs import MANIFEST, OutputFolder, reserve
from ..progress import TerminalProgress, no_progress
from ..recording import Recording
from ..synergies import extraction
from ..synergies.emg import ECG_METHODS, NORMALISATIONS, ProcessingSettings, parse_windows
from ..synergies.extraction import Extraction, InputKind, NmfOptions
from ..synergies.nmf import DEFAULT_AGREE, DEFAULT_MAX_ITER, DEFAULT_RESTARTS, DEFAULT_TOL

NAME = "extract"
HELP = "Extract muscle synergies W and coefficients C from an EMG recording (NMF, VAF curve, plots)."

FORMAT = "synergy-control/synergies"
FORMAT_VERSION = 1

INPUT_KINDS = tuple(k.value for k in InputKind)

log = get_logger(__name__)


def extract(
    recording: Recording,
    settings: ProcessingSettings | None = None,
    *,
    restarts: int = DEFAULT_RESTARTS,
    agree: int = DEFAULT_AGREE,
    seed: int = 0,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    **kwargs,
) -> Extraction:
    """:func:`synergies.extraction.extract` with the NMF options spelled as on the command line.

    The other keywords (``n``, ``threshold``, ``windows``, ``events``, ``onsets``,
    ``mvc``, ``input_kind``, ``muscles``, ``progress``, ``cancel``) are passed on.
    """
    options = NmfOptions(restarts=restarts, agree=agree, seed=seed, tol=tol, max_iter=max_iter)
    return extraction.extract(recording, settings, options=options, **kwargs)


def _csv(path: Path, header: list[str], time_s: np.ndarray, rows: np.ndarray) -> None:
    table = np.column_stack([time_s, np.asarray(rows).T])
    np.savetxt(path, table, delimiter=",", header=",".join(header), comments="", fmt="%.9g")


def synergies_document(result: Extraction, input_file: str = "") -> dict:
    """The content of synergies.json as a dict (JSON-ready)."""
    s = result.chosen
    tr = result.trials
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "input_file": str(input_file),
        "muscles": list(s.muscles),
        "n": s.n,
        "W": s.W.tolist(),
        "W_layout": "rows are muscles, columns are synergies; each column has unit Euclidean norm",
        "vaf": s.vaf,
        "vaf_per_muscle": {m: float(v) for m, v in zip(s.muscles, s.vaf_per_muscle)},
        "vaf_definition": "uncentred: 1 - ||A - WC||^2 / ||A||^2",
        "vaf_curve": [
            {"n": c.n, "vaf": c.vaf, "converged": c.converged, "restarts_run": c.restarts_run}
            for c in result.curve
        ],
        "suggested_n": result.suggested_n,
        "threshold": result.threshold,
        "n_chosen_by": "given" if result.n_given else "suggested",
        "converged": s.converged,
        "iterations": s.iterations,
        "nmf": {"method": "ANLS with block principal pivoting", **result.nmf},
        "processing": result.settings.to_dict(),
        "envelope_rate_hz": tr.rate_hz,
        "trials": {
            "labels": list(tr.labels),
            "windows_s": [list(w) for w in tr.windows_s],
            "boundaries": [int(b) for b in tr.boundaries],
        },
        "files": {
            "coefficients": "coefficients.csv",
            "envelopes": "envelopes.csv",
            "plots": ["synergies.png", "coefficients.png", "vaf_curve.png"],
        },
        "notes": list(result.notes),
    }


def _have_matplotlib() -> bool:
    import importlib.util

    return importlib.util.find_spec("matplotlib") is not None


# What write_outputs puts in a folder: only a folder holding nothing else may be replaced.
OUTPUT_FILES = ("synergies.json", "coefficients.csv", "envelopes.csv", "synergies.png", "coefficients.png",
                "vaf_curve.png")  # fmt: skip


def check_output_folder(out_dir: str | os.PathLike) -> Path:
    """The resolved output folder; InputError unless it is new, empty or a previous output.

    The folder is replaced as a whole, so anything else in it (``--out .``,
    a home folder, a file) would be lost: such a destination is refused.
    """
    out = Path(out_dir).expanduser().resolve()
    if not out.exists():
        return out
    if not out.is_dir():
        raise InputError("the output path is an existing file, not a folder; choose another --out", path=out)
    foreign = sorted(p.name for p in out.iterdir() if p.name not in (*OUTPUT_FILES, MANIFEST))
    if foreign:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise InputError(
            f"the output folder exists and holds files that are not synergy outputs ({shown}); it would be "
            "replaced as a whole, so choose a new or empty folder for --out",
            path=out,
        )
    return out


def write_outputs(
    result: Extraction, out_dir: str | os.PathLike, input_file: str = "", plots: bool = True
) -> Path:
    """Write synergies.json, the CSVs and the PNGs into ``out_dir``, atomically.

    Everything is written into a temporary folder beside ``out_dir`` which
    then replaces it, so a failure never leaves a half-written folder. An
    existing ``out_dir`` must be empty or a previous output
    (:func:`check_output_folder`).
    """
    out = check_output_folder(out_dir)
    with OutputFolder(out, existing="replace") as folder:
        tmp = folder.tmp
        s = result.chosen
        tr = result.trials
        t = tr.time_s()
        doc = synergies_document(result, input_file)
        (tmp / "synergies.json").write_text(json.dumps(doc, indent=2) + "\n")
        _csv(tmp / "coefficients.csv", ["time_s"] + [f"c{i + 1}" for i in range(s.n)], t, s.C)
        _csv(tmp / "envelopes.csv", ["time_s"] + list(tr.channels), t, tr.data)
        if plots and not _have_matplotlib():
            warnings.warn(
                "matplotlib is not installed: the PNG figures were skipped", SynergyWarning, stacklevel=2
            )
            plots = False
        if plots:
            from .. import plots as P

            P.plot_synergies(s.W, s.muscles, tmp / "synergies.png")
            P.plot_coefficients(s.C, tr.rate_hz, tmp / "coefficients.png", tr.boundaries, tr.labels)
            P.plot_vaf_curve(
                [c.n for c in result.curve],
                [c.vaf for c in result.curve],
                tmp / "vaf_curve.png",
                result.threshold,
                s.n,
            )
    return out


def summary(result: Extraction) -> str:
    """A short text table: the VAF curve, then W and VAF per muscle for the chosen N."""
    s = result.chosen
    lines = ["  N   VAF"]
    for c in result.curve:
        mark = []
        if c.n == result.suggested_n:
            mark.append(f"suggested (>= {100 * result.threshold:g} %)")
        if c.n == s.n:
            mark.append("chosen")
        lines.append(f"{c.n:3d}  {100 * c.vaf:5.1f} %  {', '.join(mark)}".rstrip())
    width = max(len(m) for m in s.muscles)
    lines.append("")
    lines.append(f"{'muscle':<{width}}  VAF     " + "  ".join(f"w{i + 1:<4d}" for i in range(s.n)))
    for d, m in enumerate(s.muscles):
        ws = "  ".join(f"{s.W[d, i]:.3f}" for i in range(s.n))
        lines.append(f"{m:<{width}}  {100 * s.vaf_per_muscle[d]:5.1f} %  {ws}")
    lines.append(
        f"N = {s.n}, VAF {100 * s.vaf:.1f} %, {result.trials.n_trials} trial(s), "
        f"{result.trials.data.shape[1]} samples at {result.trials.rate_hz:g} Hz"
        + ("" if s.converged else " (NMF stopped at max_iter: not converged)")
    )
    return "\n".join(lines)


EXAMPLES = """examples:
  python -m synergy_addon extract ../shared/data/pyomeca_arm_lifting/markers_analogs.c3d
  python -m synergy_addon extract trial.c3d --muscles Delt_ant Biceps Triceps --n 2 --out arm
  python -m synergy_addon extract throws.c3d --events Start Stop --mvc mvc.c3d
  python -m synergy_addon extract activations.sto --envelope

Writes synergies.json, coefficients.csv, envelopes.csv and three PNG figures
into the output folder, which is replaced as a whole (a folder holding other
files is refused)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EXAMPLES
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument(
        "file",
        metavar="FILE",
        help="EMG recording: .c3d, Vicon Nexus or plain .csv, OpenSim .sto/.mot, MATLAB .mat",
    )
    parser.add_argument(
        "--muscles", nargs="+", metavar="NAME", help="channels to use, in this order (default: all EMG)"
    )
    parser.add_argument(
        "--n", type=int, help="number of synergies (default: the smallest reaching --threshold)"
    )
    parser.add_argument("--out", metavar="DIR", help="output folder (default: ./<file name>_synergies)")
    _add_nmf_arguments(parser)
    _add_processing_arguments(parser.add_argument_group("processing (paper, Appendix A)"))
    t = parser.add_argument_group("trials (default: the whole recording)")
    t.add_argument("--windows", metavar="A:B,...", help='trial windows in seconds, e.g. "0.5:2.0,3:4.5"')
    t.add_argument("--events", nargs=2, metavar=("START", "STOP"), help="trials between pairs of C3D events")
    t.add_argument("--onsets", action="store_true", help="find trials by onset detection on the envelopes")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_numbers(parser, rows) -> None:
    """One option per row of ``(flag, type, default, metavar, help)``."""
    for flag, kind, default, metavar, what in rows:
        parser.add_argument(flag, type=kind, default=default, metavar=metavar, help=what)


def _add_nmf_arguments(parser: argparse.ArgumentParser) -> None:
    """--threshold and the NMF options (restarts, agree, seed, tol, max-iter)."""
    _add_numbers(parser, [
        ("--threshold", float, 0.9, "FRACTION", "VAF threshold for the suggested N, a fraction (0.9 = 90 %%)"),
        ("--restarts", int, DEFAULT_RESTARTS, "K",
         f"NMF runs at most, the first from NNDSVDa, the others seeded random ({DEFAULT_RESTARTS})"),
        ("--agree", int, DEFAULT_AGREE, "K",
         f"stop the restarts once this many reach the best VAF within 1e-4; 0 runs all ({DEFAULT_AGREE})"),
        ("--seed", int, 0, "SEED", "seed of the NMF restarts (0)"),
        ("--tol", float, DEFAULT_TOL, None,
         f"a run stops when one iteration gains less VAF than this ({DEFAULT_TOL:g})"),
        ("--max-iter", int, DEFAULT_MAX_ITER, "K", f"NMF iterations per restart ({DEFAULT_MAX_ITER})"),
    ])  # fmt: skip


# The filter options: (flag, the ProcessingSettings field it sets, type, metavar, help); the
# field's default is the option's.
# fmt: off
FILTER_OPTIONS = (
    ("--band-order", "band_order", int, "ORDER",
     "Butterworth order of the band-pass, run forward and backward"),
    ("--lowpass", "lowpass_hz", float, "HZ", "envelope low-pass in Hz"),
    ("--lowpass-order", "lowpass_order", int, "ORDER",
     "Butterworth order of the low-pass, run forward and backward"),
    ("--rate", "target_rate_hz", float, "HZ", "envelope rate in Hz"),
)
# fmt: on


def _add_processing_arguments(g) -> None:
    """The EMG processing options of Appendix A, with the defaults of ProcessingSettings."""
    d = ProcessingSettings()
    g.add_argument(
        "--input",
        choices=INPUT_KINDS,
        default="auto",
        help="emg: raw EMG, filtered as below; envelope: envelopes or activations (e.g. OpenSim .sto), "
        "only resampled and normalised; auto: envelope when every channel is dimensionless (auto)",
    )
    g.add_argument(
        "--envelope",
        dest="input",
        action="store_const",
        const="envelope",
        help="same as --input envelope: skip band-pass, rectification and low-pass",
    )
    g.add_argument(
        "--band",
        nargs=2,
        type=float,
        metavar=("LOW", "HIGH"),
        default=[d.band_low_hz, d.band_high_hz],
        help="band-pass edges in Hz (10 450)",
    )
    for flag, name, kind, metavar, what in FILTER_OPTIONS:
        default = getattr(d, name)
        g.add_argument(
            flag, dest=name, type=kind, default=default, metavar=metavar, help=f"{what} ({default:g})"
        )
    g.add_argument(
        "--normalise",
        choices=NORMALISATIONS,
        default=d.normalise,
        help="per-muscle normalisation: by its peak across all trials, by the peak of an MVC "
        "recording (--mvc), or none (peak)",
    )
    g.add_argument(
        "--mvc", metavar="FILE", help="maximum voluntary contraction recording (for --normalise mvc)"
    )
    g.add_argument(
        "--ecg",
        nargs="?",
        const="ica",
        default="none",
        choices=ECG_METHODS,
        help="remove ECG artefacts: ica (FastICA, ECG-like components high-passed) or highpass "
        "(every channel high-passed at 30 Hz); --ecg alone: ica (none)",
    )
    g.add_argument(
        "--max-gap", type=float, default=d.max_gap_s, metavar="S", help="longest NaN gap filled, s (0.05)"
    )


def settings_from_args(args: argparse.Namespace) -> ProcessingSettings:
    """ProcessingSettings from the command line options."""
    if args.mvc and args.normalise != "mvc":
        args.normalise = "mvc"
    s = ProcessingSettings(
        band_low_hz=args.band[0],
        band_high_hz=args.band[1],
        normalise=args.normalise,
        ecg=args.ecg,
        max_gap_s=args.max_gap,
        **{name: getattr(args, name) for _, name, *_ in FILTER_OPTIONS},
    )
    s.validate()
    return s


def nmf_options_from_args(args: argparse.Namespace) -> NmfOptions:
    """The NMF options of the command line; InputError for impossible ones (before any file is read)."""
    checks = [
        ("n", args.n is None or args.n >= 1, "--n must be at least 1"),
        ("threshold", 0.0 < args.threshold <= 1.0, "--threshold is a VAF fraction in (0, 1], e.g. 0.9"),
        ("restarts", args.restarts >= 1, "--restarts must be at least 1"),
        ("agree", args.agree >= 0, "--agree must be 0 (run every restart) or more"),
        ("tol", args.tol > 0, "--tol must be positive, e.g. 1e-6"),
        ("max_iter", args.max_iter >= 1, "--max-iter must be at least 1"),
    ]
    for name, ok, what in checks:
        if not ok:
            raise InputError(f"{what}, got {getattr(args, name)!r}", field=name)
    return NmfOptions(
        restarts=args.restarts, agree=args.agree, seed=args.seed, tol=args.tol, max_iter=args.max_iter
    )


def run(args: argparse.Namespace) -> int:

    if sum(x is not None and x is not False for x in (args.windows, args.events, args.onsets or None)) > 1:
        raise InputError("give only one of --windows, --events and --onsets")
    settings = settings_from_args(args)
    windows = parse_windows(args.windows) if args.windows else None
    options = nmf_options_from_args(args)
    out = args.out or f"{Path(args.file).stem}_synergies"
    check_output_folder(out)  # before the work, so a bad --out costs nothing
    # the folder is locked and its disk checked for the whole run (the envelopes, CSVs and figures)
    size = Path(args.file).stat().st_size if Path(args.file).is_file() else 0
    with reserve(out, need_bytes=size // 4 + 8 * 1024**2):
        return _read_extract_write(args, out, settings, windows, options)


def _read_extract_write(args: argparse.Namespace, out, settings, windows, options: NmfOptions) -> int:
    from ..io import read_emg

    recording = read_emg(args.file, channels=args.muscles)
    mvc = read_emg(args.mvc, channels=recording.channels) if args.mvc else None
    bar = None if args.quiet else TerminalProgress()
    progress = no_progress
    if bar is not None:

        def progress(fraction: float, stage: str) -> None:
            # One stage name per phase so logs get a line per phase, not per restart.
            bar(fraction, "processing EMG" if fraction < 0.3 else "extracting synergies")

    try:
        result = extraction.extract(
            recording,
            settings,
            n=args.n,
            threshold=args.threshold,
            options=options,
            windows=windows,
            events=tuple(args.events) if args.events else None,
            onsets=args.onsets,
            mvc=mvc,
            input_kind=args.input,
            progress=progress,
        )
        log.info("writing the outputs into %s", Path(out).resolve())
        path = write_outputs(result, out, input_file=str(args.file), plots=not args.no_plots)
    finally:
        if bar is not None:
            bar.close()
    print(summary(result))
    print(f"written to {path}")
    return 0
