"""Build the extension zips, one per platform, with Blender's own tool.

    python tools/build_extension.py [--platforms linux-x64 windows-x64 macos-arm64] [--out dist]

1. ``pip download`` the platform wheels of what the solver needs beyond
   numpy (Blender ships numpy): scipy and mujoco-core, at the versions of
   pyproject's dev group, for CPython 3.11 on each platform, into
   ``wheels/<platform>/`` (gitignored; a cache: present wheels are reused).
2. Copy the extension's files into ``dist/build/synergy_control/`` (the
   manifest's ``[build] paths_exclude_pattern`` still applies) and rewrite
   the COPY's manifest: its ``wheels`` list and ``platforms``. The
   repository's ``blender_manifest.toml`` is never changed.
   ``sample/`` of the copy gets a small cut of the generated throwing
   sample (``samples/throwing/``, which the zip leaves out): its first
   three throws, for the panel's *Load Sample* button (see
   :func:`write_sample`).
3. ``blender_ext.py build --split-platforms`` (the CLI of Blender's extension
   manager, shipped inside the bpy wheel, runnable with plain Python) makes
   ``dist/synergy_control-<version>-<platform>.zip``, and ``blender_ext.py
   validate`` checks each zip.

Prints the zips and their sizes; exits non-zero on any failure.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# pip --platform tags per Blender platform (newest first is not required:
# pip takes any of them). macOS: a tag stands for that version and older ones,
# so macosx_12_0 gives wheels that load on macOS 12 and later (scipy's own
# macosx_12_0 wheel, not its macOS 14 one). There is no Intel-Mac zip:
# mujoco-core 4.0.1 publishes no macOS x86_64 wheel.
PLATFORM_TAGS = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_12_0_arm64"],
}
MACOS_MAX = (12, 0)  # the oldest macOS the zip supports: no cached wheel may need a newer one
BUNDLED = ("scipy", "mujoco-core")
SAMPLE_DIR = "sample"  # the zip's folder of the cut sample (operators/sample.py reads it)
SAMPLE_THROWS = 3


def blender_ext_cli() -> Path:
    """blender_ext.py of the installed bpy module (any version directory)."""
    import importlib.util

    spec = importlib.util.find_spec("bpy")
    if spec is None or spec.origin is None:
        raise SystemExit("error: the bpy module is not installed; run tools/bootstrap.sh")
    root = Path(spec.origin).parent
    found = sorted(root.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        raise SystemExit(f"error: blender_ext.py not found under {root}")
    return found[-1]


def pinned_versions() -> dict[str, str]:
    """Versions of the bundled packages from pyproject's dev group."""
    pyproject = tomllib.loads((REPO / "pyproject.toml").read_text())
    pins = {}
    for req in pyproject["dependency-groups"]["dev"]:
        m = re.match(r"^([A-Za-z0-9_.-]+)==([^;\s]+)", req)
        if m and m.group(1).lower() in BUNDLED:
            pins[m.group(1).lower()] = m.group(2)
    missing = [p for p in BUNDLED if p not in pins]
    if missing:
        raise SystemExit(f"error: pyproject.toml's dev group pins no version of {', '.join(missing)}")
    return pins


def download_wheels(platform: str, cache: Path) -> list[Path]:
    """The wheels of one platform (downloaded once, then reused from the cache)."""
    target = cache / platform
    target.mkdir(parents=True, exist_ok=True)
    pins = pinned_versions()
    wanted = {name: f"{name}=={version}" for name, version in pins.items()}
    have = {name: _find_wheel(target, name, pins[name]) for name in wanted}
    todo = [spec for name, spec in wanted.items() if have[name] is None]
    if todo:
        cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "--only-binary=:all:"]
        cmd += [
            "--python-version",
            "3.11",
            "--implementation",
            "cp",
            "--abi",
            "cp311",
            "--abi",
            "abi3",
            "--abi",
            "none",
        ]
        for tag in PLATFORM_TAGS[platform]:
            cmd += ["--platform", tag]
        cmd += ["-d", str(target), *todo]
        print(f"[{platform}] pip download {' '.join(todo)}", flush=True)
        subprocess.run(cmd, check=True)
    wheels = []
    for name in wanted:
        wheel = _find_wheel(target, name, pins[name])
        if wheel is None:
            raise SystemExit(f"error: no {name} {pins[name]} wheel for {platform} in {target}")
        wheels.append(wheel)
    return wheels


def _find_wheel(folder: Path, name: str, version: str) -> Path | None:
    stem = name.replace("-", "_")
    found = [w for w in sorted(folder.glob(f"{stem}-{version}-*.whl")) if _old_enough(w)]
    return found[0] if found else None


