"""The demo: solve the throwing sample, key it onto the built-in full-body
character with activation colours, save the .blend, render previews from the
front and the side and write the report.

    python samples/run_demo.py --out DIR [--quick]        (with the bpy module)
    blender --background --python samples/run_demo.py -- --out DIR [--quick]

A thin script: the demo itself is ``operators/demo.py`` of the extension,
loaded straight from this repository (no install needed). One solve serves the
scene and the report (``DIR/results``); ``DIR/preview_*.png`` are the start,
arm cocking, ball release and follow-through of the replayed throw,
``DIR/preview_strip.png`` puts them side by side with the colour legend,
``DIR/preview.gif`` plays the throw, ``DIR/demo.json`` lists everything.
``--quick`` cuts the optimisers' budgets for a smoke test; the config solved
(the sample's with these changes) is ``DIR/demo.toml``. Open
``throwing.blend`` in Blender and press Play.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "samples" / "configs" / "throwing.toml"


def _args() -> argparse.Namespace:
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    parser = argparse.ArgumentParser(
        prog="run_demo.py", description=" ".join(__doc__.split("\n\n")[0].split())
    )
    parser.add_argument("--out", required=True, type=Path, help="output folder")
    parser.add_argument(
        "--config", type=Path, default=CONFIG, help="solve config (default: the throwing sample)"
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="small optimiser budgets and C(t) knots 0.2 s apart (a smoke test)",
    )
    parser.add_argument("--resolution", type=int, default=360, help="preview height in pixels (width 4:3)")
    parser.add_argument(
        "--compare",
        type=int,
        default=0,
        metavar="N",
        help="also fit an N-synergy model, as the paper's 5 beside its 2 (roughly doubles the solve)",
    )
    parser.add_argument("--no-animation", action="store_true", help="skip the animated preview (preview.gif)")
    return parser.parse_args(argv)


def _load_extension():
    """Import this repository as the package ``synergy_control`` and register it."""
    import importlib

    link_dir = Path(tempfile.mkdtemp(prefix="synergy_demo_"))
    (link_dir / "synergy_control").symlink_to(REPO, target_is_directory=True)
    sys.path.insert(0, str(link_dir))
    addon = importlib.import_module("synergy_control")
    addon.register()
    return addon


def main() -> int:
    args = _args()
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.context.preferences.filepaths.save_version = 0  # no throwing.blend1 beside the file
    addon = _load_extension()
    from synergy_control.operators.demo import DemoOptions, run

    opts = DemoOptions(
        out=args.out,
        config=args.config,
        quick=args.quick,
        resolution=args.resolution,
        compare=args.compare,
        animation=not args.no_animation,
    )
    try:
        return run(opts)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    finally:
        addon.unregister()


if __name__ == "__main__":
    try:
        code = main()
    except Exception:  # still leave through the exit below: the bpy module can hang otherwise
        import traceback

        traceback.print_exc()
        code = 1
    sys.stdout.flush()
    if "bpy" in sys.modules and not sys.modules["bpy"].app.binary_path.endswith("blender"):
        os._exit(code)  # the bpy module can hang while freeing memory at exit
    sys.exit(code)
