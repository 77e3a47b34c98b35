"""`warpvdw run` on the CPU with one worker against the default (one worker process per core),
side by side in one call on one machine: wall seconds of each, and the speed-up.

    python benchmarks/cpu_workers.py sweeps/quick.yaml [--repeats 1] [--set replicas=4]

Each run starts in a fresh directory (nothing to resume); the order alternates between
repeats. With --repeats > 1 it also prints the ratio of each repeat's back-to-back pair and
their median (runs on a shared virtual machine vary by about 10 %). Prints the command, the machine's cores and CPU model, and a table.
"""

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _run(sweep: str, out: Path, workers: str, overrides: list[str]) -> float:
    sets = [a for kv in overrides for a in ("--set", kv)]
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "warpvdw", "run", sweep, "--out", str(out), "--quiet",
                    "--device", "cpu", "--workers", workers, *sets], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a sweep key to override in both runs (warpvdw run --set), repeatable")
    args = ap.parse_args(argv)
    times = {"1": [], "auto": []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            for workers in (("1", "auto") if k % 2 == 0 else ("auto", "1")):
                times[workers].append(_run(args.sweep, Path(tmp) / f"{workers}-{k}", workers,
                                          args.set))
    print(f"command: python benchmarks/cpu_workers.py {' '.join(sys.argv[1:])}")
    print(f"machine: {len(os.sched_getaffinity(0))} usable cores, {_cpu_model()}")
    print(f"{'--workers':<12}{'wall s (each run)':<28}{'best':>8}")
    for workers, t in times.items():
        print(f"{workers:<12}{' '.join(f'{x:.1f}' for x in t):<28}{min(t):>8.1f}")
    print(f"speed-up (best 1 / best auto): {min(times['1']) / min(times['auto']):.2f}x")
    if args.repeats > 1:   # each repeat runs the two back to back: the pairs share the machine's state
        pairs = sorted(a / b for a, b in zip(times["1"], times["auto"]))
        print(f"speed-up of each back-to-back pair: {' '.join(f'{r:.2f}x' for r in pairs)}; "
              f"median {float(np.median(pairs)):.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
