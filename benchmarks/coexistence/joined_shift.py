"""`warpvdw.analysis.shift_with_M` across two sweeps: the reference M of one sweep against
every M of another, paired by replica (replica k starts from seed + k in both, so the same
scene, box and seed give the same starts). For M = 0 from one capillary form against M > 0 of
the other (M = 0 is the same physics in both), or any two runs that differ only in M.

    python benchmarks/coexistence/joined_shift.py runs/t10r_energy_m05 runs/t10r_tensor_m05 \
        --out docs/results/phase_diagram/t10r_tensor_m05/shift_with_M.csv

Prints the summary lines and the report's table; writes the table as CSV with --out.
"""

from __future__ import annotations

import argparse
import sys

import xarray as xr

#: The per-replica variables the test reads.
VARIABLES = ("rho_liquid", "rho_gas", "rho_liquid_err", "rho_gas_err", "status", "vapour_status")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("reference", help="sweep directory whose smallest M is the reference")
    ap.add_argument("other", help="sweep directory with the M to compare")
    ap.add_argument("--out", help="CSV file for the table")
    args = ap.parse_args(argv)

    import warpvdw
    from warpvdw.analysis import shift_with_M
    from warpvdw.analysis.report import _report_shift_with_M, _shift_summary, _to_csv

    try:
        a, b = warpvdw.open_sweep(args.reference), warpvdw.open_sweep(args.other)
    except (OSError, ValueError) as exc:
        print(f"joined_shift: {exc}", file=sys.stderr)
        return 2
    M_ref = float(a["M"].min())
    ref = a.sel(M=[M_ref])
    if M_ref in b["M"].values:
        print(f"joined_shift: other: M = {M_ref:g} is in both sweeps; allowed: the "
              "other sweep without the reference M", file=sys.stderr)
        return 2
    def seeds(ds):
        return ds["seed"].isel(temperature=0, M=0).values.tolist() if "seed" in ds else None

    if a.sizes["replica"] != b.sizes["replica"] or seeds(a) != seeds(b):
        print("joined_shift: other: the replicas do not pair (different replica counts or "
              "seeds); allowed: the same replicas and seed", file=sys.stderr)
        return 2
    try:
        ds = xr.concat([ref[list(VARIABLES)], b[list(VARIABLES)]], "M", join="exact")
    except ValueError as exc:
        print(f"joined_shift: other: the temperatures differ ({exc}); allowed: the same "
              "temperatures", file=sys.stderr)
        return 2
    shifts = shift_with_M(ds)
    print("\n".join(_shift_summary(shifts)))
    print("\n".join(_report_shift_with_M(shifts)[2:]))
    if args.out:
        _to_csv(shifts, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