def _old_enough(wheel: Path) -> bool:
    """False for a macOS wheel that needs a macOS newer than ``MACOS_MAX`` (an earlier cache's)."""
    m = re.search(r"macosx_(\d+)_(\d+)_", wheel.name)
    return m is None or (int(m.group(1)), int(m.group(2))) <= MACOS_MAX


def copy_sources(build: Path) -> None:
    """The extension's files (git-tracked or not, without caches and venvs) into ``build``."""
    if build.exists():
        shutil.rmtree(build)
    skip = {".git", ".venv", ".venv-bpy45", "dist", "wheels", "__pycache__", ".pytest_cache", ".ruff_cache"}

    def ignore(folder: str, names: list[str]) -> list[str]:
        return [n for n in names if n in skip or n.startswith(".venv") or n.endswith(".pyc")]

    shutil.copytree(REPO, build, ignore=ignore)


def write_manifest(build: Path, wheels: list[Path], platforms: list[str]) -> None:
    """Rewrite the copy's ``wheels`` and ``platforms`` (the TOML is edited as text to keep it as written)."""
    path = build / "blender_manifest.toml"
    text = path.read_text()
    listed = ",\n".join(f'  "./wheels/{w.name}"' for w in wheels)
    text, n = re.subn(r"(?ms)^wheels\s*=\s*\[.*?\]", f"wheels = [\n{listed},\n]", text, count=1)
    if n != 1:
        raise SystemExit(f"error: no 'wheels = [...]' line in {path}")
    plat = "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]"
    if re.search(r"(?m)^platforms\s*=", text):
        text = re.sub(r"(?m)^platforms\s*=.*$", plat, text, count=1)
    else:
        text = text.replace("wheels = [", f"{plat}\n\nwheels = [", 1)
    text = _fit_permission_reasons(text)
    path.write_text(text)
    tomllib.loads(text)  # still valid TOML


def _fit_permission_reasons(text: str, limit: int = 64) -> str:
    """Blender refuses permission reasons over 64 characters: shorten them in the copy, loudly."""
    permissions = tomllib.loads(text).get("permissions", {})
    for key, reason in permissions.items():
        if len(reason) <= limit:
            continue
        words, short = reason.rstrip(".").split(), ""
        for word in words:
            if len(short) + len(word) + (1 if short else 0) > limit:
                break
            short = f"{short} {word}" if short else word
        while short.split() and short.split()[-1] in ("and", "or", "with", "of", "the", "a"):
            short = short.rsplit(" ", 1)[0]
        short = short.rstrip(",;")
        print(
            f"warning: blender_manifest.toml: the reason of permission '{key}' has {len(reason)} characters; "
            f"Blender accepts {limit}. The build copy says {short!r}; shorten it in the manifest.",
            file=sys.stderr,
        )
        text = text.replace(f'{key} = "{reason}"', f'{key} = "{short}"', 1)
    return text


def write_sample(dest: Path, throws: int = SAMPLE_THROWS, source: Path | None = None) -> list[Path]:
    """A cut of the generated throwing sample into ``dest``: its first ``throws`` throws.

    From ``samples/throwing/`` (``source``): the raw EMG of the 6 muscles at
    1000 Hz with the events of those throws as ``throwing_sample.c3d`` (no
    markers: the solve reads the motion from the ``.mot``), all 33
    coordinates as ``throwing_sample.mot``, both up to 0.4 s after the last
    throw's ``Throw End``, a solve config ``throwing_sample.toml`` (one
    window per throw, the first replayed, the others validated with their
    recorded C(t)) and a README saying what it is. The same input gives the
    same bytes. Returns the files written.
    """
    sys.path.insert(0, str(REPO))
    from synergy_addon.io import read_c3d, read_mot, write_c3d
    from synergy_addon.io.opensim import write_mot
    from synergy_addon.recording import JointTrajectory, Recording

    source = source or REPO / "samples" / "throwing"
    c3d = read_c3d(source / "throwing.c3d")
    starts = sorted((e for e in c3d.events if e.label == "Throw Start"), key=lambda e: e.time_s)
    ends = sorted(e.time_s for e in c3d.events if e.label == "Throw End")
    if len(starts) < throws or len(ends) < throws:
        raise SystemExit(
            f"error: {source / 'throwing.c3d'} has {len(ends)} throws; the zip's sample takes {throws}"
        )
    windows = [(s.time_s, min(e for e in ends if e > s.time_s), s.context) for s in starts[:throws]]
    stop = windows[-1][1]
    cut_s = stop + 0.4
    events = [e for e in c3d.events if e.time_s < stop or (e.time_s == stop and e.label != "Throw Start")]
    emg = c3d.analogs
    n = int(round(cut_s * emg.rate_hz))
    motion = read_mot(source / "throwing.mot")
    k = int(round(cut_s * motion.rate_hz))
    if emg.start_time_s != 0.0 or motion.start_time_s != 0.0 or emg.n_samples < n or motion.n_frames < k:
        raise SystemExit(
            f"error: {source} does not start at 0 s or is shorter than {cut_s:g} s; regenerate it"
        )
    dest.mkdir(parents=True, exist_ok=True)
    write_c3d(
        dest / "throwing_sample.c3d",
        analogs=Recording(emg.channels, emg.rate_hz, emg.data[:, :n]),
        events=events,
    )
    write_mot(
        dest / "throwing_sample.mot", JointTrajectory(motion.names, motion.rate_hz, motion.values[:, :k])
    )
    (dest / "throwing_sample.toml").write_text(_sample_config(dest, windows), encoding="utf-8")
    (dest / "README.md").write_text(
        SAMPLE_README.format(throws=throws, names=", ".join(w[2] for w in windows), seconds=cut_s),
        encoding="utf-8",
    )
    for path in dest.iterdir():
        path.chmod(0o644)  # shipped: readable by everyone, whatever wrote them
    return sorted(dest.iterdir())


