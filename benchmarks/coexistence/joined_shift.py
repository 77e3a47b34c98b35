"""`warpvdw.analysis.shift_with_M` across two sweeps: the reference M of one sweep against
every M of another, paired by replica (`warpvdw.analysis.pair_sweeps`: replica k starts from
seed + k in both, so the same scene, box and seed give the same starts). For M = 0 from one
capillary form against M > 0 of the other (M = 0 is the same physics in both), or any two runs
that differ only in M.

    python benchmarks/coexistence/joined_shift.py runs/t10r_energy_m05 runs/t10r_tensor_m05 \
        --out docs/results/phase_diagram/t10r_tensor_m05/shift_with_M.csv

Prints the summary lines and the report's table; writes the table as CSV with --out.
"""

from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("reference", help="sweep directory whose smallest M is the reference")
    ap.add_argument("other", help="sweep directory with the M to compare")
    ap.add_argument("--out", help="CSV file for the table")
    args = ap.parse_args(argv)

    import warpvdw
    from warpvdw.analysis import pair_sweeps, shift_with_M
    from warpvdw.analysis.report import (
        shift_summary_lines,
        shift_with_M_section,
        write_csv,
    )

    try:
        with warpvdw.open_sweep(args.reference) as a, warpvdw.open_sweep(args.other) as b:
            ds = pair_sweeps(a, b).load()
    except (OSError, ValueError) as exc:
        print(f"joined_shift: {exc}", file=sys.stderr)
        return 2
    shifts = shift_with_M(ds)
    print("\n".join(shift_summary_lines(shifts)))
    print("\n".join(shift_with_M_section(shifts)[2:]))
    if args.out:
        write_csv(shifts, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
