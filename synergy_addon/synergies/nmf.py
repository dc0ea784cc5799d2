"""Muscle synergies by non-negative matrix factorisation (paper, eq. 1-2).

The processed envelopes A (D muscles x T samples) are factorised as
A ~ W C with W (D x N) and C (N x T) non-negative, minimising the Frobenius
norm ||A - W C||_F (eq. 2). The solver is alternating non-negative least
squares (ANLS, Kim and Park 2008, the paper's ref. [36]): C is solved exactly
with W fixed, then W with C fixed, each by the block principal pivoting
method for many right-hand sides (Kim and Park 2011), written with numpy
(with at most 3 synergies, by enumerating the passive sets instead). The
iterates are extrapolated between the exact steps (Ang and Gillis 2019), and
seeded restarts stop once several have reached the same optimum.

VAF (variance accounted for) is the uncentred form used in the synergy
literature: ``1 - ||A - W C||^2 / ||A||^2`` (no mean is removed).

See docs/synergies.md for the stopping rules and the defaults.

The code lives in three modules, all importable from here: ``nnls`` (the
block principal pivoting solver), ``anls`` (the factorisation, its options
and result types and the VAF) and ``fitting`` (the VAF curve and the suggested N, fixed-W
coefficients, matching two synergy sets).
"""

from __future__ import annotations

from .anls import (
    AGREE_VAF,
    DEFAULT_AGREE,
    DEFAULT_MAX_ITER,
    DEFAULT_RESTARTS,
    DEFAULT_TOL,
    NmfOptions,
    SynergySet,
    extract_synergies,
    nndsvda_synergies,
    vaf,
    vaf_per_row,
)
from .fitting import fit_coefficients, match_synergies, suggest_n, vaf_curve
from .nnls import _bpp, nnls_bpp

__all__ = [
    "AGREE_VAF",
    "DEFAULT_AGREE",
    "DEFAULT_MAX_ITER",
    "DEFAULT_RESTARTS",
    "DEFAULT_TOL",
    "NmfOptions",
    "SynergySet",
    "_bpp",
    "extract_synergies",
    "fit_coefficients",
    "match_synergies",
    "nndsvda_synergies",
    "nnls_bpp",
    "suggest_n",
    "vaf",
    "vaf_curve",
    "vaf_per_row",
]
