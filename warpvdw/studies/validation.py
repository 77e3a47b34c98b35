"""Physical validation of warpvdw against the exact van der Waals results and the paper.

    warpvdw verify --out DIR [--device cpu|cuda] [--quick]

Runs, at T = 0.8 (exact binodal rho_l = 1.4573, rho_g = 0.0717, p_sat = 0.0492):

1. ``slab``: a planar slab, M = 1, m = 1, h = 2.5 (the paper's resolution): bulk densities
   from the particle-density histogram and from the eq. (4) fit of the density profile, the
   interface width, the surface tension (pair virial, Kirkwood-Buff) and the normal pressure.
   The vapour cannot be resolved at this resolution: a particle's own weight m W(0, h) = 0.2546
   is above the exact vapour density (see the density floor in the report).
2. ``slab_resolved``: the same slab with m = 0.25 (4x the particles, floor 0.0637), which can
   represent the vapour; conductivity 0.25 (the explicit conduction step in the dilute vapour
   limits dt to ~0.02 at lambda = 1; the equilibrium does not depend on lambda).
3. ``widths``: interface width for M = 1, 8, 21 in one batch (paper figure 6): it must grow
   with M; the power-law exponent is compared with square-gradient theory (1/2).
4. ``droplet_R10``, ``droplet_R14``, ``droplet_R20``: 2D droplets, M = 1, m = 1, of radius
   about 10, 14, 20 (box 3.14 R): radius R, pressure jump across the interface; the 2D Laplace
   law jump x R = gamma is checked against gamma of the slab after extrapolating jump x R
   linearly in 1/R to the planar limit (at these R the interfacial stress, which spans the
   cohesive range H = 5, is not thin compared to R).

Writes ``validation.json`` (every number, the settings, wall times, device) and
``validation.md`` (tables) to DIR, plus each case's dataset as ``<case>.nc`` in the CF-1.8 form
(`warpvdw.schema.write_dataset`; `warpvdw.schema.open_dataset` reads it back), and prints the
tables.
``--quick`` runs the same cases with fewer particles and steps (about a minute on one CPU
core): a smoke test of the pipeline, not a validation.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

from warpvdw import __version__
from warpvdw.analysis.report import format_estimate
from warpvdw.engine.device import device_description, resolve_device
from warpvdw.eos import coexistence
from warpvdw.scenes.parameters import SceneParameters
from warpvdw.scenes.runner import run_scene
from warpvdw.schema import write_dataset

T_VALIDATE = 0.8
LIQUID_TOLERANCE = 0.03


# ----------------------------------------------------------------------------- settings
def two_phase_particles(box, inner_share: float, mass: float, temperature: float, h: float = 2.5,
                        dense_inside: bool = True, floor_factor: float = 1.1) -> int:
    """Particle count for a phase-separated start at the exact coexistence densities (vapour
    raised to ``floor_factor`` x m W(0, h), as `warpvdw.scenes` does), ``inner_share`` of the
    box area being the slab / disc."""
    c = coexistence(temperature)
    floor = mass * 5.0 / (math.pi * h * h)
    rho_g = max(c.rho_gas, floor_factor * floor)
    area = float(np.prod(box))
    inner, outer = (c.rho_liquid, rho_g) if dense_inside else (rho_g, c.rho_liquid)
    n_inner = round(inner * inner_share * area / mass)
    return int(n_inner + round(outer * (1.0 - inner_share) * area / mass))


def cases(quick: bool = False) -> dict:
    """name -> dict(scene, params, n_replicas, gradient_coefficients)."""
    T = T_VALIDATE
    if quick:
        eq, prod, every = 200, 300, 50
        slab_box, res_box, width_box = (24.0, 11.0), (20.0, 10.0), (40.0, 10.0)
        droplets = ((7.0, 1), (9.0, 1))  # (radius, replicas)
        n_rep, n_rep_res, n_rep_w = 2, 1, 1
    else:
        eq, prod, every = 1000, 2000, 50
        # each slab holds a bulk plateau of both phases at T = 0.8 (warpvdw.scenes.bulk_thickness)
        slab_box, res_box, width_box = (48.0, 12.0), (48.0, 12.0), (90.0, 12.0)
        droplets = ((10.0, 2), (14.0, 2), (20.0, 1))
        n_rep, n_rep_res, n_rep_w = 4, 2, 2
    base = SceneParameters(temperature=T, M=1.0, equilibration_steps=eq, steps=prod,
                           sample_every=every, slab_fraction=0.4)
    out = {}
    out["slab"] = dict(scene="slab", n_replicas=n_rep, gradient_coefficients=None, params=base.replace(
        box=slab_box, n_particles=two_phase_particles(slab_box, 0.4, 1.0, T)))
    # the m = 0.25 slab costs ~6x a step of the m = 1 slab per unit area: shorter production;
    # the wide M = 21 interfaces take longer to grow: longer equilibration
    res_steps = dict(steps=prod // 2) if not quick else {}
    width_steps = dict(equilibration_steps=2 * eq, steps=prod * 3 // 4) if not quick else {}
    drop_steps = dict(steps=prod * 3 // 4) if not quick else {}
    out["slab_resolved"] = dict(scene="slab", n_replicas=n_rep_res, gradient_coefficients=None,
                                params=base.replace(box=res_box, mass=0.25, conductivity=0.25,
                                                    n_particles=two_phase_particles(res_box, 0.4, 0.25, T),
                                                    **res_steps))
    out["widths"] = dict(scene="slab", n_replicas=n_rep_w, gradient_coefficients=[1.0, 8.0, 21.0],
                         params=base.replace(box=width_box, **width_steps,
                                             n_particles=two_phase_particles(width_box, 0.4, 1.0, T)))
    for radius, n_rep_d in droplets:
        side = round(math.pi * radius, 1)
        drop_box = (side, side)
        share = math.pi * radius ** 2 / side ** 2
        out[f"droplet_R{radius:g}"] = dict(
            scene="droplet", n_replicas=n_rep_d, gradient_coefficients=None,
            params=base.replace(box=drop_box, slab_fraction=share, **drop_steps,
                                n_particles=two_phase_particles(drop_box, share, 1.0, T)))
    return out


# ----------------------------------------------------------------------------- statistics
def _values(ds, name) -> np.ndarray:
    if name not in ds:
        return np.array([])
    return np.asarray(ds[name].values, float)


def mean_se(x) -> dict:
    """Mean, standard error (std ddof=1 / sqrt n; NaN for n < 2) and n of the finite values."""
    x = np.asarray(x, float).ravel()
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return dict(mean=math.nan, se=math.nan, n=0)
    se = float(np.std(x, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return dict(mean=float(np.mean(x)), se=se, n=n)


def _rel(value: float, exact: float) -> float:
    return (value - exact) / exact if exact else math.nan


def summarize_slab(ds, exact) -> dict:
    keys = ("rho_liquid", "rho_gas", "rho_liquid_peak", "rho_gas_peak", "rho_liquid_profile",
            "rho_gas_profile", "interface_width", "surface_tension", "surface_tension_field",
            "pressure_normal")
    out = {k: mean_se(_values(ds, k)) for k in keys}
    out["density_floor"] = float(ds["density_floor"])
    for k in ("rho_liquid", "rho_liquid_peak", "rho_liquid_profile"):
        out[k]["rel_error"] = _rel(out[k]["mean"], exact.rho_liquid)
        out[k]["within_tolerance"] = bool(abs(out[k]["rel_error"]) <= LIQUID_TOLERANCE)
    for k in ("rho_gas", "rho_gas_peak", "rho_gas_profile"):
        out[k]["rel_error"] = _rel(out[k]["mean"], exact.rho_gas)
    out["pressure_normal"]["rel_error"] = _rel(out["pressure_normal"]["mean"], exact.pressure)
    M = float(ds["M"].values[0])
    drho = _values(ds, "rho_liquid_profile") - _values(ds, "rho_gas_profile")
    out["surface_tension_square_gradient"] = mean_se(M * drho ** 2 / (3.0 * _values(ds, "interface_width")))
    status = [str(s) for s in np.asarray(ds["status"].values).ravel()]
    out["status"] = status
    return out


def summarize_widths(ds) -> dict:
    Ms = [float(m) for m in ds["M"].values]
    w = np.asarray(ds["interface_width"].values, float)  # (T, M, R)
    rows = []
    for k, M in enumerate(Ms):
        rows.append(dict(M=M, **{f"width_{key}": v for key, v in mean_se(w[:, k]).items()},
                         **{f"rho_liquid_profile_{key}": v for key, v in
                            mean_se(np.asarray(ds["rho_liquid_profile"].values)[:, k]).items()},
                         **{f"rho_gas_profile_{key}": v for key, v in
                            mean_se(np.asarray(ds["rho_gas_profile"].values)[:, k]).items()},
                         **{f"surface_tension_{key}": v for key, v in
                            mean_se(np.asarray(ds["surface_tension"].values)[:, k]).items()}))
    means = np.array([r["width_mean"] for r in rows])
    ok = np.isfinite(means) & (means > 0)
    exponent = math.nan
    if ok.sum() >= 2:
        exponent = float(np.polyfit(np.log(np.array(Ms)[ok]), np.log(means[ok]), 1)[0])
    increasing = bool(ok.all() and np.all(np.diff(means) > 0))
    return dict(rows=rows, exponent=exponent, exponent_theory=0.5, increasing=increasing)


def laplace_extrapolation(droplets: dict, gamma_slab: dict) -> dict:
    """Fit jump x R = gamma_inf + b / R over the droplets (least squares, unweighted) and
    compare gamma_inf with the slab's tension."""
    R = np.array([d["radius"]["mean"] for d in droplets.values()])
    y = np.array([d["laplace_tension"]["mean"] for d in droplets.values()])
    ok = np.isfinite(R) & np.isfinite(y) & (R > 0)
    out = dict(radii=R.tolist(), laplace_tension=y.tolist(), gamma_inf=math.nan, gamma_inf_err=math.nan,
               slope=math.nan, ratio_to_slab=math.nan)
    if ok.sum() >= 2:
        X = np.column_stack([np.ones(ok.sum()), 1.0 / R[ok]])
        coef, *_ = np.linalg.lstsq(X, y[ok], rcond=None)
        dof = ok.sum() - 2
        if dof > 0:
            resid = y[ok] - X @ coef
            cov = np.linalg.inv(X.T @ X) * float(resid @ resid) / dof
            out["gamma_inf_err"] = float(math.sqrt(max(cov[0, 0], 0.0)))
        out["gamma_inf"], out["slope"] = float(coef[0]), float(coef[1])
        g = gamma_slab.get("mean", math.nan)
        out["ratio_to_slab"] = out["gamma_inf"] / g if g else math.nan
    return out