SAMPLE_README = """# Generated throwing sample (GENERATED, NOT A RECORDING)

The first {throws} overhead throws ({names}; {seconds:.1f} s) of the throwing
sample that `samples/make_throwing_sample.py` of Synergy Control generates
from a seeded reference model. No person was recorded.

* `throwing_sample.c3d`: raw EMG of 6 muscles at 1000 Hz (volts) and the
  throws' events (Throw Start, Foot Strike, Ball Release, Throw End)
* `throwing_sample.mot`: the 33 coordinates of the full-body model at 100 Hz
* `throwing_sample.toml`: the solve config (one window per throw; the first
  is replayed, the others are scored with the fitted muscle parameters)

In Blender: Synergy tab > Load Sample, then Solve > Run.
"""


def _sample_config(dest: Path, windows: list[tuple[float, float, str]]) -> str:
    """The cut's solve config: the whole sample's (``samples/configs/throwing.toml``) on the cut files.

    Its own windows (one per throw, the first replayed); the other throws are
    scored with their recorded C(t) (one rollout each, no stage 3 per throw),
    so the solve stays short. Paths are written beside the config.
    """
    from synergy_addon.config import dump_config, load_config

    source = REPO / "samples" / "configs" / "throwing.toml"
    config = load_config(source)
    config.motion.file = dest / "throwing_sample.mot"
    config.emg.file = dest / "throwing_sample.c3d"
    config.trials.windows = [(a, b) for a, b, _ in windows]
    config.trials.names = [name for _, _, name in windows]
    config.trials.replay = 0
    config.trials.calibrate = []
    config.trials.validate = list(range(1, len(windows)))
    config.trials.validate_stages = ["parameters"]
    config.output.dir = None  # `results` beside the config (the command line's --out sets it)
    header = (
        f"# Solve of the GENERATED throwing sample's first {len(windows)} throws (see README.md),\n"
        f"# made by tools/build_extension.py from the repository's {source.relative_to(REPO)}.\n"
        "# Every key is documented in docs/config.md of Synergy Control.\n\n"
    )
    return header + dump_config(config, relative_to=dest)


def build(platforms: list[str], out: Path, cache: Path) -> list[Path]:
    cli = blender_ext_cli()
    wheels: list[Path] = []
    for platform in platforms:
        wheels += download_wheels(platform, cache)
    staging = out / "build" / "synergy_control"
    copy_sources(staging)
    write_sample(staging / SAMPLE_DIR)
    (staging / "wheels").mkdir()
    for wheel in wheels:
        shutil.copy2(wheel, staging / "wheels" / wheel.name)
    write_manifest(staging, wheels, platforms)
    for old in out.glob("synergy_control-*.zip"):
        old.unlink()
    subprocess.run(
        [
            sys.executable,
            str(cli),
            "build",
            "--source-dir",
            str(staging),
            "--output-dir",
            str(out),
            "--split-platforms",
        ],
        check=True,
    )
    zips = sorted(out.glob("synergy_control-*.zip"))
    if len(zips) != len(platforms):
        raise SystemExit(f"error: expected {len(platforms)} zips in {out}, found {[z.name for z in zips]}")
    for z in zips:
        subprocess.run([sys.executable, str(cli), "validate", str(z)], check=True)
    return zips


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--platforms", nargs="+", default=list(PLATFORM_TAGS), choices=list(PLATFORM_TAGS))
    parser.add_argument("--out", type=Path, default=REPO / "dist", help="where the zips go (default: dist/)")
    parser.add_argument("--wheels", type=Path, default=REPO / "wheels", help="wheel cache (default: wheels/)")
    args = parser.parse_args(argv)
    zips = build(args.platforms, args.out.resolve(), args.wheels.resolve())
    for z in zips:
        print(f"{z}  {z.stat().st_size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
