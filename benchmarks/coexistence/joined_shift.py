"""`warpvdw.analysis.shift_with_M` across two sweeps: the reference M of one sweep against
every M of another, paired by replica (`warpvdw.analysis.pair_sweeps`: replica k starts from
seed + k in both, so the same scene, box and seed give the same starts). For M = 0 from one
capillary form against M > 0 of the other (M = 0 is the same physics in both), or any two runs
that differ only in M.

    python benchmarks/coexistence/joined_shift.py runs/t10r_energy_m05 runs/t10r_tensor_m05 \
        --out docs/results/phase_diagram/t10r_tensor_m05/shift_with_M.csv

With ``--unpaired`` the two arguments are `warpvdw analyze` report directories, and their
coexistence tables are joined instead (`warpvdw.analysis.join_tables`) for Welch's unpaired
test from the tables' errors: for two runs whose replicas do not pair (other boxes, as when
each run's ``n_particles: auto`` is sized for its own M, or other seeds), or whose batch
files are gone.

    python benchmarks/coexistence/joined_shift.py --unpaired \
        docs/results/phase_diagram/cpu_vapour_08 docs/results/phase_diagram/cpu_vapour_08_M1_energy

Prints the summary lines and the report's table; writes the table as CSV with --out.
"""

from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("reference", help="sweep directory (with --unpaired: report directory) "
                                      "whose smallest M is the reference")
    ap.add_argument("other", help="sweep (report) directory with the M to compare")
    ap.add_argument("--unpaired", action="store_true",
                    help="join two reports' coexistence tables: Welch's test")
    ap.add_argument("--out", help="CSV file for the table")
    args = ap.parse_args(argv)

    import warpvdw
    from warpvdw.analysis import join_tables, pair_sweeps, shift_with_M
    from warpvdw.analysis.report import (
        read_tables,
        shift_summary_lines,
        shift_with_M_section,
        write_csv,
    )

    try:
        if args.unpaired:
            ds = join_tables(read_tables(args.reference).table, read_tables(args.other).table)
        else:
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
