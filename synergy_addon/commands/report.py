"""``synergy report batch DIR``: figures summarising a batch (see :mod:`synergy_addon.batch.summary`).

Writes into ``DIR/report/`` (or ``--out``): r^2 per DoF across sessions,
the VAF curves, and the similarity of the sessions' synergies (mean cosine
after optimal matching) with its table.
"""

from __future__ import annotations

import argparse

NAME = "report"
HELP = "Figures summarising results: 'report batch DIR' for a batch (r^2, VAF curves, synergy similarity)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="report_kind", metavar="KIND", required=True)
    p = sub.add_parser("batch", help="figures across the sessions of a synergy batch folder")
    p.add_argument("dir", help="the batch folder (the --out of synergy batch)")
    p.add_argument("--out", help="where the figures go (default: DIR/report)")


def run(args: argparse.Namespace) -> int:
    from ..batch.summary import write_batch_report

    files = write_batch_report(args.dir, args.out)
    for path in files:
        print(f"wrote {path}")
    return 0
