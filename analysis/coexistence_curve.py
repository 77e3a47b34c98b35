#!/usr/bin/env python
"""Coexistence curve, critical point and interface analysis of a warpvdw sweep.

Usage::

    python analysis/coexistence_curve.py SWEEP_DIR_OR_NC --out REPORT_DIR [--fit-beta]
        [--t-min T] [--chunks replica=4,temperature=1]

SWEEP_DIR_OR_NC is a sweep output directory of ``warpvdw run`` (opened with
``warpvdw.sweep.open_sweep``, which knows the full grid from the manifest, so pending points
show), any other directory of ``*.nc`` files (combined by coordinates), or one netCDF file
(e.g. the file of ``warpvdw consolidate``).  The dataset is opened lazily (dask) and only replica/time reductions are computed, so
sweeps larger than memory and partial sweeps work.  Writes the files of
``warpvdw.analysis.analyze`` (CSV tables, derived.nc, PNG figures, report.md) to REPORT_DIR
and prints their paths.
"""
from __future__ import annotations

import argparse
import glob
import os
import sys

import matplotlib

matplotlib.use("Agg")

try:  # allow running from a checkout without installing the package
    import warpvdw.analysis  # noqa: F401
except ImportError:  # pragma: no cover
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import xarray as xr  # noqa: E402

from warpvdw.analysis.report import analyze  # noqa: E402
from warpvdw.schema import decode_dataset  # noqa: E402


def _parse_chunks(text: str | None):
    if not text:
        return {}
    out = {}
    for part in text.split(","):
        k, v = part.split("=")
        out[k.strip()] = int(v)
    return out


def open_dataset(path: str, chunks=None) -> xr.Dataset:
    """Open a sweep directory or netCDF file lazily (dask-backed); files in the package's CF
    form (batch files, a consolidated sweep) are decoded (`warpvdw.schema.decode_dataset`)."""
    chunks = chunks or {}
    if os.path.isdir(path):
        if os.path.exists(os.path.join(path, "manifest.json")):
            from warpvdw.sweep.open import open_sweep

            return open_sweep(path)
        files = sorted(glob.glob(os.path.join(path, "*.nc")))
        if not files:
            raise SystemExit(f"no *.nc files in {path}")
        return xr.open_mfdataset(files, combine="by_coords", chunks=chunks or None,
                                 data_vars="minimal", coords="minimal", compat="override",
                                 join="outer", preprocess=decode_dataset)
    return decode_dataset(xr.open_dataset(path, chunks=chunks))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sweep", help="sweep directory (*.nc) or netCDF file")
    ap.add_argument("--out", required=True, help="report directory")
    ap.add_argument("--fit-beta", action="store_true",
                    help="also fit the critical exponent beta (default: fixed at 1/2)")
    ap.add_argument("--t-min", type=float, default=None,
                    help="lowest temperature used in the critical-point fit")
    ap.add_argument("--chunks", default=None,
                    help="dask chunks, e.g. 'replica=4,temperature=1'")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args(argv)
    ds = open_dataset(args.sweep, _parse_chunks(args.chunks))
    try:
        paths = analyze(ds, args.out, fit_beta=args.fit_beta, T_min=args.t_min,
                        figures=not args.no_figures)
    finally:
        ds.close()
    for k, v in paths.items():
        print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
