"""Command line: ``python -m synergy_addon [-v|-q] COMMAND ...``.

Each command lives in its own module of :mod:`synergy_addon.commands` with
``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``; they
are discovered here so adding a command touches no other file.

Exit status (``docs/errors.md``): 0 done, 1 refused input (one sentence on
stderr), 2 wrong usage, 3 internal error (a short report and the path of the
saved traceback instead of the traceback), 130 interrupted (Ctrl-C), 143
stopped by SIGTERM (temporary files removed).
"""

from __future__ import annotations

import argparse
import datetime
import errno
import importlib
import logging
import os
import pkgutil
import sys
import tempfile
import traceback
import warnings
from pathlib import Path

from . import __version__, commands
from .errors import SynergyError, SynergyWarning, Terminated, UsageError
from .logs import ROOT, LogLevel, level_from_flags, set_level

EXIT_OK = 0
EXIT_REFUSED = 1
EXIT_USAGE = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143

log = logging.getLogger(ROOT)  # the solver's whole tree (synergy_addon.logs)

# OSErrors that are the user's environment, not a bug: said in one sentence, exit 1.
_ENVIRONMENT_ERRNOS = {errno.EACCES, errno.EPERM, errno.ENOSPC, errno.EROFS, errno.ENOENT, errno.EISDIR,
                       errno.ENOTDIR, getattr(errno, "EDQUOT", -1)}  # fmt: skip


def _command_modules():
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            yield importlib.import_module(f"{commands.__name__}.{info.name}")


def _add_logging_options(parser: argparse.ArgumentParser, dest: str) -> None:
    taken = parser._option_string_actions  # a command may have its own --quiet (no progress bar)
    if "--verbose" not in taken:
        flags = ["-v", "--verbose"] if "-v" not in taken else ["--verbose"]
        parser.add_argument(*flags, action="count", default=0, dest=f"{dest}_verbose",
                            help="say more (-v: steps, -vv: debugging detail)")  # fmt: skip
    if "--quiet" not in taken:
        flags = ["-q", "--quiet"] if "-q" not in taken else ["--quiet"]
        parser.add_argument(*flags, action="store_true", dest=f"{dest}_quiet", help="errors only")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        # "synergy" when run as the installed console command
        prog="synergy" if Path(sys.argv[0]).name == "synergy" else "python -m synergy_addon",
        description="Muscle synergies from EMG, and a synergy-driven MuJoCo character.",
        epilog="exit status: 0 done, 1 input refused, 2 usage, 3 internal error (see docs/errors.md)",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    _add_logging_options(parser, "main")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _command_modules():
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        _add_logging_options(p, "sub")
        p.set_defaults(_run=module.run)
    return parser


def _log_level(args: argparse.Namespace) -> LogLevel:
    """``-vv`` debug, ``-v`` info, ``-q`` errors only (before or after the command), else warnings."""
    verbose = getattr(args, "main_verbose", 0) + getattr(args, "sub_verbose", 0)
    quiet = any(getattr(args, k, False) for k in ("main_quiet", "sub_quiet", "quiet"))
    return level_from_flags(verbose, quiet)


def configure_logging(level: LogLevel | str | int) -> None:
    """Log records of the solver to stderr as ``LEVEL: message`` at ``level`` and above."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(levelname)s: %(message)s"))
    set_level(level, handler=handler)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    if log.level > logging.WARNING:
        return
    if issubclass(category, SynergyWarning):
        print(f"warning: {message}", file=sys.stderr)
    else:
        print(warnings.formatwarning(message, category, filename, lineno, line), file=sys.stderr, end="")


def crash_folder() -> Path:
    """Where tracebacks of internal errors are saved: $SYNERGY_CRASH_DIR, else the user cache, else temp."""
    if os.environ.get("SYNERGY_CRASH_DIR"):
        return Path(os.environ["SYNERGY_CRASH_DIR"])
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "synergy_addon" / "crashes"


def _save_traceback(argv: list[str]) -> Path | None:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    text = (
        f"synergy_addon {__version__}, Python {sys.version.split()[0]} on {sys.platform}\n"
        f"command: python -m synergy_addon {' '.join(argv)}\n\n{traceback.format_exc()}"
    )
    for folder in (crash_folder(), Path(tempfile.gettempdir()) / "synergy_addon-crashes"):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / f"crash-{stamp}-{os.getpid()}.txt"
            path.write_text(text, encoding="utf-8")
            return path
        except OSError:
            continue
    return None


def _internal_error(exc: BaseException, argv: list[str]) -> int:
    saved = _save_traceback(argv)
    where = f"the traceback is saved in {saved}" if saved else "the traceback could not be saved"
    print(
        f"internal error: {type(exc).__name__}: {exc}\n"
        f"  synergy_addon {__version__}, command: python -m synergy_addon {' '.join(argv)}\n"
        f"  {where}; please report it with that file (this is a bug, not a problem with your input)",
        file=sys.stderr,
    )
    return EXIT_INTERNAL


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns the exit status (see the module docstring)."""
    from .outputs_process import install_signal_handlers, route_mujoco_log

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)  # argparse exits itself: 0 for --help and --version, 2 for mistakes
    if not getattr(args, "_run", None):
        parser.print_help()
        return EXIT_USAGE
    configure_logging(_log_level(args))
    warnings.showwarning = _show_warning
    install_signal_handlers()
    route_mujoco_log()
    try:
        return int(args._run(args) or 0)
    except UsageError as exc:
        print(f"usage error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except SynergyError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Terminated:
        print("stopped (SIGTERM); temporary files removed", file=sys.stderr)
        return EXIT_TERMINATED
    except OSError as exc:
        if exc.errno in _ENVIRONMENT_ERRNOS:
            name = f" '{exc.filename}'" if exc.filename else ""
            print(f"error: cannot use{name}: {exc.strerror or exc}", file=sys.stderr)
            return EXIT_REFUSED
        return _internal_error(exc, argv)
    except Exception as exc:
        return _internal_error(exc, argv)
