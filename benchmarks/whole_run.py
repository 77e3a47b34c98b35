#!/usr/bin/env python
"""Where a finished sweep's time went: the stepping against the whole run (issue 16's
"whole run >= 85 % of the step").

    python benchmarks/whole_run.py RUN_DIR [--wall SECONDS]

Reads every batch file of RUN_DIR (`warpvdw run --out RUN_DIR`): its particles, steps, wall
time (``start_time`` to ``end_time``, whole seconds; at least the sum of its phases) and the seconds each phase took
(``seconds_<phase>``, `warpvdw.scenes.runner.PHASES`; the device is synchronised at each
phase's end). Prints one row a batch and the sum: the stepping's share of the batch's wall
time, and the particle-steps per second of the stepping alone and of the whole batch. With
``--wall`` (the wall time of the whole ``warpvdw run``, start-up and every batch in turn
included) also that share. The batches' own phases, not a separate benchmark, give the
step-only rate, so the two numbers come from the same run on the same device.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
from pathlib import Path

try:  # allow running from a checkout without installing the package
    import warpvdw  # noqa: F401
except ImportError:  # pragma: no cover
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from warpvdw.scenes.runner import PHASES  # noqa: E402
from warpvdw.schema import open_dataset  # noqa: E402

STEPPING = ("equilibration", "production_steps")


def batch_row(path: Path) -> dict:
    """Particles, steps, wall and phase seconds of one batch file."""
    with open_dataset(path) as ds:
        a = ds.attrs
        particles = int(a["n_particles"]) * int(ds.sizes.get("replica", 1)) * int(
            ds.sizes.get("temperature", 1)) * int(ds.sizes.get("M", 1))
        params = json.loads(a["config"])["parameters"]
        steps = int(params["equilibration_steps"]) + int(params["steps"])
        start, end = (dt.datetime.fromisoformat(a[k]) for k in ("start_time", "end_time"))
        row = dict(batch=path.stem, particles=particles, steps=steps,
                   wall=(end - start).total_seconds(),
                   **{p: float(a.get(f"seconds_{p}", float("nan"))) for p in PHASES})
    row["stepping"] = sum(row[p] for p in STEPPING)
    # the times are whole seconds: a short batch's wall is at least its phases
    row["wall"] = max(row["wall"], sum(row[p] for p in PHASES))
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python benchmarks/whole_run.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--wall", type=float, default=None,
                    help="wall seconds of the whole `warpvdw run` (time it yourself)")
    args = ap.parse_args(argv)
    files = sorted((args.run_dir / "batches").glob("*.nc"))
    if not files:
        print(f"error: run_dir: no batch files under {args.run_dir / 'batches'}", file=sys.stderr)
        return 2
    rows = [batch_row(f) for f in files]
    print(f"command: python benchmarks/whole_run.py {' '.join(sys.argv[1:] if argv is None else argv)}")
    head = (f"{'batch':<18}{'particles':>10}{'steps':>7}{'wall s':>8}"
            + "".join(f"{p[:10]:>11}" for p in PHASES) + f"{'stepping':>9}{'p-steps/s':>11}"
            f"{'(stepping)':>11}")
    print(head)
    for r in rows + [dict(batch="all batches", particles=sum(r["particles"] for r in rows),
                          steps=rows[0]["steps"], wall=sum(r["wall"] for r in rows),
                          **{k: sum(r[k] for r in rows) for k in (*PHASES, "stepping")})]:
        work = r["particles"] * r["steps"] if r["batch"] != "all batches" else sum(
            x["particles"] * x["steps"] for x in rows)
        print(f"{r['batch']:<18}{r['particles']:>10}{r['steps']:>7}{r['wall']:>8.0f}"
              + "".join(f"{r[p]:>11.2f}" for p in PHASES)
              + f"{100 * r['stepping'] / r['wall']:>8.0f}%{work / r['wall']:>11.3g}"
              f"{work / r['stepping']:>11.3g}")
    if args.wall:
        work = sum(x["particles"] * x["steps"] for x in rows)
        stepping = sum(r["stepping"] for r in rows)
        print(f"whole run: {args.wall:.1f} s, {work / args.wall:.3g} particle-steps/s; "
              f"the stepping {stepping:.1f} s of it ({100 * stepping / args.wall:.0f} %, "
              f"batches in turn; with several workers the batches overlap)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
