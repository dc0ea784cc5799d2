"""Generator of the throwing sample in samples/throwing/ (GENERATED data, not a recording).

Run ``.venv/bin/python samples/make_throwing_sample.py [--out DIR] [--seed N]``;
the same seed gives the same files. See samples/throwing/README.md for what
is written and how.

A thin command line: the generator is :mod:`synergy_addon.testing.throwing_sample`
(the reference model and protocol :mod:`synergy_addon.testing.throwing_model`, the
whole-body kinematics :mod:`synergy_addon.testing.throwing_body`).
"""

from __future__ import annotations

import sys
from pathlib import Path

if str(Path(__file__).resolve().parents[1]) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# protocol and plug_in_gait_markers are named here for tests/test_throwing_sample.py, which loads this script
from synergy_addon.testing.throwing_sample import SEED, generate, plug_in_gait_markers, protocol  # noqa: E402

__all__ = ["SEED", "generate", "main", "plug_in_gait_markers", "protocol"]


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "throwing"))
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--no-ecg", action="store_true", help="leave out the ECG-like artefact")
    args = parser.parse_args(argv)
    truth = generate(args.out, seed=args.seed, ecg=not args.no_ecg)
    print(f"wrote {len(truth['throws'])} generated throws to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