def summarize_droplet(ds, gamma_slab: dict) -> dict:
    keys = ("radius", "pressure_inside", "pressure_outside", "pressure_jump", "laplace_tension",
            "pressure_jump_field", "rho_inside", "rho_outside")
    out = {k: mean_se(_values(ds, k)) for k in keys}
    g = gamma_slab.get("mean", math.nan)
    R = out["radius"]["mean"]
    out["laplace_prediction"] = g / R if R else math.nan
    out["laplace_ratio"] = out["laplace_tension"]["mean"] / g if g else math.nan
    jump, se = out["pressure_jump"]["mean"], out["pressure_jump"]["se"]
    out["laplace_deviation_sigma"] = ((jump - out["laplace_prediction"]) / se
                                      if se and np.isfinite(se) and se > 0 else math.nan)
    out["status"] = [str(s) for s in np.asarray(ds["status"].values).ravel()]
    return out


# ----------------------------------------------------------------------------- report
def _fmt(d, digits=4) -> str:
    """A {"mean", "se"} dict or a number as 'mean ± se'."""
    if isinstance(d, dict):
        return format_estimate(d.get("mean", math.nan), d.get("se", math.nan), digits, "nan")
    return format_estimate(d, None, digits, "nan")


def _pct(x) -> str:
    return "" if x is None or not np.isfinite(x) else f"{100 * x:+.1f} %"


