#!/usr/bin/env python
"""What each digit of the coexistence curve costs: error against GPU seconds per state point.

    python benchmarks/coexistence/cost_study.py RUN_DIR=WALL_SECONDS [RUN_DIR=WALL_SECONDS ...] \
        --out DIR

Each RUN_DIR is a sweep directory (`warpvdw run`) and WALL_SECONDS the wall time of its whole
run (every sample, measurement and file included); for a run cut short, of its finished
batches, whose (T, M) points alone are studied. For every run and two run
lengths, the full run and the same run stopped after half its production (its verdicts
re-taken with `warpvdw.scenes.coexistence.judge_samples` on the second half of its own
samples), it writes per temperature and M what `warpvdw analyze` would report for that
length (`warpvdw.analysis.tables.coexistence_table`): the liquid and vapour densities of the
trusted replicas with their quoted errors, their relative errors against the exact binodal,
the verdict counts, and the GPU seconds per state
point (the run's wall time over its (T, M) points, scaled by the steps of the shorter run).
Files: ``cost.csv`` (one row per run, length, T, M), ``cost.md`` (the table) and
``cost.png`` (error against seconds per state point, one panel per phase).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

try:  # allow running from a checkout without installing the package
    import warpvdw  # noqa: F401
except ImportError:  # pragma: no cover
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from warpvdw.analysis.tables import coexistence_table  # noqa: E402
from warpvdw.scenes.coexistence import judge_samples  # noqa: E402
from warpvdw.sweep.open import open_sweep  # noqa: E402


def run_parameters(run_dir: Path) -> dict:
    """The scene and run parameters of a sweep directory (from its manifest)."""
    return json.loads((run_dir / "manifest.json").read_text())["identity"]["parameters"]


def rejudged(ds, floor: float, h: float, stop: int):
    """``ds`` with its verdicts and bulk densities re-taken by `judge_samples` on the
    production stopped at sample ``stop`` (unstable replicas stay unstable)."""
    keys = ("status", "vapour_status", "rho_liquid", "rho_liquid_err", "rho_gas", "rho_gas_err")
    samples = ds.phase_samples.transpose("temperature", "M", "replica", "time",
                                         "phase_quantity").values
    nT, nM = samples.shape[:2]
    out = {k: [[None] * nM for _ in range(nT)] for k in keys}
    for i in range(nT):
        for j in range(nM):
            v = judge_samples(samples[i, j], floor, h, stop=stop)
            for k in keys:
                out[k][i][j] = np.asarray(v[k])
    dims = ("temperature", "M", "replica")
    new = ds.copy()
    unstable = (ds.status.transpose(*dims) == "unstable").values
    for k in keys:
        a = np.array(out[k], dtype=object if "status" in k else float)
        if "status" in k:
            a[unstable] = "unstable"
        else:
            a[unstable] = np.nan
        new[k] = (dims, a.astype(str) if "status" in k else a)
    return new


def study_rows(run_dir: Path, wall_s: float) -> list[dict]:
    """One row per (length, T, M) of one sweep directory, from `coexistence_table` of the
    re-judged dataset (the same means, errors and verdict counts as the report's)."""
    ds = open_sweep(run_dir).load()
    floor = float(ds["density_floor"])
    cfg = run_parameters(run_dir)
    h = float(cfg["h"])
    eq, steps, every = cfg["equilibration_steps"], cfg["steps"], cfg["sample_every"]
    n_samples = ds.sizes["time"]
    # a run cut short (batches pending): the wall time given is its finished batches', shared
    # by their (T, M) points; the pending points are left out
    done = (ds.status != "pending").any("replica")
    n_points = int(done.sum())
    rows = []
    for length, stop in (("full", n_samples), ("half", (n_samples - 1) // 2 + 1)):
        prod = (stop - 1) * every
        seconds = wall_s * (eq + prod) / (eq + steps) / n_points
        table = coexistence_table(rejudged(ds, floor, h, stop))
        for T in table.temperature.values:
            for M in table.M.values:
                if not bool(done.sel(temperature=T, M=M)):
                    continue
                t = table.sel(temperature=T, M=M)
                row = dict(run=run_dir.name, mass=cfg["mass"], h=cfg["h"], length=length,
                           temperature=float(T), M=float(M), replicas=int(t.n_replicas),
                           seconds_per_state_point=seconds, n_liquid_ok=int(t.n_ok),
                           n_vapour_ok=int(t.n_vapour_resolved), density_floor=floor)
                for phase in ("liquid", "gas"):
                    for suffix in ("", "_err", "_exact", "_rel_error"):
                        row[f"rho_{phase}{suffix}"] = float(t[f"rho_{phase}{suffix}"])
                rows.append(row)
    return rows


def write(rows: list[dict], out: Path) -> None:
    import pandas as pd

    out.mkdir(parents=True, exist_ok=True)
    df = pd.DataFrame(rows)
    df.to_csv(out / "cost.csv", index=False)
    lines = ["| run | length | s / state point | T | M | liquid ok | liquid err % | vapour ok | "
             "vapour err % |", "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        def pct(key):
            v = r[key]
            return "–" if not np.isfinite(v) else f"{100 * v:+.2f}"
        lines.append(f"| {r['run']} | {r['length']} | {r['seconds_per_state_point']:.2f} | "
                     f"{r['temperature']:g} | {r['M']:g} | {r['n_liquid_ok']}/{r['replicas']} | "
                     f"{pct('rho_liquid_rel_error')} | {r['n_vapour_ok']}/{r['replicas']} | "
                     f"{pct('rho_gas_rel_error')} |")
    (out / "cost.md").write_text("\n".join(lines) + "\n")
    plot(df, out / "cost.png")


def plot(df, path=None):
    """``cost.png``: |relative error| against the exact binodal (%) against GPU seconds per
    state point, log-log, one panel per phase; one colour per run (Okabe-Ito), filled
    circles the full run, open squares the same run stopped at half its production. ``df``:
    the rows of ``cost.csv`` (a pandas DataFrame). Returns the Figure."""
    from matplotlib.lines import Line2D

    from warpvdw.analysis import figures as F

    fig = F.new_figure(figsize=(12, 4.8))
    runs = list(dict.fromkeys(df["run"]))
    colour = {run: F.OKABE_ITO[k % len(F.OKABE_ITO)] for k, run in enumerate(runs)}
    style = {"full": dict(marker="o"), "half": dict(marker="s", mfc="none")}
    for k, phase in enumerate(("liquid", "gas")):
        ax = fig.add_subplot(1, 2, k + 1)
        for (run, length), g in df.groupby(["run", "length"], sort=False):
            err = np.abs(g[f"rho_{phase}_rel_error"].to_numpy(float))
            ok = np.isfinite(err)
            if ok.any():
                ax.plot(g["seconds_per_state_point"].to_numpy(float)[ok], 100 * err[ok], ls="",
                        color=colour[run], ms=6, **style[length])
        F.log_axes(ax)
        name = "liquid" if phase == "liquid" else "vapour"
        ax.set_xlabel("GPU wall time per (T, M) state point (s)", fontsize=F.FONT_SIZE)
        ax.set_ylabel(f"|{name} density - exact binodal| / exact binodal (%)",
                      fontsize=F.FONT_SIZE)
        ax.set_title(name if phase == "liquid" else "vapour (where resolved)",
                     fontsize=F.FONT_SIZE)
    handles = [Line2D([], [], color=colour[run], marker="o", ls="", label=run) for run in runs]
    handles += [Line2D([], [], color="0.4", marker="o", ls="", label="filled: the full run"),
                Line2D([], [], color="0.4", marker="s", mfc="none", ls="",
                       label="open: stopped at half its production, re-judged")]
    fig.legend(handles=handles, loc="outside right upper", fontsize=F.SMALL_FONT_SIZE)
    fig.set_layout_engine("constrained")
    return F.save(fig, path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="RUN_DIR=WALL_SECONDS")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    rows = []
    for spec in args.runs:
        path, _, wall = spec.rpartition("=")
        rows += study_rows(Path(path), float(wall))
    write(rows, Path(args.out))
    print(f"wrote {os.path.join(args.out, 'cost.csv')}, cost.md, cost.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