def markdown(result: dict) -> str:
    ex = result["exact"]
    lines = [f"# warpvdw validation ({'quick' if result['quick'] else 'full'})", "",
             f"- command: `{result['command']}`",
             f"- device: {result['device']}",
             f"- wall time: {result['wall_time_s']:.0f} s "
             f"({', '.join(f'{k} {v:.0f} s' for k, v in result['case_wall_time_s'].items())})",
             f"- date: {result['date']}; warpvdw {result['warpvdw_version']}, Warp {result['warp_version']}",
             f"- exact van der Waals at T = {ex['temperature']}: rho_l = {ex['rho_liquid']:.4f}, "
             f"rho_g = {ex['rho_gas']:.4f}, p_sat = {ex['pressure']:.4f}", ""]
    for name in ("slab", "slab_resolved"):
        if name not in result["cases"]:
            continue
        c = result["cases"][name]
        s = c["summary"]
        p = c["settings"]
        lines += [f"## {name}: slab, M = {p['M']}, m = {p['mass']}, h = {p['h']}, box {p['box']}, "
                  f"{p['n_particles']} particles x {c['n_replicas']} replicas, "
                  f"{p['equilibration_steps']} + {p['steps']} steps (dt {p['dt']})", "",
                  f"density floor m W(0, h) = {s['density_floor']:.4f}", "",
                  "| quantity | measured (mean ± s.e.) | exact | error |", "|---|---|---|---|"]
        rows = [("rho_liquid (bulk SPH field; replicas with status ok)", "rho_liquid", ex["rho_liquid"]),
                ("rho_liquid_peak (particle-density histogram)", "rho_liquid_peak", ex["rho_liquid"]),
                ("rho_liquid_profile (eq. 4 fit)", "rho_liquid_profile", ex["rho_liquid"]),
                ("rho_gas (bulk SPH field; vapour_status ok)", "rho_gas", ex["rho_gas"]),
                ("rho_gas_peak (particle-density histogram)", "rho_gas_peak", ex["rho_gas"]),
                ("rho_gas_profile (eq. 4 fit)", "rho_gas_profile", ex["rho_gas"]),
                ("pressure_normal P_N", "pressure_normal", ex["pressure"]),
                ("interface_width w", "interface_width", None),
                ("surface_tension (pair virial)", "surface_tension", None),
                ("surface_tension_field (local SPH field)", "surface_tension_field", None),
                ("M Δrho² / (3 w) (square gradient)", "surface_tension_square_gradient", None)]
        for label, key, exact in rows:
            d = s[key]
            lines.append(f"| {label} | {_fmt(d)} | {'' if exact is None else f'{exact:.4f}'} | "
                         f"{_pct(d.get('rel_error')) if exact is not None else ''} |")
        lines.append("")
    if "widths" in result["cases"]:
        c = result["cases"]["widths"]
        s = c["summary"]
        p = c["settings"]
        lines += [f"## widths: slab, M = 1, 8, 21, box {p['box']}, {p['n_particles']} particles x "
                  f"{c['n_replicas']} replicas per M, {p['equilibration_steps']} + {p['steps']} steps",
                  "", "| M | interface_width | rho_liquid_profile | rho_gas_profile | surface_tension |",
                  "|---|---|---|---|---|"]
        for r in s["rows"]:
            lines.append(f"| {r['M']:g} | {_fmt(dict(mean=r['width_mean'], se=r['width_se']))} | "
                         f"{_fmt(dict(mean=r['rho_liquid_profile_mean'], se=r['rho_liquid_profile_se']))} | "
                         f"{_fmt(dict(mean=r['rho_gas_profile_mean'], se=r['rho_gas_profile_se']))} | "
                         f"{_fmt(dict(mean=r['surface_tension_mean'], se=r['surface_tension_se']))} |")
        lines += ["", f"width grows with M: {s['increasing']}; log-log slope {s['exponent']:.3f} "
                  f"(square-gradient theory {s['exponent_theory']})", ""]
    drops = {k: v for k, v in result["cases"].items() if v["scene"] == "droplet"}
    if drops:
        lines += ["## droplets: M = 1, m = 1 (2D Laplace law)", "",
                  "| case | box | particles x replicas | steps | radius | rho_inside | rho_outside | "
                  "pressure_inside | pressure_outside | pressure_jump | jump x R | pressure_jump_field |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for name, c in drops.items():
            s, p = c["summary"], c["settings"]
            lines.append(f"| {name} | {p['box'][0]:g} x {p['box'][1]:g} | {p['n_particles']} x {c['n_replicas']} | "
                         f"{p['equilibration_steps']} + {p['steps']} | " + " | ".join(
                             _fmt(s[k]) for k in ("radius", "rho_inside", "rho_outside", "pressure_inside",
                                                  "pressure_outside", "pressure_jump", "laplace_tension",
                                                  "pressure_jump_field")) + " |")
        lap = result.get("laplace", {})
        if lap:
            lines += ["", f"jump x R = gamma_inf + b / R: gamma_inf = {_fmt(dict(mean=lap['gamma_inf'], se=lap['gamma_inf_err']))}, "
                      f"b = {_fmt(lap['slope'])}; slab surface_tension = {_fmt(lap['gamma_slab'])}; "
                      f"gamma_inf / gamma_slab = {_fmt(lap['ratio_to_slab'], 3)}", ""]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- driver
def run_validation(out_dir, device: str | None = None, quick: bool = False,
                   only: list[str] | None = None, progress: bool = False) -> dict:
    """Run the validation cases, write ``validation.json``, ``validation.md`` and the datasets
    (``<case>.nc``) to ``out_dir``; return the result dict (see the module docstring)."""
    import warp as wp


    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    dev = resolve_device(device)
    exact = coexistence(T_VALIDATE)
    result = dict(
        quick=bool(quick), device=device_description(dev),
        command="warpvdw verify --out " + str(out_dir)
        + (f" --device {device}" if device else "") + (" --quick" if quick else "")
        + (f" --only {','.join(only)}" if only else ""),
        date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        warpvdw_version=__version__, warp_version=wp.config.version, python=platform.python_version(),
        exact=dict(temperature=T_VALIDATE, rho_liquid=exact.rho_liquid, rho_gas=exact.rho_gas,
                   pressure=exact.pressure),
        liquid_tolerance=LIQUID_TOLERANCE, cases={}, case_wall_time_s={})
    started = time.perf_counter()
    todo = cases(quick)
    if only:
        unknown = set(only) - set(todo)
        if unknown:
            raise ValueError(f"only: unknown case(s) {sorted(unknown)}; known: {sorted(todo)}")
        todo = {k: v for k, v in todo.items() if k in only}
    gamma_slab = dict(mean=math.nan)
    droplet_summaries = {}
    for name, case in todo.items():
        t0 = time.perf_counter()
        ds = run_scene(case["scene"], case["params"], gradient_coefficients=case["gradient_coefficients"],
                       n_replicas=case["n_replicas"], device=dev, progress=progress)
        wall = time.perf_counter() - t0
        write_dataset(ds, out / f"{name}.nc")
        if name == "widths":
            summary = summarize_widths(ds)
        elif case["scene"] == "droplet":
            summary = summarize_droplet(ds, gamma_slab)
            droplet_summaries[name] = summary
        else:
            summary = summarize_slab(ds, exact)
            if name == "slab":
                gamma_slab = summary["surface_tension"]
        settings = dataclasses.asdict(case["params"])
        settings["box"] = list(settings["box"]) if settings["box"] is not None else None
        result["cases"][name] = dict(scene=case["scene"], n_replicas=case["n_replicas"],
                                     gradient_coefficients=case["gradient_coefficients"],
                                     settings=settings, summary=summary, wall_time_s=wall)
        result["case_wall_time_s"][name] = wall
        print(f"[validation] {name}: {wall:.0f} s", flush=True)
    result["wall_time_s"] = time.perf_counter() - started
    checks = {}
    if "slab" in result["cases"]:
        s = result["cases"]["slab"]["summary"]
        checks["slab_liquid_within_3pct"] = bool(s["rho_liquid_profile"]["within_tolerance"]
                                                 and s["rho_liquid"]["within_tolerance"])
    if "widths" in result["cases"]:
        checks["width_grows_with_M"] = result["cases"]["widths"]["summary"]["increasing"]
    if droplet_summaries:
        lap = laplace_extrapolation(droplet_summaries, gamma_slab)
        lap["gamma_slab"] = gamma_slab
        result["laplace"] = lap
        ratio = lap["ratio_to_slab"]
        checks["laplace_planar_limit_within_25pct_of_slab"] = bool(np.isfinite(ratio) and abs(ratio - 1) < 0.25)
    result["checks"] = checks
    (out / "validation.json").write_text(json.dumps(result, indent=2, default=_json_default))
    text = markdown(result) + "## checks\n\n" + "\n".join(
        f"- {k}: {'PASS' if v else 'FAIL'}" for k, v in checks.items()) + "\n"
    (out / "validation.md").write_text(text)
    print(text)
    return result


def _json_default(obj):
    if isinstance(obj, (np.integer, np.floating, np.bool_)):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="warpvdw verify", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--device", default=None, help="cpu, cuda or cuda:N (default: CUDA if present)")
    ap.add_argument("--quick", action="store_true", help="small smoke-test version (~1 min)")
    ap.add_argument("--only", default=None, help="comma-separated case names (see `cases`), e.g. "
                    "slab,droplet_R10")
    ap.add_argument("--progress", action="store_true", help="show step progress bars")
    args = ap.parse_args(argv)
    only = [s.strip() for s in args.only.split(",")] if args.only else None
    result = run_validation(args.out, device=args.device, quick=args.quick, only=only,
                            progress=args.progress)
    return 0 if all(result["checks"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
